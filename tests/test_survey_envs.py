"""Gates off their survey through the envs (issue 20 item 3): the rules judge the real gates,
the observation has the surveyed target until the drone comes within ``gate_reveal_m`` of the
real one; the vectorised env equals N single envs with it (the scalar rules path and the
columns path, repeat 1 and 5); without it nothing changes (tests/parity holds the bits)."""
import numpy as np
import pytest

from gate_sim.core.course_file import load_course
from gate_sim.core.course_obs import observe_one
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_env import GateCourseEnv
from gate_sim.envs.course_vec_env import SCALAR_MAX_DRONES, VecGateCourse

CFG = SimConfig(stochastic=True, gate_offsets=True, gate_offset_m=(0.15, 0.15, 0.1),
                gate_offset_yaw_rad=0.2)


def steer(obs):
    """A plain steering law on the observation (the target gate's frame): on to the gate."""
    obs = np.atleast_2d(obs)
    a = np.zeros((obs.shape[0], 4))
    a[:, 0] = np.clip(0.5 - 0.3 * obs[:, 0], -1, 1)
    a[:, 1] = np.clip(-0.8 * obs[:, 1], -1, 1)
    a[:, 2] = np.clip(-0.8 * obs[:, 2], -1, 1)
    a[:, 3] = np.clip(-0.8 * obs[:, 3], -1, 1)
    return a


@pytest.mark.parametrize("layout", ["gate+next", "gate+next+passed"])
@pytest.mark.parametrize("n, repeat", [(3, 1), (3, 5), (9, 1), (9, 5)])
def test_vec_env_equals_single_envs_with_gates_off_their_survey(n, repeat, layout):
    assert (n <= SCALAR_MAX_DRONES) == (n == 3)
    course, seed = "hairpin", 11
    singles = [GateCourseEnv(course=course, observation=layout, config=CFG) for _ in range(n)]
    vec = VecGateCourse(n, course=course, observation=layout, config=CFG)
    obs, _ = vec.reset(seed=seed)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=seed + i)
        np.testing.assert_array_equal(o, obs[i])
        assert vec.courses[i].gates == e.course.gates != e.survey_course.gates
    revealed = passed = 0
    for _ in range(300 // repeat):
        a = steer(obs)
        obs, r, term, trunc, info = vec.step(a, repeat=repeat)
        revealed += int(vec._revealed.sum())
        passed += int(info["passed"].sum())
        for i, e in enumerate(singles):
            total = 0.0
            for _ in range(repeat):
                o, ri, t1, t2, inf = e.step(a[i])
                total += ri
                if t1 or t2:
                    break
            assert (t1, t2) == (bool(term[i]), bool(trunc[i]))
            assert total == r[i]
            if t1 or t2:
                np.testing.assert_array_equal(o, info["final_observation"][i])
                o, _ = e.reset()
                assert e.course.gates == vec.courses[i].gates
            np.testing.assert_array_equal(o, obs[i])
            np.testing.assert_array_equal(e.world_state, vec.world_state[i])
    assert revealed > 0 and passed > 0  # the steering reached and passed gates


def test_the_observation_is_the_surveyed_gate_until_revealed():
    env = GateCourseEnv(course="hairpin", config=CFG)
    obs, _ = env.reset(seed=3)
    real, survey = env.course, env.survey_course
    st = env.world_state
    np.testing.assert_allclose(obs, observe_one(survey, st, 0).astype(np.float32))
    assert not np.allclose(obs, observe_one(real, st, 0).astype(np.float32))
    seen = False
    for _ in range(400):
        obs, _, term, trunc, info = env.step(steer(obs)[0])
        if term or trunc or info["passed"]:
            break
        st = env.world_state
        g = real.gate(0)
        near = np.linalg.norm(st[0:3] - g.position) <= CFG.gate_reveal_m
        seen = seen or near
        want = observe_one(real if seen else survey, st, 0).astype(np.float32)
        np.testing.assert_array_equal(obs, want)
    assert seen


@pytest.mark.parametrize("reveal_m", [0.0, 100.0])
def test_the_passed_gate_is_the_one_last_seen(reveal_m):
    """``gate+next+passed``: the passed gate is the real one if it was revealed by the time it
    was passed, else the surveyed one; the start gate is the real course's (where the drone
    starts). Never revealed (``gate_reveal_m`` 0): the survey's after the first pass; revealed
    at once (100 m): the real course's throughout."""
    layout = "gate+next+passed"
    cfg = SimConfig.from_dict({"gate_reveal_m": reveal_m}, base=CFG)
    env = GateCourseEnv(course="hairpin", observation=layout, config=cfg)
    obs, _ = env.reset(seed=5)
    real, survey = env.course, env.survey_course
    assert real.gates != survey.gates
    passes = 0
    for _ in range(1500):
        st, k = env.world_state, env.target
        if reveal_m:
            want = observe_one(real, st, k, layout)
        else:  # the survey's target and next gate; the passed gate: the real start gate first
            want = observe_one(survey, st, k, layout, passed_course=real if k == 0 else survey)
        np.testing.assert_array_equal(obs, want.astype(np.float32))
        obs, _, term, trunc, info = env.step(steer(obs)[0])
        passes += info["passed"]
        if term or trunc:
            break
    assert passes >= 2


def test_the_rules_judge_the_real_gates():
    """A drone on the surveyed centre line just before a gate whose real frame stands more than
    0.4 m higher or lower crashes into it, where the survey says it would pass."""
    cfg = SimConfig(gate_offsets=True, gate_offset_m=(0.0, 0.0, 0.45), gate_offset_yaw_rad=0.0,
                    gate_reveal_m=0.0)
    env = GateCourseEnv(course="single", config=cfg)
    for seed in range(20):
        env.reset(seed=seed)
        dz = env.course.gate(0).z - env.survey_course.gate(0).z
        if abs(dz) > 0.4:
            break
    else:
        raise AssertionError("no draw 0.4 m off in 20 seeds")
    g = env.survey_course.gate(0)
    start = np.array([g.x - 0.6 * np.cos(g.yaw), g.y - 0.6 * np.sin(g.yaw), g.z, g.yaw,
                      0, 0, 0, 0])
    obs, _ = env.reset(seed=seed, options={"state": start[None]})
    for _ in range(50):
        obs, _, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        if term or trunc:
            break
    assert info.get("outcome") == "gate_crash", info


@pytest.mark.parametrize("kwargs, words", [({"gate_offset_m": -0.1}, "gate_offset_m"),
                                           ({"gate_offset_yaw_rad": 4.0}, "gate_offset_yaw_rad"),
                                           ({"gate_reveal_m": -1.0}, "gate_reveal_m"),
                                           ({"gate_offsets": "yes"}, "gate_offsets")])
def test_bad_survey_settings_name_the_key(kwargs, words):
    with pytest.raises(ValueError, match=words):
        SimConfig(**kwargs)


def test_off_by_default():
    c = SimConfig()
    assert c.gate_survey is None and not c.gate_offsets
    assert SimConfig(gate_offsets=True).gate_survey.offset_m == (0.15, 0.15, 0.15)  # lsy's
    assert SimConfig(gate_offsets=True).gate_survey.yaw_rad == 0.2
    env = GateCourseEnv(course=load_course("hairpin"))
    env.reset(seed=0)
    assert env.course is env.survey_course


def test_the_lockstep_node_and_evaluate_take_it_from_the_sim_config(tmp_path):
    """The lockstep node's env is built on its ``~sim_config``; ``evaluate --sim`` and the
    rollouts fly the same SimConfig: the gate keys carry through both."""
    from gate_sim.ros.sim_params import read_params
    from gate_td3.rollouts import run_episodes

    path = tmp_path / "survey.yaml"
    path.write_text("gate_sim:\n  gate_offsets: true\n")
    params = read_params(lambda name, default: str(path) if name == "sim_config" else default)
    assert params.config.gate_survey is not None
    env = GateCourseEnv(course="hairpin", config=params.config)
    env.reset(seed=0)
    assert env.course.gates != env.survey_course.gates
    off = {"gate_offsets": True}
    a = run_episodes(steer, 8, seed=5, task="hairpin", sim=off)
    b = run_episodes(steer, 8, seed=5, task="hairpin")
    assert [c.gates for c in a["courses"]] != [c.gates for c in b["courses"]]
    assert all(c.name == "hairpin" for c in a["courses"])


def test_the_realtime_node_takes_its_own_switch_else_the_sim_config():
    from gate_sim.core.sim_config import SimConfig
    from gate_sim.ros.realtime_node import realtime_offsets
    from gate_sim.ros.sim_params import RealtimeParams

    rt = RealtimeParams()
    assert realtime_offsets(rt, SimConfig()) is None
    assert realtime_offsets(rt, SimConfig(gate_offsets=True, gate_offset_m=0.1)).offset_m == \
        (0.1, 0.1, 0.1)
    rt.gate_offsets = True
    assert realtime_offsets(rt, SimConfig()).offset_m == (0.15, 0.15, 0.15)
