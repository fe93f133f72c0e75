"""The course envs: gymnasium's check_env, vectorised == single bit for bit, the PD baseline on
the paper's gate as a course, seeding, reset options and bad input."""
import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gate_sim  # noqa: F401  (registers the ids)
from gate_policy.pd import PDController
from gate_sim.core import spec
from gate_sim.core.course_file import CourseError, load_course
from gate_sim.core.course_obs import OBS_LAYOUTS
from gate_sim.core.course_rules import COURSE_OUTCOMES, FINISHED
from gate_sim.core.course_source import random_course
from gate_sim.core.reward import NONE
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_env import GateCourseEnv, step_repeated
from gate_sim.envs.course_vec_env import VecGateCourse


@pytest.mark.parametrize("course,layout", [("random:3", "gate"), ("random:2", "gate+next"),
                                           ("hairpin", "gate+next"), ("single", "gate"),
                                           ("random:3", "gate+next+passed"),
                                           ("hairpin", "gate+next+passed")])
def test_check_env(course, layout):
    env = gymnasium.make("gate_sim/GateCourse-v0", course=course, observation=layout,
                         stochastic=True)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (len(OBS_LAYOUTS[layout]),)
    assert env.unwrapped.obs_names == OBS_LAYOUTS[layout]


def _vec_run(n, seed, course, layout, cfg, repeat, decisions):
    """Fly ``n`` drones with PD + per-drone noise actions; record everything per drone."""
    venv = VecGateCourse(n, course=course, observation=layout, config=cfg)
    obs, _ = venv.reset(seed=seed)
    pd = PDController()
    rng = np.random.default_rng(123)
    log = [[] for _ in range(n)]
    first = obs.copy()
    for _ in range(decisions):
        act = np.clip(pd(obs[:, :8]) + rng.normal(0.0, 0.4, (n, 4)), -1.2, 1.2)
        obs, r, term, trunc, info = venv.step(act, repeat=repeat)
        for i in range(n):
            done = bool(term[i] or trunc[i])
            log[i].append(dict(act=act[i].copy(), obs=obs[i].copy(), r=float(r[i]),
                               term=bool(term[i]), trunc=bool(trunc[i]),
                               outcome=int(info["outcome"][i]), target=int(info["target"][i]),
                               passed=int(info["gates_passed"][i]),
                               final=info["final_observation"][i].copy() if done else None))
    return first, log


@pytest.mark.parametrize("layout", ["gate+next", "gate+next+passed"])
@pytest.mark.parametrize("repeat", [1, 3])
@pytest.mark.parametrize("n", [2, 5])  # 2: the rules drone by drone (SCALAR_MAX_DRONES), 5: columns
def test_vectorised_drone_i_equals_the_single_env_with_its_seed(repeat, n, layout):
    from gate_sim.envs.course_vec_env import SCALAR_MAX_DRONES

    assert 2 <= SCALAR_MAX_DRONES < 5
    cfg = SimConfig(stochastic=True, latency_steps_min=0, latency_steps_max=2)
    seed = 40
    first, log = _vec_run(n, seed, "random:2", layout, cfg, repeat, 4500 // n // repeat)
    episodes = outcomes = 0
    for i in range(n):
        env = GateCourseEnv(course="random:2", observation=layout, config=cfg)
        obs, info = env.reset(seed=seed + i)
        assert np.array_equal(obs, first[i])
        for rec in log[i]:
            obs, r, term, trunc, info, _ = step_repeated(env, rec["act"], repeat)
            if term or trunc:
                episodes += 1
                outcomes += info["outcome"] == COURSE_OUTCOMES[FINISHED]
                assert np.array_equal(obs, rec["final"])
                assert COURSE_OUTCOMES.index(info["outcome"]) == rec["outcome"]
                obs, _ = env.reset()
            else:
                assert rec["outcome"] == NONE
            assert np.array_equal(obs, rec["obs"])
            assert r == rec["r"] and (term, trunc) == (rec["term"], rec["trunc"])
            assert (info["target"], info["gates_passed"]) == (rec["target"], rec["passed"])
    assert episodes >= 5 and outcomes >= 1, (episodes, outcomes)  # autoresets compared too


def test_pd_chained_finishes_the_papers_gate_as_a_course():
    """The PD baseline on obs[:8] flies the named `single` course to `finished`, stochastic."""
    venv = VecGateCourse(32, course="single", stochastic=True, autoreset=False)
    obs, _ = venv.reset(seed=0)
    pd = PDController()
    outcome = np.zeros(32, np.int8)
    length = np.zeros(32, np.int64)
    while venv.active.any():
        obs, _, _, _, info = venv.step(pd(obs[:, :8]))
        if "done_index" in info:
            idx = info["done_index"]
            outcome[idx], length[idx] = info["outcome"][idx], info["episode_length"][idx]
    assert np.all(outcome == FINISHED), outcome
    lap = length * spec.TS_S
    lb = load_course("single").lower_bound_s()
    assert np.all(lap > lb) and np.all(lap < 4 * lb)


def test_seeds_are_deterministic_and_random_courses_vary_per_episode():
    env = GateCourseEnv(course="random:4", stochastic=True)
    o1, i1 = env.reset(seed=3)
    c1 = env.course.to_dict()
    o2, i2 = env.reset(seed=3)
    assert np.array_equal(o1, o2) and env.course.to_dict() == c1
    assert np.array_equal(i1["tau"], i2["tau"])
    env.reset()
    assert env.course.to_dict() != c1  # a new course per reset
    # the course of an episode is random_course on the env's generator, before the episode key
    assert c1 == random_course(np.random.default_rng(3), 4).to_dict()
    # vec: drone i with seed s + i draws the same courses
    venv = VecGateCourse(3, course="random:4")
    venv.reset(seed=3)
    assert venv.courses[0].to_dict() == c1 and venv.courses[1].to_dict() != c1


def test_physics_in_the_world_frame_with_gate_frame_commands():
    """A full-forward command in a gate facing +y moves the drone along world +y; the world
    velocity follows the paper's lag per world axis (tau_x on world x)."""
    course = {"name": "north", "flight_volume": {"x": [-6, 6], "y": [-8, 8], "z": [0, 4]},
              "floor_z": 0.0, "start": [0.0, -6.0, 1.5, math.pi / 2],
              "gates": [[0.0, 0.0, 1.5, math.pi / 2]]}
    from gate_sim.core.course_file import course_from_dict

    env = GateCourseEnv(course=course_from_dict(course))
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs[:4], [-6.0, 0.0, 0.0, 0.0], atol=1e-6)
    for _ in range(50):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0, 0.0]))
    ws = env.world_state
    a = 0.02 / (2 * 0.4 + 0.02)
    b = (2 * 0.4 - 0.02) / (2 * 0.4 + 0.02)
    v = 0.0
    prev = 0.0
    for _ in range(50):
        v = a * (2.0 + prev) + b * v
        prev = 2.0
    assert ws[5] == pytest.approx(v, rel=1e-12) and abs(ws[4]) < 1e-12
    assert obs[4] == pytest.approx(v, rel=1e-6)  # gate-frame forward speed
    while not (term or trunc):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0, 0.0]))
    assert info["outcome"] == "finished" and info["gates_passed"] == 1 and r > 300.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))


def test_reset_options_course_and_state_and_info():
    env = GateCourseEnv(course="random:3", observation="gate+next")
    obs, info = env.reset(seed=1, options={"course": "hairpin"})
    hp = load_course("hairpin")
    assert info["course"] == "hairpin" and info["n_gates"] == 7 and info["target"] == 0
    np.testing.assert_allclose(env.world_state[:4], hp.start)
    state = [-2.53, -3.0, 1.0, 0.0, 2.0, 0.0, 0.0, 0.0]  # 3 cm before gate 0, at 2 m/s
    obs, info = env.reset(options={"state": state})
    assert env.course.name == "hairpin"  # the course option stays in force
    obs, r, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0, 0.0]))
    assert info["passed"] and info["target"] == 1 and info["gates_passed"] == 1 and r > 300
    assert not term
    # the observation switched to gate 1 (yaw 0); its "next" part is gate 2 in gate 1's frame
    ws, g1, g2 = env.world_state, hp.gates[1], hp.gates[2]
    np.testing.assert_allclose(obs[:3], ws[:3] - g1.position, atol=1e-5)
    np.testing.assert_allclose(obs[8:], [g2.x - g1.x, g2.y - g1.y, g2.z - g1.z, g2.yaw],
                               atol=1e-5)


def test_vec_info_and_bad_input():
    venv = VecGateCourse(2, course=["single", "random:2"], observation="gate+next")
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 4)))
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 12) and obs.dtype == np.float32
    assert [c.n_gates for c in venv.courses] == [1, 2]
    assert venv.world_state.shape == (2, 8)
    np.testing.assert_allclose(venv.gate_state(), obs[:, :8], atol=1e-5)
    _, _, _, _, info = venv.step(np.zeros((2, 4)))
    for key in ("outcome", "target", "gates_passed", "passed"):
        assert info[key].shape == (2,)
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((2, 4), np.nan))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="state"):
        venv.reset(options={"state": np.zeros((2, 7))})
    with pytest.raises(CourseError, match="2 entries"):
        VecGateCourse(2, course=["single"])
    with pytest.raises(CourseError, match="unknown course"):
        VecGateCourse(1, course="nowhere")
    with pytest.raises(ValueError, match="observation layout"):
        VecGateCourse(1, observation="next")
    env = GateCourseEnv(course="single")
    with pytest.raises(ValueError, match="larger"):
        env.reset(options={"course": "hairpin"})  # 16 x 12 m does not fit the 12 x 6 m space
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


def test_timeout_is_per_gate_and_truncates():
    venv = VecGateCourse(1, course="single", autoreset=False, max_episode_steps=30)
    venv.reset(seed=0)
    for k in range(30):
        _, _, term, trunc, info = venv.step(np.zeros((1, 4)))
    assert trunc[0] and not term[0] and COURSE_OUTCOMES[info["outcome"][0]] == "timeout"
    assert info["episode_length"][0] == 30


@pytest.mark.parametrize("stochastic", [False, True])
def test_papers_gate_few_drones_equal_many(stochastic):
    """The paper's gate (overlap rule, additive penalties): the rules drone by drone (N = 2) give
    the bits of the vectorised rules (N = 6) for the same drones."""
    from gate_sim.envs.course_vec_env import VecGateFlight

    few, many = VecGateFlight(2, stochastic=stochastic), VecGateFlight(6, stochastic=stochastic)
    a, _ = few.reset(seed=7)
    b, _ = many.reset(seed=7)
    rng = np.random.default_rng(0)
    ends = set()
    for _ in range(600):
        act = rng.uniform(-1.0, 1.0, (6, 4))
        act[:, 0] = np.abs(act[:, 0])  # toward the gate, so some episodes pass it
        a, ra, ta, ua, ia = few.step(act[:2])
        b, rb, tb, ub, ib = many.step(act)
        assert np.array_equal(a, b[:2]) and np.array_equal(ra, rb[:2])
        assert np.array_equal(ta, tb[:2]) and np.array_equal(ua, ub[:2])
        assert np.array_equal(ia["outcome"], ib["outcome"][:2])
        ends.update(ia["outcome"][ta | ua].tolist())
    assert len(ends) >= 2, ends  # more than one kind of episode end compared


def test_the_envs_draw_the_named_ranges():
    """Issue 20: random:N:v1 draws the legacy ranges in the envs, random:N the wide ones."""
    from gate_sim.core import course_rules
    from gate_sim.core.course_source import LEGACY

    env = GateCourseEnv(course="random:4:v1")
    _, info = env.reset(seed=3)
    assert info["course"] == "random:4:v1"
    assert env.course.to_dict() == random_course(
        np.random.default_rng(3), 4, ranges=LEGACY).to_dict()
    venv = VecGateCourse(2, course="random:3", observation="gate+next")
    venv.reset(seed=5)
    for i, c in enumerate(venv.courses):  # drone i seeded 5 + i, its course drawn first
        assert c.name == "random:3"
        assert c.to_dict() == random_course(np.random.default_rng(5 + i), 3).to_dict()
        assert course_rules.segment_violations(c, 0.5) == []
