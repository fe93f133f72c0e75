"""The second plant (gate_sim.core.plant, issue 20 item 4): the second-order response against the
continuous solution, acceleration limits, command latency, the old velocity estimate, the
randomised mix and its draws, config validation, and the default staying the paper's plant.

numpy only (Python 3.8): the vectorised env; vec == single env is tests/test_plant_envs.py.
"""
import math

import numpy as np
import pytest

from gate_sim.core import spec
from gate_sim.core.dynamics import (
    second_order_overshoot,
    second_order_step_continuous,
    second_order_zoh,
)
from gate_sim.core.plant import NAMED_PLANTS, Plant, describe, plant_draws, plant_overrides
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_vec_env import VecGateCourse, VecGateFlight

TS = spec.TS_S
START = [-8.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
STEP_ACTION = [0.5, -0.25, 0.5, 0.2]  # 1 m/s, -0.5 m/s, 0.5 m/s, 0.1 pi rad/s
#: one zeta per axis: under-damped (two), critically damped, over-damped
ZETA = (0.3, 0.7, 1.0, 1.8)
OMEGA = (5.0, 8.0, 12.0, 20.0)


#: a flight volume for long step responses (nothing ends the episode for 10 s)
WIDE = dict(bounds_m=((-60.0, 2.0), (-50.0, 50.0), (-1.5, 50.0)))
FAR = [-50.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]


def _fly(cfg, steps=100, actions=None, repeat=1, n=1, start=START):
    """``(states (steps+1, n, 8), observations (steps+1, n, 8), rewards, env)`` of drones at rest
    at ``start`` given a constant step command (or ``actions(k)`` (n, 4))."""
    venv = VecGateFlight(n, config=cfg, autoreset=False)
    obs, _ = venv.reset(seed=0, options={"state": [start] * n})
    states, obss, rewards = [venv.state.copy()], [obs.copy()], []
    for k in range(steps // repeat):
        a = np.array([STEP_ACTION] * n) if actions is None else actions(k)
        obs, r, _, _, _ = venv.step(a, repeat=repeat)
        states.append(venv.state.copy())
        obss.append(obs.copy())
        rewards.append(r.copy())
    return np.array(states), np.array(obss), np.array(rewards), venv


def _second(**kw):
    return SimConfig(plant="second_order", plant_zeta=ZETA, plant_omega_n_rad_s=OMEGA, **kw)


# -- the response ----------------------------------------------------------------------------

def test_zoh_coefficients_hold_the_steady_state_and_match_the_matrix_exponential():
    for z, w in zip(ZETA + (0.999999, 1.000001), OMEGA + (9.0, 9.0)):
        p11, p12, p21, p22 = second_order_zoh(z, w, TS)
        # a held command u = v, q = 0 stays put: v' = p11 v + (1 - p11) v, q' = p21 (v - v)
        assert p11 + (1.0 - p11) == 1.0
        # expm(A Ts) by a Taylor series with scaling and squaring (numpy only)
        A = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]]) * TS / 2 ** 8
        E, term = np.eye(2), np.eye(2)
        for k in range(1, 30):
            term = term @ A / k
            E = E + term
        for _ in range(8):
            E = E @ E
        np.testing.assert_allclose([[p11, p12], [p21, p22]], E, rtol=1e-11, atol=1e-12)


def test_second_order_step_response_is_the_continuous_one_at_the_samples():
    """ZOH is exact for a held command: every sample equals the analytic solution."""
    states, _, _, venv = _fly(_second(**WIDE), steps=150, start=FAR)
    assert venv.plant is not None and bool(venv.plant.second[0]) and venv.active[0]
    cmd = spec.scale_action(STEP_ACTION)
    t = TS * np.arange(1, 151)
    for axis in range(4):
        v, q = second_order_step_continuous(ZETA[axis], OMEGA[axis], t)
        np.testing.assert_allclose(states[1:, 0, 4 + axis], cmd[axis] * v, rtol=1e-9,
                                   atol=1e-12)
        np.testing.assert_allclose(venv.plant.q[axis, 0], cmd[axis] * q[-1], atol=1e-9)
    # position integrates the velocity: p[k+1] = p[k] + v[k+1] Ts
    np.testing.assert_allclose(np.diff(states[:, 0, 0:3], axis=0), states[1:, 0, 4:7] * TS,
                               atol=1e-12)


def test_overshoot_for_zeta_below_one_and_settling():
    states, _, _, venv = _fly(_second(**WIDE), steps=400, start=FAR)
    assert venv.active[0]
    cmd = spec.scale_action(STEP_ACTION)
    for axis in range(4):
        z, w = ZETA[axis], OMEGA[axis]
        v = states[1:, 0, 4 + axis] / cmd[axis]
        t = TS * np.arange(1, len(v) + 1)
        peak = v.max() - 1.0
        if z < 1.0:
            over = second_order_overshoot(z)
            # the sampled peak is at most the continuous one and near it (50 Hz samples)
            assert over * 0.9 < peak <= over + 1e-12, (axis, peak, over)
            # inside the decay envelope exp(-zeta wn t) / sqrt(1 - zeta^2) at every sample
            env = np.exp(-z * w * t) / math.sqrt(1.0 - z * z)
            assert np.all(np.abs(v - 1.0) <= env + 1e-12)
        else:
            assert peak <= 1e-12  # no overshoot at zeta >= 1
            assert np.all(np.diff(v) >= -1e-15)  # monotone rise
        # settled within 2 %: under-damped once the envelope is below it, critically damped
        # at wn t = 5.84 (1 - exp(-x) (1 + x) = 0.98), over-damped in 4.5 time constants of the
        # slow pole
        if z < 1.0:
            settle = -math.log(0.02 * math.sqrt(1.0 - z * z)) / (z * w)
        elif z == 1.0:
            settle = 5.84 / w
        else:
            settle = 4.5 / (w * (z - math.sqrt(z * z - 1.0)))
        assert np.all(np.abs(v[t >= settle] - 1.0) < 0.02), axis
        assert np.abs(v[t < settle - 2 * TS] - 1.0).max() > 0.015, axis  # and not much before
        assert abs(v[-1] - 1.0) < 1e-4


def test_first_order_plant_path_is_the_papers_step_to_the_bit():
    """A plant that only delays the velocity estimate runs Plant.advance on first-order
    coefficients: the states and rewards are the paper's step's exactly."""
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (60, 4, 4))
    base, _, r0, v0 = _fly(SimConfig(stochastic=True), 60, lambda k: acts[k], n=4)
    late, _, r1, v1 = _fly(SimConfig(stochastic=True, velocity_estimate_delay_steps=1), 60,
                           lambda k: acts[k], n=4)
    assert v0.plant is None and v1.plant is not None
    np.testing.assert_array_equal(late, base)
    np.testing.assert_array_equal(r1, r0)


# -- acceleration limits, latency, the velocity estimate --------------------------------------

@pytest.mark.parametrize("plant", ["second_order", "first_order"])
def test_acceleration_limit_holds_per_axis(plant):
    limit = np.array([1.5, 3.0, 2.0, 4.0])
    cfg = SimConfig(plant=plant, plant_zeta=0.5, plant_omega_n_rad_s=(6.0, 6.0, 20.0, 20.0),
                    plant_accel_limit=tuple(limit))
    rng = np.random.default_rng(0)
    acts = np.sign(rng.uniform(-1, 1, (200, 3, 4)))  # full-scale reversals
    acts[:, :, 2] *= 0.2  # keep z near its start (no ground crash: the drones fly on frozen)
    states, _, _, _ = _fly(cfg, 200, lambda k: acts[k // 10], n=3)
    dv = np.abs(np.diff(states[:, :, 4:8], axis=0)) / TS  # (steps, n, 4)
    assert np.all(dv <= limit + 1e-9), dv.max(axis=(0, 1))
    # and the limit binds on every axis (the unlimited response is faster)
    free, _, _, _ = _fly(SimConfig(plant=plant, plant_zeta=0.5,
                                   plant_omega_n_rad_s=(6.0, 6.0, 20.0, 20.0)),
                         200, lambda k: acts[k // 10], n=3)
    free_dv = np.abs(np.diff(free[:, :, 4:8], axis=0)).max(axis=(0, 1)) / TS
    assert np.all(free_dv > limit)
    np.testing.assert_allclose(dv.max(axis=(0, 1)), limit, rtol=1e-9)


def test_acceleration_limit_of_the_rate_state():
    cfg = _second(plant_accel_limit=(1.0, 1.0, 1.0, 1.0))
    _, _, _, venv = _fly(cfg, 5)
    assert np.all(np.abs(venv.plant.q) <= 1.0)


@pytest.mark.parametrize("d", [1, 2, 4])
def test_latency_delays_the_second_order_response_by_d_periods(d):
    cfg = _second(plant_accel_limit=(1.0, 2.0, 3.0, 4.0))
    base, _, _, _ = _fly(cfg, 80)
    late, _, _, venv = _fly(SimConfig.from_dict(
        {"latency_steps_min": d, "latency_steps_max": d}, base=cfg), 80)
    assert venv.latency.tolist() == [d]
    np.testing.assert_array_equal(late[:d + 1], base[:1].repeat(d + 1, axis=0))
    np.testing.assert_array_equal(late[d:], base[:len(base) - d])


@pytest.mark.parametrize("repeat", [1, 5])
def test_velocity_estimate_is_one_period_old(repeat):
    cfg = _second(velocity_estimate_delay_steps=1)
    rng = np.random.default_rng(2)
    acts = rng.uniform(-1, 1, (60, 1, 4))
    states, obs, rewards, _ = _fly(cfg, 60, lambda k: acts[k], repeat=repeat)
    fresh_s, fresh_o, fresh_r, _ = _fly(_second(), 60, lambda k: acts[k], repeat=repeat)
    # the same flight (the estimate changes only what the policy is shown) ...
    np.testing.assert_array_equal(states, fresh_s)
    np.testing.assert_array_equal(rewards, fresh_r)
    np.testing.assert_array_equal(obs[:, :, 0:4], fresh_o[:, :, 0:4])
    # ... and its observation's velocities are those of one period before (the paper's gate
    # frame is the state's): at the start the start velocity
    np.testing.assert_array_equal(obs[0, 0, 4:8], np.float32(START[4:8]))
    if repeat == 1:
        np.testing.assert_array_equal(obs[1:, 0, 4:8], states[:-1, 0, 4:8].astype(np.float32))
    else:  # one period before the decision's last: replay the periods singly
        single, _, _, _ = _fly(cfg, 60, lambda k: acts[k // repeat])
        np.testing.assert_array_equal(obs[1:, 0, 4:8],
                                      single[repeat - 1:-1:repeat, 0, 4:8].astype(np.float32))
    assert np.any(obs[1:, 0, 4:8] != fresh_o[1:, 0, 4:8])


def test_velocity_estimate_on_a_course_in_the_target_gates_frame():
    cfg = SimConfig(stochastic=True, velocity_estimate_delay_steps=1)
    venv = VecGateCourse(6, course="random:4", observation="gate+next", config=cfg)
    ref = VecGateCourse(6, course="random:4", observation="gate+next",
                        config=SimConfig(stochastic=True))
    o1, _ = venv.reset(seed=3)
    o0, _ = ref.reset(seed=3)
    np.testing.assert_array_equal(o1, o0)
    rng = np.random.default_rng(3)
    for _ in range(40):
        a = rng.uniform(-1, 1, (6, 4))
        prev = ref.world_state.copy()
        targets = ref.target.copy()
        o0, r0, _, _, i0 = ref.step(a)
        o1, r1, _, _, i1 = venv.step(a)
        np.testing.assert_array_equal(r1, r0)
        keep = ~np.isin(np.arange(6), i0.get("done_index", []))
        keep &= ref.target == targets  # the target frame is the same before and after
        np.testing.assert_array_equal(o1[:, 0:4], o0[:, 0:4])
        np.testing.assert_array_equal(o1[:, 8:], o0[:, 8:])
        # the velocity of the period before, rotated into the (current) target's frame
        yaw = np.array([c.gate_array()[t, 3] for c, t in zip(ref.courses, ref.target)])
        c, s = np.cos(yaw), np.sin(yaw)
        want = np.stack([c * prev[:, 4] + s * prev[:, 5], -s * prev[:, 4] + c * prev[:, 5],
                         prev[:, 6], prev[:, 7]], axis=1)
        np.testing.assert_allclose(o1[keep, 4:8], want[keep], atol=1e-5)


# -- the randomised mix ------------------------------------------------------------------------

def _mix(**kw):
    return SimConfig.from_dict(dict(NAMED_PLANTS["mix"], **kw))


def test_randomised_draws_stay_in_their_ranges_and_mix_both_plants():
    cfg = _mix()
    n = 4000
    d = plant_draws(cfg, np.arange(n, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15))
    share = float(np.mean(d.second))
    assert abs(share - 0.5) < 4 * math.sqrt(0.25 / n)  # both kinds, about half each
    s = d.second
    for field, got in (("plant_zeta_range", d.zeta), ("plant_omega_n_range_rad_s", d.omega_n),
                       ("plant_accel_limit_range", d.accel_limit)):
        r = np.asarray(getattr(cfg, field))
        assert np.all(got[s] >= r[:, 0]) and np.all(got[s] <= r[:, 1]), field
        # spread over the range, not one value
        assert np.all(got[s].min(axis=0) < r[:, 0] + 0.05 * (r[:, 1] - r[:, 0]))
        assert np.all(got[s].max(axis=0) > r[:, 1] - 0.05 * (r[:, 1] - r[:, 0]))
    # a first-order draw is the paper's plant: no limit, a fresh velocity estimate
    assert np.all(np.isinf(d.accel_limit[~s])) and not np.any(d.vel_delay[~s])
    assert np.all(d.vel_delay[s])


@pytest.mark.parametrize("p, want", [(0.0, True), (1.0, False)])
def test_mix_probability_ends(p, want):
    d = plant_draws(_mix(plant_first_order_prob=p), np.arange(500, dtype=np.uint64))
    assert np.all(d.second == want)


def test_mix_draws_are_per_episode_and_reproducible():
    cfg = _mix(stochastic=True)
    a = VecGateFlight(64, config=cfg)
    b = VecGateFlight(64, config=cfg)
    a.reset(seed=7)
    b.reset(seed=7)
    for name in ("second", "zeta", "omega_n", "accel_limit", "p11", "p12", "p21", "p22"):
        np.testing.assert_array_equal(getattr(a.plant, name), getattr(b.plant, name))
    assert 0 < np.count_nonzero(a.plant.second) < 64
    before = a.plant.zeta.copy()
    a.reset(seed=8)
    assert not np.array_equal(a.plant.zeta, before)
    # autoreset draws the next episode's plant: fly into the ground until every drone restarted
    kinds = set()
    down = np.tile([0.0, 0.0, -1.0, 0.0], (64, 1))
    z0 = a.plant.zeta.copy()
    for _ in range(200):
        _, _, _, _, info = a.step(down, repeat=5)
        kinds.update(a.plant.second.tolist())
    assert kinds == {True, False}
    assert np.count_nonzero(np.any(a.plant.zeta != z0, axis=0)) > 32


def test_first_order_drones_of_a_mix_fly_the_papers_plant_to_the_bit():
    cfg = _mix(stochastic=True, velocity_estimate_delay_steps=0, latency_steps_max=0)
    mixed = VecGateCourse(16, course="random:3", config=cfg, autoreset=False)
    paper = VecGateCourse(16, course="random:3", config=SimConfig(stochastic=True),
                          autoreset=False)
    mixed.reset(seed=11)
    paper.reset(seed=11)
    first = ~mixed.plant.second
    assert 0 < np.count_nonzero(first) < 16
    rng = np.random.default_rng(4)
    for _ in range(100):
        a = rng.uniform(-1, 1, (16, 4))
        o1, r1, _, _, _ = mixed.step(a)
        o0, r0, _, _, _ = paper.step(a)
        np.testing.assert_array_equal(mixed.world_state[first], paper.world_state[first])
        np.testing.assert_array_equal(o1[first], o0[first])
        np.testing.assert_array_equal(r1[first], r0[first])
    assert not np.array_equal(mixed.world_state[~first], paper.world_state[~first])


def test_plant_state_of_frozen_drones_is_kept():
    """autoreset=False: a finished drone's plant state and observation stay as they ended."""
    cfg = _mix(stochastic=True)
    venv = VecGateFlight(4, config=cfg, autoreset=False)
    venv.reset(seed=1, options={"state": [START, START, [-8, 0, -1.4, 0, 0, 0, 0, 0], START]})
    down = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, -1, 0], [0, 0, 0, 0]], dtype=float)
    done_obs = None
    for _ in range(30):
        obs, _, term, _, info = venv.step(down)
        if done_obs is None and term[2]:
            done_obs, q, v_est = obs[2].copy(), venv.plant.q[:, 2].copy(), \
                venv.plant.v_est[:, 2].copy()
    assert done_obs is not None and not venv.active[2]
    np.testing.assert_array_equal(obs[2], done_obs)
    np.testing.assert_array_equal(venv.plant.q[:, 2], q)
    np.testing.assert_array_equal(venv.plant.v_est[:, 2], v_est)


# -- config, the default, named plants ---------------------------------------------------------

def test_default_is_the_papers_plant_and_holds_none():
    cfg = SimConfig()
    assert not cfg.plant_active
    assert VecGateFlight(2).plant is None
    assert VecGateCourse(2, config=SimConfig(stochastic=True)).plant is None
    assert describe(cfg) == "first_order (the paper's)"
    # an acceleration limit of 0 / inf is none: still the paper's plant
    assert not SimConfig(plant_accel_limit=(0.0, math.inf, 0.0, 0.0)).plant_active


@pytest.mark.parametrize("name, value", [
    ("plant", "third_order"),
    ("plant_zeta", 0.0),
    ("plant_zeta", (0.7, 0.7, -0.1, 0.7)),
    ("plant_zeta", "stiff"),
    ("plant_omega_n_rad_s", 0.0),
    ("plant_omega_n_rad_s", (5.0, 5.0, math.nan, 5.0)),
    ("plant_omega_n_rad_s", (5.0, 5.0, 5.0)),
    ("plant_accel_limit", -1.0),
    ("plant_accel_limit", (3.0, 3.0, math.nan, 3.0)),
    ("velocity_estimate_delay_steps", 2),
    ("velocity_estimate_delay_steps", -1),
    ("plant_randomize", "sometimes"),
    ("plant_first_order_prob", 1.5),
    ("plant_first_order_prob", -0.1),
    ("plant_zeta_range", (1.0, 0.5)),  # low > high
    ("plant_zeta_range", (0.0, 0.5)),  # low <= 0
    ("plant_zeta_range", (0.5, math.inf)),
    ("plant_omega_n_range_rad_s", ((3.0, 6.0),) * 3),
    ("plant_accel_limit_range", (0.0, 5.0)),
    ("plant_accel_limit_range", (math.inf, 5.0)),
    ("plant_accel_limit_range", ((2.0, 3.0), (2.0, 3.0), (-1.0, 3.0), (2.0, 3.0))),
])
def test_bad_plant_parameter_refused_naming_it(name, value):
    with pytest.raises(ValueError, match=name):
        SimConfig(**{name: value})
    with pytest.raises(ValueError, match=name):
        SimConfig.from_dict({name: list(value) if isinstance(value, tuple) else value})


def test_negative_latency_refused():
    with pytest.raises(ValueError, match="latency_steps"):
        SimConfig.from_dict(dict(NAMED_PLANTS["second_order"], latency_steps_min=-1))


def test_one_value_for_all_axes_and_yaml_overlay(tmp_path):
    c = SimConfig.from_dict({"plant_zeta": 0.5, "plant_accel_limit": 3,
                             "plant_zeta_range": [0.6, 0.9]})
    assert c.plant_zeta == (0.5,) * 4 and c.plant_accel_limit == (3.0,) * 4
    assert c.plant_zeta_range == ((0.6, 0.9),) * 4
    assert SimConfig.from_dict(c.to_dict()) == c
    path = tmp_path / "plant.yaml"
    path.write_text("gate_sim:\n  plant: second_order\n  plant_zeta: [0.6, 0.6, 0.8, 0.8]\n"
                    "  plant_accel_limit: [3, 3, 4, .inf]\n  velocity_estimate_delay_steps: 1\n")
    y = SimConfig.from_yaml(str(path))
    assert y.plant == "second_order" and y.plant_zeta == (0.6, 0.6, 0.8, 0.8)
    assert y.plant_accel_limit[3] == math.inf and y.plant_active
    assert plant_overrides(str(path))["plant"] == "second_order"


def test_named_plants_and_plant_files(tmp_path):
    for name in NAMED_PLANTS:
        SimConfig.from_dict(plant_overrides(name))
    assert plant_overrides("first_order") == {}
    assert SimConfig.from_dict(plant_overrides("second_order")).plant_active
    with pytest.raises(ValueError, match="neither a named plant"):
        plant_overrides("fourth_order")
    with pytest.raises(ValueError, match="cannot be read"):
        plant_overrides(str(tmp_path / "missing.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: second_order\nplant_zeta: -0.5\n")
    with pytest.raises(ValueError, match="plant_zeta must be > 0"):
        plant_overrides(str(bad))
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n")
    with pytest.raises(ValueError, match="expected a mapping"):
        plant_overrides(str(listed))


def test_plant_state_for_one_drone_and_clear():
    p = Plant(TS)
    cfg = _second(plant_accel_limit=2.0, velocity_estimate_delay_steps=1)
    d = plant_draws(cfg, np.array([5], dtype=np.uint64))
    p.start(d, np.zeros((1, 4)), np.zeros((1, 4)), np.ones((1, 4)))
    assert bool(p.second) and bool(p.vel_delay)
    np.testing.assert_array_equal(p.v_est, 1.0)
    pose, vel, prev = np.zeros(4), np.ones(4), np.ones(4)
    p.advance(pose, vel, np.full(4, 3.0), prev, TS)
    np.testing.assert_allclose(vel, 1.0 + np.minimum(2.0 * TS, vel - 1.0 + 1e-12), atol=1e-12)
    np.testing.assert_array_equal(prev, 3.0)
    np.testing.assert_array_equal(p.v_est, 1.0)
    p.clear()
    np.testing.assert_array_equal(p.q, 0.0)
    np.testing.assert_array_equal(p.v_est, 0.0)
