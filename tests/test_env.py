"""gymnasium-level tests of ``gate_sim/GateFlight-v0`` (main venv only: needs gymnasium)."""
import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gate_sim
from gate_sim.core import spec
from gate_sim.core.reward import OUTCOMES
from gate_sim.envs import render
from gate_sim.envs.course_vec_env import VecGateFlight
from gate_sim.envs.env import GateFlightEnv

ENV_ID = "gate_sim/GateFlight-v0"


def test_registered_and_make_works():
    assert gate_sim.ENV_ID == ENV_ID
    assert ENV_ID in gymnasium.registry
    env = gymnasium.make(ENV_ID, stochastic=True)
    assert env.spec.max_episode_steps == spec.MAX_EPISODE_STEPS
    assert env.unwrapped.config.stochastic is True
    obs, info = env.reset(seed=0)
    assert obs.shape == (8,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert env.action_space.shape == (4,)
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    tau = info["tau"]
    assert np.all(tau >= spec.TAU_LOW_S) and np.all(tau <= spec.TAU_HIGH_S)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert isinstance(r, float) and isinstance(term, bool) and isinstance(trunc, bool)
    env.close()


@pytest.mark.parametrize("stochastic", [True, False])
def test_env_checker_passes_without_warnings(stochastic):
    env = gymnasium.make(ENV_ID, stochastic=stochastic)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def _trajectory(env, seed, steps=150):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out, rews = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        out.append(obs)
        rews.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rews)


@pytest.mark.parametrize("stochastic", [True, False])
def test_seeding_reproducible(stochastic):
    env = gymnasium.make(ENV_ID, stochastic=stochastic)
    o1, r1 = _trajectory(env, 5)
    o2, r2 = _trajectory(env, 5)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    o3, _ = _trajectory(gymnasium.make(ENV_ID, stochastic=stochastic), 5)
    np.testing.assert_array_equal(o1, o3)
    o4, _ = env.reset(seed=6)
    assert not np.allclose(o1[0], o4)
    # start in the region, at rest
    r_ = spec.START_REGION
    assert np.all(o4[:4] >= r_[:, 0] - 1e-6) and np.all(o4[:4] <= r_[:, 1] + 1e-6)
    np.testing.assert_array_equal(o4[4:], 0.0)


def test_stochastic_seed_changes_tau_and_noise():
    env = GateFlightEnv(stochastic=True)
    _, i1 = env.reset(seed=1)
    _, i2 = env.reset(seed=2)
    assert not np.allclose(i1["tau"], i2["tau"])
    # same start state, different seeds: the noise differs
    st = [-5.0, 0, 0, 0, 0, 0, 0, 0]
    a = np.zeros(4, dtype=np.float32)
    env.reset(seed=1, options={"state": st})
    x1 = [env.step(a)[0] for _ in range(5)]
    env.reset(seed=2, options={"state": st})
    x2 = [env.step(a)[0] for _ in range(5)]
    assert not np.allclose(x1, x2)


def test_options_state():
    env = gymnasium.make(ENV_ID)
    st = [-4.0, 0.5, -0.25, 0.3, 0.8, 0.0, 0.1, -0.2]
    obs, _ = env.reset(seed=0, options={"state": st})
    np.testing.assert_allclose(obs, st, atol=1e-6)
    np.testing.assert_array_equal(env.unwrapped.state, st)
    # steady state at reset: holding the start velocity keeps it
    v0 = np.array(st[4:])
    obs, *_ = env.step((v0 / spec.ACTION_SCALE).astype(np.float64))
    np.testing.assert_allclose(env.unwrapped.state[4:], v0, atol=1e-12)


def test_straight_flight_success_through_gym():
    env = gymnasium.make(ENV_ID)
    env.reset(seed=0, options={"state": [-5.0, 0, 0, 0, 0, 0, 0, 0]})
    ret = 0.0
    for _ in range(500):
        _, r, term, trunc, info = env.step(np.array([1.0, 0, 0, 0], dtype=np.float32))
        ret += r
        if term or trunc:
            break
    assert term and not trunc and info["outcome"] == "success"
    assert 400.0 < ret < 410.0


def test_timeout_through_gym():
    env = gymnasium.make(ENV_ID)
    env.reset(seed=0, options={"state": [-5.0, 0, 0, 0, 0, 0, 0, 0]})
    a = np.zeros(4, dtype=np.float32)
    for k in range(1, 2001):
        _, r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert k == 2000 and trunc and not term
    assert info["outcome"] == "timeout"


def test_render_rgb_array():
    env = gymnasium.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert img.shape[0] > 50 and img.shape[1] > 50
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    assert render.MAROON == (128, 0, 0)
    assert render.MAROON in colours  # the gate
    assert render.BLUE in colours  # the drone
    assert GateFlightEnv().render() is None
    with pytest.raises(ValueError, match="render_mode"):
        GateFlightEnv(render_mode="ansi")


# -- vectorised == single ----------------------------------------------------------------------


# per-drone aim point (y, z) in the gate plane: the centre (success), a post or the top bar
# (gate_crash), and points outside the box (out_of_bounds, ground_crash)
_AIM = np.array([[0.0, 0.0], [0.9, 0.0], [0.0, 0.0], [0.0, 0.6], [3.5, 0.0], [0.0, -2.0],
                 [-0.9, 0.0], [0.0, 0.0]])


def _policy(obs, rng):
    """Steer toward each drone's aim point plus random perturbation, so every outcome occurs."""
    obs = np.atleast_2d(obs)
    aim = _AIM[np.arange(obs.shape[0]) % len(_AIM)]
    a = np.empty((obs.shape[0], 4))
    a[:, 0] = 0.7
    a[:, 1] = -1.0 * (obs[:, 1] - aim[:, 0])
    a[:, 2] = -2.0 * (obs[:, 2] - aim[:, 1])
    a[:, 3] = -1.5 * obs[:, 3]
    return np.clip(a + rng.uniform(-0.7, 0.7, a.shape), -1.0, 1.0)


@pytest.mark.parametrize(
    "overrides,expect",
    [
        ({}, {"success", "gate_crash", "out_of_bounds", "ground_crash"}),
        # short episodes so that truncation ("timeout") is compared too
        ({"max_episode_steps": 90}, {"timeout", "out_of_bounds"}),
    ],
)
def test_vectorised_equals_single(overrides, expect):
    n, seed, steps = 8, 1000, 500
    singles = [GateFlightEnv(stochastic=True, **overrides) for _ in range(n)]
    s_obs = np.array([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    venv = VecGateFlight(n, stochastic=True, **overrides)
    v_obs, _ = venv.reset(seed=seed)
    np.testing.assert_array_equal(v_obs, s_obs)
    rng = np.random.default_rng(4)
    outcomes = []
    for _ in range(steps):
        act = _policy(v_obs, rng)
        v_obs, v_r, v_te, v_tr, v_info = venv.step(act)
        for i, env in enumerate(singles):
            o, r, te, tr, info = env.step(act[i])
            assert te == bool(v_te[i]) and tr == bool(v_tr[i])
            # bit-for-bit except on success steps, where numpy's array power and Python's float
            # pow may differ by one ulp (see tests/core/test_reward.py)
            assert r == float(v_r[i])
            if te or tr:
                outcomes.append(info["outcome"])
                assert OUTCOMES[v_info["outcome"][i]] == info["outcome"]
                np.testing.assert_array_equal(v_info["final_observation"][i], o)
                o, _ = env.reset()  # continues env.np_random, as the vec env does
            else:
                assert v_info["outcome"][i] == 0
            np.testing.assert_array_equal(v_obs[i], o)
        np.testing.assert_array_equal(venv.state, np.array([e.state for e in singles]))
    # the run covered several autoresets and more than one kind of ending
    assert len(outcomes) >= 8
    assert expect <= set(outcomes), sorted(set(outcomes))


# -- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "action,match",
    [
        ([np.nan, 0.0, 0.0, 0.0], "finite"),
        ([0.0, np.inf, 0.0, 0.0], "finite"),
        ([0.0, 0.0, 0.0], "shape"),
        ([[0.0, 0.0, 0.0, 0.0]], "shape"),
        ([0.0] * 5, "shape"),
    ],
)
def test_bad_action_refused_state_unchanged(action, match):
    env = gymnasium.make(ENV_ID, stochastic=True)
    env.reset(seed=0)
    env.step(np.full(4, 0.5, dtype=np.float32))
    before = env.unwrapped.state
    with pytest.raises(ValueError, match=match):
        env.step(np.array(action))
    np.testing.assert_array_equal(env.unwrapped.state, before)
    # the next good step is the one the bad call would have replaced
    ref = gymnasium.make(ENV_ID, stochastic=True)
    ref.reset(seed=0)
    ref.step(np.full(4, 0.5, dtype=np.float32))
    a = np.full(4, -0.3, dtype=np.float32)
    np.testing.assert_array_equal(env.step(a)[0], ref.step(a)[0])


@pytest.mark.parametrize(
    "state,match",
    [
        ([0.0] * 7, "state"),
        ([0.0] * 9, "state"),
        ([-5.0, 0, 0, np.nan, 0, 0, 0, 0], "finite"),
        ([-5.0, 0, 0, 0, 0, 0, 0, -np.inf], "finite"),
    ],
)
def test_bad_options_state_refused(state, match):
    env = gymnasium.make(ENV_ID)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options={"state": state})


@pytest.mark.parametrize(
    "overrides,name",
    [
        ({"ts_s": 0}, "ts_s"),
        ({"ts_s": -1.0}, "ts_s"),
        ({"tau_nominal_s": [0.4, 0.4, 0.1, 0.0]}, "tau_nominal_s"),
        ({"tau_low_s": [-0.1, 0.35, 0.08, 0.08]}, "tau_low_s"),
        ({"tau_high_s": [0.45, 0.0, 0.13, 0.13]}, "tau_high_s"),
        ({"vel_noise_std": [-0.1, 0.0, 0.0, 0.0]}, "vel_noise_std"),
        ({"vel_noise_clip": [0.1, -0.1, 0.1, 0.1]}, "vel_noise_clip"),
        ({"pos_noise_std": [0.0, 0.0, -0.1]}, "pos_noise_std"),
        ({"pos_noise_clip": [-0.1, 0.0, 0.1]}, "pos_noise_clip"),
        ({"bounds_m": [[-10, 2], [-3, 3], [0.0, 2.5]]}, "bounds_m"),
        ({"bogus": 3}, "bogus"),
    ],
)
def test_constructor_overrides_refused_naming_parameter(overrides, name):
    with pytest.raises(ValueError, match=name):
        GateFlightEnv(**overrides)
    with pytest.raises(ValueError, match=name):
        gymnasium.make(ENV_ID, **overrides)


def test_constructor_overrides_applied():
    env = GateFlightEnv(stochastic=True, tau_low_s=[0.3] * 4, tau_high_s=[0.3] * 4, ts_s=0.01)
    _, info = env.reset(seed=0)
    np.testing.assert_allclose(info["tau"], 0.3)
    assert env.config.ts_s == 0.01
    assert math.isclose(env.config.ts_s, 0.01)
