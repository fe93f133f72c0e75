"""The vectorised env: flights to each outcome, seeding, autoreset, bad input (numpy only)."""
import math

import numpy as np
import pytest

from gate_sim.core import reward, spec
from gate_sim.core.reward import GATE_CRASH, GROUND_CRASH, NONE, OUT_OF_BOUNDS, SUCCESS, TIMEOUT
from gate_sim.envs.course_vec_env import VecGateFlight


def fly(start, action, max_steps=3000, **kw):
    """Fly one deterministic drone from ``start`` with a constant action until its episode ends.

    :return: dict with the outcome, episode return, steps, final observation (float32), final
        float64 state (the drone is frozen, ``autoreset=False``), rewards and last info.
    """
    venv = VecGateFlight(1, autoreset=False, **kw)
    venv.reset(seed=0, options={"state": start})
    a = np.asarray(action, dtype=np.float64).reshape(1, 4)
    rewards = []
    for k in range(1, max_steps + 1):
        _, r, term, trunc, info = venv.step(a)
        rewards.append(float(r[0]))
        if term[0] or trunc[0]:
            return dict(outcome=int(info["outcome"][0]), ret=sum(rewards), steps=k,
                        final=info["final_observation"][0], state=venv.state[0].copy(),
                        rewards=rewards, info=info,
                        terminated=bool(term[0]), truncated=bool(trunc[0]))
    raise AssertionError("episode did not end in %d steps" % max_steps)


def start_at(x, y=0.0, z=0.0, yaw=0.0):
    return [x, y, z, yaw, 0.0, 0.0, 0.0, 0.0]


# -- outcomes ---------------------------------------------------------------------------------


def test_straight_through_the_centre_is_success():
    res = fly(start_at(-5.0), [1.0, 0.0, 0.0, 0.0])
    assert res["outcome"] == SUCCESS
    assert res["terminated"] and not res["truncated"]
    # 400 = 100 + 200 * 100^0 + 100 (1 - 0); the dense terms add ~1.6 on the way in
    assert 400.0 < res["ret"] < 410.0
    assert res["rewards"][-1] > 400.0
    assert np.all(np.array(res["rewards"][:-1]) < 0.05)
    # first overlap with the gate box: drone front face reaches the gate's back face
    x = res["final"][0]
    assert -0.375 < x < -0.375 + 2.0 * spec.TS_S
    assert res["info"]["episode_return"][0] == pytest.approx(res["ret"], abs=1e-9)
    assert res["info"]["episode_length"][0] == res["steps"]
    # ~4.6 m at up to 2 m/s after the 0.4 s lag
    assert 120 < res["steps"] < 150


def test_success_with_yaw_gets_smaller_yaw_bonus():
    res0 = fly(start_at(-5.0), [1.0, 0.0, 0.0, 0.0])
    res = fly(start_at(-5.0, yaw=0.4), [1.0, 0.0, 0.0, 0.0])
    assert res["outcome"] == SUCCESS
    # same path, so the difference is the yaw bonus 100 * 3 * 0.4 / pi plus the dense yaw term
    diff = res0["rewards"][-1] - res["rewards"][-1]
    assert diff == pytest.approx(100 * 3 * 0.4 / math.pi + 3e-4 * 0.4, abs=1e-9)


@pytest.mark.parametrize("y,z", [(0.8, 0.0), (-0.9, 0.0), (0.0, 0.5), (0.0, -0.55), (0.7, 0.45)])
def test_hitting_the_frame_is_gate_crash(y, z):
    res = fly(start_at(-5.0, y, z), [1.0, 0.0, 0.0, 0.0])
    assert res["outcome"] == GATE_CRASH
    assert res["terminated"] and not res["truncated"]
    assert res["rewards"][-1] < -19.9
    assert -21.0 < res["ret"] < 0.0


def test_flying_down_is_ground_crash():
    res = fly(start_at(-5.0, 0.0, 0.0), [0.0, 0.0, -1.0, 0.0])
    assert res["outcome"] == GROUND_CRASH
    assert res["terminated"] and not res["truncated"]
    assert res["state"][2] < -1.5
    np.testing.assert_array_equal(res["final"], res["state"].astype(np.float32))
    # -20 ground and -5 outside the box on the last step; idle dense term (vx = 0)
    assert res["rewards"][-1] == pytest.approx(3e-4 * math.pi / 4 - 0.01 - 25.0, abs=1e-12)


@pytest.mark.parametrize(
    "action,axis,side",
    [
        ([0.0, 1.0, 0.0, 0.0], 1, 1),  # left, y > 3
        ([0.0, -1.0, 0.0, 0.0], 1, 0),  # right, y < -3
        ([0.0, 0.0, 1.0, 0.0], 2, 1),  # up, z > 2.5
        ([-1.0, 0.0, 0.0, 0.0], 0, 0),  # back, x < -10
    ],
)
def test_leaving_the_box_is_out_of_bounds(action, axis, side):
    res = fly(start_at(-5.0), action)
    assert res["outcome"] == OUT_OF_BOUNDS
    assert res["terminated"] and not res["truncated"]
    b = spec.BOUNDS_M[axis, side]
    assert (res["state"][axis] > b) if side else (res["state"][axis] < b)
    assert res["rewards"][-1] < -4.9


def test_overshooting_past_the_gate_beside_it_is_out_of_bounds():
    # beside the gate (|y| > 1.2), through x = 0 and out at x > 2 with the passed penalty on the way
    res = fly(start_at(-3.0, 2.0, 0.0), [1.0, 0.0, 0.0, 0.0])
    assert res["outcome"] == OUT_OF_BOUNDS
    assert res["state"][0] > 2.0
    r_last = res["rewards"][-1]
    assert r_last == pytest.approx(3e-4 * math.pi / 4 - 0.05 - 5.0, abs=1e-12)


def test_hovering_times_out():
    res = fly(start_at(-5.0), [0.0, 0.0, 0.0, 0.0], max_steps=2001)
    assert res["outcome"] == TIMEOUT
    assert res["steps"] == spec.MAX_EPISODE_STEPS == 2000
    assert res["truncated"] and not res["terminated"]
    # idle branch every step: 2000 * (3e-4 pi/4 - 0.01)
    assert res["ret"] == pytest.approx(2000 * (3e-4 * math.pi / 4 - 0.01), abs=1e-9)
    assert reward.OUTCOMES[res["outcome"]] == "timeout"


def test_max_episode_steps_override():
    res = fly(start_at(-5.0), [0.0, 0.0, 0.0, 0.0], max_episode_steps=30)
    assert res["outcome"] == TIMEOUT and res["steps"] == 30


# -- reset, seeding ------------------------------------------------------------------------------


def steer(obs, gain_noise=None):
    """Proportional steering toward the gate centre (normalised actions)."""
    a = np.empty((obs.shape[0], 4))
    a[:, 0] = 0.6
    a[:, 1] = np.clip(-1.0 * obs[:, 1], -1, 1)
    a[:, 2] = np.clip(-2.0 * obs[:, 2], -1, 1)
    a[:, 3] = np.clip(-1.5 * obs[:, 3], -1, 1)
    if gain_noise is not None:
        a = np.clip(a + gain_noise, -1, 1)
    return a


def rollout(venv, seed, steps, action_seed=0):
    obs, _ = venv.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [obs]
    rews, dones = [], []
    for _ in range(steps):
        obs, r, te, tr, info = venv.step(steer(obs, rng.uniform(-0.5, 0.5, (venv.num_envs, 4))))
        out.append(obs)
        rews.append(r)
        dones.append(te | tr)
    return np.array(out), np.array(rews), np.array(dones)


def test_reset_draws_starts_in_region_at_rest():
    venv = VecGateFlight(500)
    obs, info = venv.reset(seed=1)
    assert obs.shape == (500, 8) and obs.dtype == np.float32
    assert isinstance(info, dict)
    r = spec.START_REGION
    s = venv.state
    assert np.all(s[:, :4] >= r[:, 0]) and np.all(s[:, :4] <= r[:, 1])
    np.testing.assert_array_equal(s[:, 4:], 0.0)
    # spread over the region
    assert np.all(s[:, :4].min(axis=0) < r[:, 0] + 0.05 * (r[:, 1] - r[:, 0]))
    assert np.all(s[:, :4].max(axis=0) > r[:, 1] - 0.05 * (r[:, 1] - r[:, 0]))
    np.testing.assert_array_equal(obs, s.astype(np.float32))


def test_seeding_reproducible_stochastic():
    a = rollout(VecGateFlight(16, stochastic=True), 7, 300)
    b = rollout(VecGateFlight(16, stochastic=True), 7, 300)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert a[2].sum() > 0  # some episodes ended and were autoreset in the run
    c = rollout(VecGateFlight(16, stochastic=True), 8, 5)
    assert not np.allclose(a[0][0], c[0][0])


def test_drone_i_is_seeded_seed_plus_i():
    n, s = 6, 40
    venv = VecGateFlight(n, stochastic=True)
    obs, _ = venv.reset(seed=s)
    for i in range(n):
        one = VecGateFlight(1, stochastic=True)
        o1, _ = one.reset(seed=s + i)
        np.testing.assert_array_equal(o1[0], obs[i])
        np.testing.assert_array_equal(one.tau[0], venv.tau[i])
        assert one.keys[0] == venv.keys[i]
    assert len(set(venv.keys.tolist())) == n
    # an explicit seed list
    v2 = VecGateFlight(n, stochastic=True)
    o2, _ = v2.reset(seed=[s + i for i in range(n)])
    np.testing.assert_array_equal(o2, obs)


def test_unseeded_reset_continues_the_stream():
    venv = VecGateFlight(4)
    o1, _ = venv.reset(seed=3)
    o2, _ = venv.reset()
    assert not np.allclose(o1, o2)
    o3, _ = venv.reset(seed=3)
    np.testing.assert_array_equal(o1, o3)


def test_reset_with_given_states():
    venv = VecGateFlight(3)
    st = np.array([start_at(-4.0, 0.1 * i, 0.2, -0.1) for i in range(3)])
    st[:, 4] = 0.5
    obs, _ = venv.reset(options={"state": st})
    np.testing.assert_array_equal(obs, st.astype(np.float32))
    np.testing.assert_array_equal(venv.prev_cmd, st[:, 4:])
    # the single-drone form takes a flat 8-vector
    one = VecGateFlight(1)
    o, _ = one.reset(options={"state": st[0].tolist()})
    np.testing.assert_array_equal(o[0], st[0].astype(np.float32))


def test_autoreset_starts_next_episode_same_step():
    venv = VecGateFlight(2)
    venv.reset(seed=0, options={"state": [start_at(-5.0, 2.95), start_at(-5.0)]})
    act = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    for _ in range(50):
        obs, r, te, tr, info = venv.step(act)
        if te[0]:
            break
    assert te[0] and not te[1]
    assert info["outcome"][0] == OUT_OF_BOUNDS and info["outcome"][1] == NONE
    assert info["final_observation"][0, 1] > 3.0
    np.testing.assert_array_equal(info["done_index"], [0])
    # obs[0] is already the next episode's start: in the start region, at rest
    r_ = spec.START_REGION
    assert np.all(obs[0, :4] >= r_[:, 0] - 1e-6) and np.all(obs[0, :4] <= r_[:, 1] + 1e-6)
    np.testing.assert_array_equal(obs[0, 4:], 0.0)
    assert venv.steps[0] == 0 and venv.episode_return[0] == 0.0
    np.testing.assert_array_equal(obs[1], info["final_observation"][1])


def test_no_autoreset_freezes_finished_drones():
    venv = VecGateFlight(2, autoreset=False)
    venv.reset(seed=0, options={"state": [start_at(-5.0, 2.95), start_at(-5.0)]})
    act = np.array([[0.0, 1.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0]])
    for _ in range(50):
        obs, r, te, tr, info = venv.step(act)
        if te[0]:
            break
    assert te[0] and info["outcome"][0] == OUT_OF_BOUNDS
    frozen_obs = obs[0].copy()
    np.testing.assert_array_equal(frozen_obs, info["final_observation"][0])
    assert frozen_obs[1] > 3.0
    frozen_state = venv.state[0].copy()
    x1 = obs[1, 0]
    for _ in range(20):
        obs, r, te, tr, info = venv.step(act)
        np.testing.assert_array_equal(obs[0], frozen_obs)
        np.testing.assert_array_equal(venv.state[0], frozen_state)
        assert r[0] == 0.0 and not te[0] and not tr[0]
        assert info["outcome"][0] == NONE
        assert not te[1]
    assert obs[1, 0] > x1  # the other drone kept flying
    # reset brings it back
    obs, _ = venv.reset(seed=1)
    obs, r, te, tr, info = venv.step(np.zeros((2, 4)))
    assert r[0] != 0.0


def test_vec_steps_match_independent_single_drone_vecs():
    """N drones in one call equal N one-drone envs seeded seed + i (including autoresets)."""
    n, s = 5, 21
    big = VecGateFlight(n, stochastic=True)
    smalls = [VecGateFlight(1, stochastic=True) for _ in range(n)]
    ob, _ = big.reset(seed=s)
    for i, e in enumerate(smalls):
        e.reset(seed=s + i)
    rng = np.random.default_rng(9)
    ends = 0
    for _ in range(400):
        act = steer(ob, rng.uniform(-0.6, 0.6, (n, 4)))
        ob, rb, teb, trb, ib = big.step(act)
        for i, e in enumerate(smalls):
            o, r, te, tr, inf = e.step(act[i:i + 1])
            np.testing.assert_array_equal(o[0], ob[i])
            assert r[0] == rb[i] and te[0] == teb[i] and tr[0] == trb[i]
            assert inf["outcome"][0] == ib["outcome"][i]
            if te[0] or tr[0]:
                ends += 1
                np.testing.assert_array_equal(inf["final_observation"][0],
                                              ib["final_observation"][i])
    assert ends >= 3


# -- bad input -------------------------------------------------------------------------------


def _snapshot(venv):
    return (venv.state.copy(), venv.prev_cmd.copy(), venv.steps.copy(), venv.episode_return.copy())


@pytest.mark.parametrize(
    "action,match",
    [
        (np.array([[np.nan, 0, 0, 0], [0, 0, 0, 0]]), "finite"),
        (np.array([[0, 0, 0, 0], [0, np.inf, 0, 0]]), "finite"),
        (np.array([[0, 0, 0, 0], [0, 0, 0, -np.inf]]), "finite"),
        (np.zeros(4), "shape"),
        (np.zeros((2, 3)), "shape"),
        (np.zeros((3, 4)), "shape"),
        (np.zeros((2, 4, 1)), "shape"),
    ],
)
def test_bad_action_refused_and_state_unchanged(action, match):
    venv = VecGateFlight(2, stochastic=True)
    venv.reset(seed=0)
    venv.step(np.full((2, 4), 0.3))
    before = _snapshot(venv)
    with pytest.raises(ValueError, match=match):
        venv.step(action)
    for x, y in zip(before, _snapshot(venv)):
        np.testing.assert_array_equal(x, y)
    # and the env still works afterwards, as if the bad call never happened
    ref = VecGateFlight(2, stochastic=True)
    ref.reset(seed=0)
    ref.step(np.full((2, 4), 0.3))
    o1 = venv.step(np.full((2, 4), -0.2))[0]
    o2 = ref.step(np.full((2, 4), -0.2))[0]
    np.testing.assert_array_equal(o1, o2)


@pytest.mark.parametrize(
    "state,match",
    [
        ([0.0] * 7, "shape"),
        ([0.0] * 9, "shape"),
        ([[-5.0, 0, 0, 0, 0, 0, 0, 0]] * 3, "shape"),  # 3 rows for 2 drones
        ([[-5.0, 0, 0, 0, 0, 0, 0, 0], [-5.0, 0, np.nan, 0, 0, 0, 0, 0]], "finite"),
        ([[-5.0, 0, 0, 0, 0, 0, 0, np.inf], [-5.0, 0, 0, 0, 0, 0, 0, 0]], "finite"),
    ],
)
def test_bad_reset_state_refused(state, match):
    venv = VecGateFlight(2)
    with pytest.raises(ValueError, match=match):
        venv.reset(seed=0, options={"state": state})


def test_single_drone_bad_state_lengths():
    venv = VecGateFlight(1)
    for bad in ([0.0] * 7, [0.0] * 9, []):
        with pytest.raises(ValueError, match="state"):
            venv.reset(options={"state": bad})
    with pytest.raises(ValueError, match="finite"):
        venv.reset(options={"state": [float("nan")] + [0.0] * 7})


def test_other_misuse():
    with pytest.raises(ValueError, match="num_envs"):
        VecGateFlight(0)
    venv = VecGateFlight(3)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2])


@pytest.mark.parametrize(
    "overrides,name",
    [
        ({"ts_s": 0.0}, "ts_s"),
        ({"ts_s": -0.02}, "ts_s"),
        ({"tau_nominal_s": [0.4, 0.4, 0.0, 0.1]}, "tau_nominal_s"),
        ({"tau_low_s": [0.35, -0.1, 0.08, 0.08]}, "tau_low_s"),
        ({"tau_high_s": [0.45, 0.45, 0.0, 0.13]}, "tau_high_s"),
        ({"vel_noise_std": [0.02, -0.02, 0.02, 0.02]}, "vel_noise_std"),
        ({"pos_noise_std": [0.05, 0.05, -1.0]}, "pos_noise_std"),
        ({"bounds_m": [[-10, 0.05], [-3, 3], [-1.5, 2.5]]}, "bounds_m"),
        ({"not_a_key": 1}, "not_a_key"),
    ],
)
def test_constructor_overrides_validated(overrides, name):
    with pytest.raises(ValueError, match=name):
        VecGateFlight(2, **overrides)


def test_constructor_overrides_applied():
    venv = VecGateFlight(2, stochastic=True, tau_low_s=[0.2] * 4, tau_high_s=[0.2] * 4)
    venv.reset(seed=0)
    np.testing.assert_allclose(venv.tau, 0.2)
    assert venv.config.stochastic
