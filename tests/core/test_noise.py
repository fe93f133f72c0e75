"""Counter-based random numbers, stochastic tau and the clipped noise of the stochastic model."""
import numpy as np
import pytest

from gate_sim.core import noise, spec
from gate_sim.core.dynamics import tustin_coefficients
from gate_sim.core.episode import position_noise, velocity_noise
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_vec_env import VecGateFlight

KEYS = np.array([1, 2, 0xDEADBEEF, 2**63 + 5, 2**64 - 1], dtype=np.uint64)


def test_normals_mean_and_std():
    z = noise.normals4(np.uint64(12345), noise.STREAM_VEL, np.arange(50000, dtype=np.uint64))
    assert z.shape == (50000, 4)
    # 200000 draws: standard error of the mean 0.0022, of the std 0.0016; bands are ~5 sigma
    assert abs(z.mean()) < 0.012
    assert z.std() == pytest.approx(1.0, abs=0.01)
    # each of the four lanes on its own, and lanes uncorrelated
    assert np.all(np.abs(z.mean(axis=0)) < 0.025)
    np.testing.assert_allclose(z.std(axis=0), 1.0, atol=0.02)
    c = np.corrcoef(z.T)
    assert np.all(np.abs(c[np.triu_indices(4, 1)]) < 0.025)
    # tails: P(|z| > 2) = 4.55 %
    assert np.mean(np.abs(z) > 2.0) == pytest.approx(0.0455, abs=0.003)


def test_normal_table():
    t = noise.normal_table()
    assert t.shape == (65536,)
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(t, -t[::-1], atol=1e-12)  # symmetric
    assert 4.0 < t[-1] < 4.5


def test_uniforms_range_and_moments():
    counters = np.arange(20000, dtype=np.uint64)[None, :]
    u = noise.uniforms(KEYS[:, None], noise.STREAM_START, counters)
    assert u.shape == (5, 20000) and u.dtype == np.float64
    assert u.min() >= 0.0 and u.max() < 1.0
    assert u.mean() == pytest.approx(0.5, abs=0.005)
    assert u.var() == pytest.approx(1.0 / 12.0, abs=0.002)
    # roughly flat histogram
    h, _ = np.histogram(u, bins=10, range=(0, 1))
    np.testing.assert_allclose(h / u.size, 0.1, atol=0.005)


def test_determinism_and_independence():
    c = np.arange(100, dtype=np.uint64)
    a1 = noise.mix(KEYS[:, None], noise.STREAM_VEL, c[None, :])
    a2 = noise.mix(KEYS[:, None].copy(), noise.STREAM_VEL, c[None, :].copy())
    np.testing.assert_array_equal(a1, a2)
    assert a1.dtype == np.uint64
    # a different stream, key or counter gives a different number
    b = noise.mix(KEYS[:, None], noise.STREAM_POS, c[None, :])
    assert not np.any(a1 == b)
    assert len(np.unique(a1)) == a1.size
    np.testing.assert_array_equal(
        noise.normals4(KEYS, noise.STREAM_VEL, np.uint64(7)),
        noise.normals4(KEYS, noise.STREAM_VEL, np.uint64(7))
    )
    # broadcasting a single key against counters equals per-element calls
    row = noise.normals4(KEYS[2:3], noise.STREAM_VEL, c)
    each = np.stack([noise.normals4(KEYS[2:3], noise.STREAM_VEL, np.uint64(k))[0]
                     for k in range(100)])
    np.testing.assert_array_equal(row, each)


def test_normals4_scalar_shape():
    assert noise.normals4(np.uint64(3), noise.STREAM_VEL, np.uint64(7)).shape == (4,)


def test_key_from_generator_is_seeded():
    k1 = noise.key_from_generator(np.random.default_rng(5))
    k2 = noise.key_from_generator(np.random.default_rng(5))
    k3 = noise.key_from_generator(np.random.default_rng(6))
    assert k1 == k2 and k1 != k3
    assert isinstance(k1, np.uint64)


# -- the stochastic model ------------------------------------------------------------------------


def test_stochastic_tau_inside_ranges():
    venv = VecGateFlight(400, stochastic=True)
    _, _ = venv.reset(seed=0)
    lo, hi = spec.TAU_LOW_S, spec.TAU_HIGH_S
    np.testing.assert_array_equal(lo, [0.35, 0.35, 0.08, 0.08])
    np.testing.assert_array_equal(hi, [0.45, 0.45, 0.13, 0.13])
    assert np.all(venv.tau >= lo) and np.all(venv.tau <= hi)
    # spread over the range, independent per axis
    width = hi - lo
    assert np.all(venv.tau.min(axis=0) - lo < 0.02 * width)
    assert np.all(hi - venv.tau.max(axis=0) < 0.02 * width)
    assert np.all(np.abs(venv.tau.mean(axis=0) - (lo + hi) / 2) < 0.1 * width)
    assert not np.allclose(venv.tau[:, 0], venv.tau[:, 1])
    a, b = tustin_coefficients(venv.tau, spec.TS_S)
    np.testing.assert_array_equal(venv.a, a)
    np.testing.assert_array_equal(venv.b, b)
    # a new episode draws a new tau
    old = venv.tau.copy()
    venv.reset()
    assert not np.any(venv.tau == old)


def test_noise_draws_clipped():
    cfg = SimConfig(stochastic=True)
    keys = np.arange(200, dtype=np.uint64)[:, None]
    steps = np.arange(1, 201, dtype=np.uint64)[None, :]
    vn = velocity_noise(cfg, keys, steps)
    std, clip = cfg.vel_noise()
    assert vn.shape == (200, 200, 4)
    assert np.all(np.abs(vn) <= clip)
    # the clip is 2.5 sigma: about 1.2 % of draws sit on it, the rest are Gaussian
    assert np.mean(np.abs(vn) == clip) == pytest.approx(0.0124, abs=0.003)
    assert vn.std() == pytest.approx(0.97 * std[0], rel=0.03)
    pn = position_noise(cfg, keys, steps * 25)
    pstd, pclip = cfg.pos_noise()
    assert pn.shape == (200, 200, 3)
    assert np.all(np.abs(pn) <= pclip)
    assert np.mean(np.abs(pn) == pclip) == pytest.approx(0.0455, abs=0.005)


def test_noise_scale():
    cfg = SimConfig(stochastic=True, noise_scale=2.0)
    std, clip = cfg.vel_noise()
    np.testing.assert_allclose(std, 2 * np.array(SimConfig().vel_noise_std))
    np.testing.assert_allclose(clip, 2 * np.array(SimConfig().vel_noise_clip))


def _noise_trace(venv, steps):
    """Per-step velocity residual (v[k+1] - Tustin(v[k], cmd 0)) and position residual."""
    dv, dp = [], []
    for _ in range(steps):
        s0 = venv.state.copy()
        venv.step(np.zeros((venv.num_envs, 4)))
        s1 = venv.state
        dv.append(s1[:, 4:] - venv.b * s0[:, 4:])  # commands are 0 throughout
        dp.append(s1[:, :4] - s0[:, :4] - s1[:, 4:] * spec.TS_S)
    return np.array(dv), np.array(dp)


def test_stochastic_env_noise_every_step_and_position_kick_every_25():
    n = 8
    venv = VecGateFlight(n, stochastic=True)
    starts = np.zeros((n, 8))
    starts[:, 0] = -6.0
    venv.reset(seed=3, options={"state": starts})
    dv, dp = _noise_trace(venv, 100)
    std, clip = venv.config.vel_noise()
    pstd, pclip = venv.config.pos_noise()
    # velocity noise on every step, every axis, clipped
    assert np.all(np.abs(dv) <= clip + 1e-15)
    assert np.all(np.abs(dv) > 0)
    assert dv.std() == pytest.approx(std[0], rel=0.25)
    # position noise only on steps 25, 50, 75, 100 (and never on yaw), clipped
    k = np.arange(1, 101)
    kicked = k % 25 == 0
    np.testing.assert_allclose(dp[~kicked], 0.0, atol=1e-12)
    assert np.all(np.abs(dp[kicked, :, :3]) <= pclip + 1e-12)
    assert np.all(np.abs(dp[kicked, :, :3]) > 0)
    np.testing.assert_allclose(dp[kicked, :, 3], 0.0, atol=1e-12)


def test_deterministic_env_has_no_noise():
    venv = VecGateFlight(4)
    starts = np.zeros((4, 8))
    starts[:, 0] = -6.0
    venv.reset(seed=3, options={"state": starts})
    dv, dp = _noise_trace(venv, 60)
    np.testing.assert_array_equal(dv, 0.0)
    np.testing.assert_allclose(dp, 0.0, atol=1e-15)


def test_zero_noise_scale_removes_noise():
    venv = VecGateFlight(4, stochastic=True, noise_scale=0.0)
    starts = np.zeros((4, 8))
    starts[:, 0] = -6.0
    venv.reset(seed=3, options={"state": starts})
    dv, dp = _noise_trace(venv, 60)
    np.testing.assert_array_equal(dv, 0.0)
    np.testing.assert_allclose(dp, 0.0, atol=1e-15)
