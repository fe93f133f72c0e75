"""gate_sim.tools.sysid: tau and delay recovered from gate_sim's own model; bad inputs refused.

numpy only (Python 3.8): the data come from :class:`gate_sim.course_vec_env.VecGateFlight` (the same
Tustin response and latency the trainer uses), stepped with SI commands.
"""
import math

import numpy as np
import pytest
from workspace import require

from gate_sim.core import spec
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_vec_env import VecGateFlight
from gate_sim.tools import sysid

TS = spec.TS_S
START = [-5.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]  # middle of the bounds, at rest
STEP = (0.5, 0.5, 0.3, 0.5)  # step sizes of the step test per axis (m/s, rad/s)


def step_test_commands(axes=(0, 1, 2, 3), hold=25, step=75, zero=50):
    """The paper's step test: per axis +step / 0 / -step / 0, rest in between; (N, 4) SI."""
    rows = [np.zeros((hold, 4))]
    for j in axes:
        for sign in (1.0, 0.0, -1.0, 0.0):
            seg = np.zeros((step if sign else zero, 4))
            seg[:, j] = sign * STEP[j]
            rows.append(seg)
        rows.append(np.zeros((hold, 4)))
    return np.concatenate(rows)


def random_step_commands(n, seed, hold=20):
    """Random piecewise-constant commands on every axis at once (any excitation works)."""
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-1.0, 1.0, size=(n // hold + 1, 4)) * np.array(STEP)
    return np.repeat(levels, hold, axis=0)[:n]


def fly(cmds, tau, delay, stochastic=False, seed=0, noise_scale=1.0):
    """Velocities (N, 4) of one VecGateFlight drone flown with ``cmds`` (N, 4): row k is the
    velocity at sample k, i.e. before command k is issued (as a bag would pair them)."""
    cfg = SimConfig(stochastic=stochastic, tau_nominal_s=tuple(tau), tau_low_s=tuple(tau),
                    tau_high_s=tuple(tau), latency_steps_min=delay, latency_steps_max=delay,
                    noise_scale=noise_scale, max_episode_steps=len(cmds) + 1)
    env = VecGateFlight(1, config=cfg, autoreset=False)
    env.reset(seed=seed, options={"state": np.array([START])})
    np.testing.assert_allclose(env.tau[0], tau)
    assert env.latency[0] == delay
    vel = np.empty((len(cmds), 4))
    for k, c in enumerate(cmds):
        vel[k] = env.state[0, 4:8]
        _, _, term, trunc, info = env.step((c / spec.ACTION_SCALE)[None])
        assert not (term[0] or trunc[0]), "left the bounds: %s" % info
    return vel


def test_simulate_matches_the_simulator_exactly():
    cmds = random_step_commands(300, seed=1)
    tau = (0.4, 0.3, 0.1, 0.08)
    for d in (0, 1, 4):
        vel = fly(cmds, tau, d)
        for j in range(4):
            np.testing.assert_allclose(sysid.simulate(cmds[:, j], tau[j], d), vel[:, j],
                                       atol=1e-12)


def test_simulate_step_response_matches_dynamics():
    n = 60
    v = sysid.simulate(np.ones(n), 0.4, 0)
    from gate_sim.core.dynamics import step_response

    np.testing.assert_allclose(v[1:], step_response(0.4, TS, n - 1), atol=1e-12)
    v3 = sysid.simulate(np.ones(n), 0.4, 3)
    np.testing.assert_array_equal(v3[:4], 0.0)
    np.testing.assert_allclose(v3[4:], v[1:n - 3], atol=1e-12)


# (tau per axis, delay) pairs: nominal, faster/slower than the paper, several latencies
CASES = [
    ((0.40, 0.40, 0.10, 0.10), 0),
    ((0.25, 0.55, 0.13, 0.08), 2),
    ((0.60, 0.30, 0.07, 0.15), 5),
]


@pytest.mark.parametrize("tau,delay", CASES)
def test_step_test_recovers_tau_and_delay_with_noise(tau, delay):
    cmds = step_test_commands()
    # The stochastic model's process noise on the velocity every step (tau fixed: low = high),
    # at 0.1 of the training magnitude (sigma_v 2 mm/s per step), plus white measurement noise
    # of 1 cm/s. At the full training magnitude the noise integrates through the lag into
    # ~6 cm/s of slow disturbance on vx, as slow as the response itself: one step test per axis
    # then pins tau only to about 25 % (repeat the test, or fit a longer flight).
    vel = fly(cmds, tau, delay, stochastic=True, seed=delay, noise_scale=0.1)
    rng = np.random.default_rng(10 + delay)
    meas = vel + rng.normal(0.0, 0.01, size=vel.shape)
    t = np.arange(len(cmds)) * TS
    res = sysid.identify(t, cmds, t, meas)
    for j, name in enumerate(sysid.AXES):
        f = res["fits"][name]
        assert f.tau_s == pytest.approx(tau[j], rel=0.05), f
        assert abs(f.delay_samples - delay) <= 1, f
        assert abs(f.delay_frac - delay) <= 1.0, f
        assert f.r2 > 0.95 and f.rmse < 0.03, f
        assert not f.warnings, f.warnings


@pytest.mark.parametrize("tau,delay", CASES)
def test_random_excitation_recovers_tau_and_delay(tau, delay):
    cmds = random_step_commands(600, seed=delay)
    vel = fly(cmds, tau, delay)
    meas = vel + np.random.default_rng(delay).normal(0.0, 0.02, size=vel.shape)
    for j, name in enumerate(sysid.AXES):
        f = sysid.fit_axis(cmds[:, j], meas[:, j], axis=name)
        assert f.tau_s == pytest.approx(tau[j], rel=0.05), f
        assert abs(f.delay_samples - delay) <= 1, f
        assert f.sse_by_delay.shape == (sysid.MAX_DELAY_SAMPLES + 1,)
        assert int(np.argmin(f.sse_by_delay)) == f.delay_samples


def test_noise_free_fit_is_exact():
    cmds = random_step_commands(400, seed=3)
    vel = fly(cmds, (0.4, 0.3, 0.1, 0.08), 3)
    for j in range(4):
        f = sysid.fit_axis(cmds[:, j], vel[:, j])
        assert f.tau_s == pytest.approx((0.4, 0.3, 0.1, 0.08)[j], rel=1e-5)
        assert f.delay_samples == 3 and f.delay_frac == pytest.approx(3.0)
        assert f.r2 > 1 - 1e-9 and f.vaf > 1 - 1e-9


def test_asynchronous_stamps_and_fractional_delay():
    """Commands and measurements on their own clocks (jitter, offset): resampled to 50 Hz."""
    cmds = step_test_commands(axes=(0, 2))
    tau, delay = (0.4, 0.4, 0.1, 0.1), 2
    vel = fly(cmds, tau, delay)
    rng = np.random.default_rng(5)
    k = np.arange(len(cmds))
    # setpoints stamped 1..5 ms before their period (jitter), the estimator 8 ms late: on the
    # grid of the setpoints the measured response lags by 0.4 sample more
    cmd_t = 100.0 + k * TS - rng.uniform(0.001, 0.005, k.size)
    meas_t = 100.0 + k * TS + 0.4 * TS
    res = sysid.identify(cmd_t, cmds, meas_t, vel, axes=("vx", "vz"), t_start=100.0 + TS)
    assert set(res["fits"]) == {"vx", "vz"}
    g = res["grid"]
    assert np.allclose(np.diff(g.t), TS) and g.cmd.shape == g.meas.shape == (g.t.size, 4)
    for name, j in (("vx", 0), ("vz", 2)):
        f = res["fits"][name]
        assert abs(f.delay_samples - delay) <= 1, f
        # the refined fit models the 0.4 sample exactly; the integer fit (the simulator's model)
        # absorbs it into tau: 8 % on vz (tau = 5 samples), 2 % on vx
        assert f.delay_frac == pytest.approx(delay + 0.4, abs=0.05), f
        assert f.tau_frac_s == pytest.approx(tau[j], rel=0.01), f
        assert f.tau_s == pytest.approx(tau[j], rel=0.1), f
        assert f.r2 > 0.999, f


def test_resample_zero_order_hold_and_interpolation():
    cmd_t = np.array([0.0, 0.05, 0.1])
    cmd = np.array([[1.0], [2.0], [3.0]])
    meas_t = np.array([0.0, 0.1])
    meas = np.array([[0.0], [10.0]])
    g = sysid.resample(cmd_t, cmd, meas_t, meas, ts_s=0.02)
    np.testing.assert_allclose(g.t, [0.0, 0.02, 0.04, 0.06, 0.08, 0.1])
    # the command of sample n: the latest stamped by t[n] + Ts/2 (0.05 belongs to t = 0.04)
    np.testing.assert_allclose(g.cmd[:, 0], [1, 1, 2, 2, 2, 3])
    np.testing.assert_allclose(g.meas[:, 0], [0, 2, 4, 6, 8, 10])
    g0 = sysid.resample(cmd_t, cmd, meas_t, meas, ts_s=0.02, cmd_lead=0.0)
    np.testing.assert_allclose(g0.cmd[:, 0], [1, 1, 1, 2, 2, 3])


def test_unexcited_axes_refused_or_skipped():
    cmds = step_test_commands(axes=(0,))  # only vx moves
    vel = fly(cmds, (0.4, 0.4, 0.1, 0.1), 1)
    t = np.arange(len(cmds)) * TS
    with pytest.raises(ValueError, match="vy: too little excitation"):
        sysid.identify(t, cmds, t, vel)
    res = sysid.identify(t, cmds, t, vel, skip_unexcited=True)
    assert list(res["fits"]) == ["vx"] and set(res["skipped"]) == {"vy", "vz", "yaw_rate"}
    assert res["fits"]["vx"].tau_s == pytest.approx(0.4, rel=1e-4)
    with pytest.raises(ValueError, match="no axis could be fitted"):
        sysid.identify(t, np.zeros_like(cmds), t, vel, skip_unexcited=True)


def test_bad_inputs_refused():
    cmds = random_step_commands(300, seed=0)
    vel = fly(cmds, (0.4, 0.4, 0.1, 0.1), 0)
    c, m = cmds[:, 0], vel[:, 0]
    with pytest.raises(ValueError, match="same length"):
        sysid.fit_axis(c, m[:-1])
    bad = c.copy()
    bad[10] = np.nan
    with pytest.raises(ValueError, match="finite"):
        sysid.fit_axis(bad, m)
    with pytest.raises(ValueError, match="finite"):
        sysid.fit_axis(c, np.where(np.arange(m.size) == 5, np.inf, m))
    with pytest.raises(ValueError, match="too few samples"):
        sysid.fit_axis(c[:40], m[:40])
    with pytest.raises(ValueError, match="too little excitation"):
        sysid.fit_axis(np.full_like(c, 0.3), m)
    with pytest.raises(ValueError, match="1-D"):
        sysid.fit_axis(cmds, vel)
    with pytest.raises(ValueError, match="tau_bounds"):
        sysid.fit_axis(c, m, tau_bounds=(0.5, 0.1))
    with pytest.raises(ValueError, match="max_delay"):
        sysid.fit_axis(c, m, max_delay=-1)
    t = np.arange(len(c)) * TS
    with pytest.raises(ValueError, match="rows"):  # mismatched stamps and values
        sysid.identify(t[:-1], cmds, t, vel)
    with pytest.raises(ValueError, match="finite"):
        sysid.identify(np.where(t == t[3], np.nan, t), cmds, t, vel)
    vel_nan = vel.copy()
    vel_nan[7, 2] = np.nan
    with pytest.raises(ValueError, match="meas must be finite"):
        sysid.identify(t, cmds, t, vel_nan)
    with pytest.raises(ValueError, match=r"shape \(n, 4\)"):
        sysid.identify(t, cmds[:, :3], t, vel[:, :3])
    with pytest.raises(ValueError, match="axes must be"):
        sysid.identify(t, cmds, t, vel, axes=("vx", "pitch"))
    with pytest.raises(ValueError, match="do not overlap"):
        sysid.identify(t, cmds, t + 100.0, vel)
    gap = np.concatenate([t[:100], t[150:]])
    with pytest.raises(ValueError, match="gap"):
        sysid.identify(t, cmds, gap, np.concatenate([vel[:100], vel[150:]]))
    with pytest.raises(ValueError, match="too few samples"):
        sysid.identify(t[:30], cmds[:30], t[:30], vel[:30])


def test_sim_overrides_build_a_valid_config():
    cmds = step_test_commands(axes=(0, 2))
    tau = (0.32, 0.4, 0.09, 0.1)
    vel = fly(cmds, tau, 2)
    t = np.arange(len(cmds)) * TS
    res = sysid.identify(t, cmds, t, vel, skip_unexcited=True)
    ov = sysid.sim_overrides(res["fits"])
    assert ov["latency_steps_min"] == 2 and ov["latency_steps_max"] == 3
    np.testing.assert_allclose(ov["tau_nominal_s"], [0.32, 0.4, 0.09, 0.1], rtol=1e-3)
    np.testing.assert_allclose(ov["tau_low_s"], [0.28, 0.35, 0.07875, 0.08], rtol=1e-3)
    np.testing.assert_allclose(ov["tau_high_s"], [0.36, 0.45, 0.10125, 0.13], rtol=1e-3)
    cfg = SimConfig.from_dict(ov)
    assert cfg.latency_steps_min == 2 and cfg.latency_steps_max == 3
    text = sysid.yaml_text(ov, ["fit", ""])
    assert text.startswith("# fit\n#\ngate_sim:\n") and "latency_steps_min: 2" in text
    tab = sysid.table(res["fits"], res["skipped"])
    assert "vx" in tab and "skipped" in tab
    with pytest.raises(ValueError, match="spread"):
        sysid.sim_overrides(res["fits"], spread=1.5)
    with pytest.raises(ValueError, match="no fits"):
        sysid.sim_overrides({})


def test_yaml_text_round_trip():
    yaml = require("yaml")
    ov = {"tau_nominal_s": [0.41, 0.39, 0.11, 0.09], "tau_low_s": [0.35, 0.35, 0.1, 0.08],
          "tau_high_s": [0.45, 0.45, 0.12, 0.1], "latency_steps_min": 1, "latency_steps_max": 2}
    data = yaml.safe_load(sysid.yaml_text(ov, ["a comment"]))
    assert data == {"gate_sim": ov}
    assert math.isclose(SimConfig.from_dict(data["gate_sim"]).tau_nominal_s[0], 0.41)
