"""The lockstep gate_sim node's course episodes and the training bridge's course mode, wired
together in one process without a ROS master (the messages are handed over in memory by
``tests/parity/parity_lib.wire``; the rostest tests/ros/gate_sim_course.test does the same
through ROS):

* the bridge's course observation (8, 12 and 16 values), reward, outcome, target and gates passed
  equal GateCourseEnv's for the same node seed and actions (course_period == VecGateCourse);
* a reset's ``course`` field: empty = the node's ~course, a name, random:N drawn from the seed,
  YAML text; the response carries the course's name, YAML and gates; a bad course is a
  ServiceException naming it;
* the one-drone GateBridgeVecEnv (the ros backend's) in course mode == a one-drone VecGateCourse
  (info target / gates_passed / passed, same-step autoreset);
* the single-gate node path is unchanged (outcome fields of the single gate).
"""
import numpy as np
import pytest
from workspace import require

# a missing workspace fails, not skips, this module (tests/workspace.py)
rospy = require("rospy")
ResetRequest = require("gate_sim.srv").ResetRequest  # the built devel space's messages

from parity.parity_lib import wire  # noqa: E402 (tests/parity: the in-memory node + bridge)

from gate_sim.core import spec  # noqa: E402
from gate_sim.core.course_file import load_course  # noqa: E402
from gate_sim.core.sim_config import SimConfig  # noqa: E402
from gate_sim.envs.course_env import GateCourseEnv  # noqa: E402
from gate_sim.envs.course_vec_env import VecGateCourse  # noqa: E402
from gate_td3.bridge_env import GateBridgeVecEnv, course_period  # noqa: E402


def pd(obs):
    x, y, z, yaw, vx, vy, vz, wz = np.asarray(obs, dtype=np.float64)[:8]
    return spec.unscale_command([1.5, -1.5 * y - 0.3 * vy, -1.5 * z - 0.3 * vz,
                                 -2.0 * yaw - 0.2 * wz]).astype(np.float32)


@pytest.mark.parametrize("course,observation,stochastic", [
    ("random:5", "gate+next", True), ("slalom", "gate", False), ("hairpin", "gate+next", True),
    ("random:4", "gate+next+passed", True), ("hairpin", "gate+next+passed", False)])
def test_bridge_course_episode_equals_the_course_env(course, observation, stochastic):
    cfg = SimConfig(stochastic=stochastic)
    node, bridge = wire({"stochastic": stochastic}, course, observation)
    rng = np.random.default_rng(0)
    for episode in range(3):
        obs, info = bridge.reset(seed=episode)
        env = GateCourseEnv(course=course, observation=observation, config=cfg)
        e_obs, e_info = env.reset(seed=info["node_seed"])
        np.testing.assert_array_equal(bridge.course.gate_array(), env.course.gate_array())
        assert obs.shape == (len(bridge.obs_names),) == e_obs.shape
        np.testing.assert_allclose(obs, e_obs, atol=1e-6)
        np.testing.assert_array_equal(info["tau"], e_info["tau"])
        assert bridge.observation_space.contains(obs)
        for k in range(3000):
            action = np.clip(pd(obs) + rng.normal(0, 0.2, 4), -1, 1).astype(np.float32)
            obs, r, term, trunc, inf = bridge.step(action)
            e_obs, e_r, e_term, e_trunc, e_inf = env.step(action)
            np.testing.assert_allclose(bridge.world_state, env.world_state, rtol=0, atol=1e-9)
            np.testing.assert_allclose(obs, e_obs, atol=1e-5)
            assert r == pytest.approx(e_r, abs=1e-6)
            assert (term, trunc) == (e_term, e_trunc)
            for key in ("target", "gates_passed", "passed", "n_gates", "course"):
                assert inf[key] == e_inf[key], key
            if term or trunc:
                assert inf["outcome"] == e_inf["outcome"]
                break
        out = node._outcome_pub.sent[-1]
        assert out.outcome == inf["outcome"] and out.course == env.course.name
        assert out.target_gate == inf["target"] and out.gates_passed == inf["gates_passed"]
        assert out.steps == k + 1
        np.testing.assert_allclose(out.final_state, env.world_state, atol=1e-12)
    assert bridge.disagreements == 0


def test_course_period_equals_vec_gate_course():
    """The bridge's one-period reward / rules on recorded world states == VecGateCourse's."""
    venv = VecGateCourse(1, course="random:4", observation="gate+next", autoreset=False,
                         stochastic=True)
    venv.reset(seed=3)
    course = venv.courses[0]
    prev, target, since = venv.world_state[0].copy(), 0, 0
    rng = np.random.default_rng(1)
    for k in range(1500):
        obs = venv._observation()[0]
        act = np.clip(pd(obs) + rng.normal(0, 0.3, 4), -1, 1)[None]
        _, r, term, trunc, info = venv.step(act)
        now = venv.world_state[0].copy()
        rb, code, passed, since = course_period(course, prev, now, target, since,
                                                venv.config.max_episode_steps)
        assert rb == pytest.approx(float(r[0]), abs=1e-9)
        assert code == int(info["outcome"][0])
        target += int(passed)
        assert target == int(info["target"][0])
        prev = now
        if term[0] or trunc[0]:
            break
    assert k > 10


def test_reset_course_field_and_response():
    node, bridge = wire({"course": "slalom", "seed": 4})
    slalom = load_course("slalom")
    resp = node._on_reset(ResetRequest(seed=1, course=""))  # the node's own ~course
    assert resp.course == "slalom"
    np.testing.assert_array_equal(np.reshape(resp.gates, (-1, 4)), slalom.gate_array())
    np.testing.assert_array_equal(resp.state, slalom.start_state())
    assert "gates:" in resp.course_yaml
    resp = node._on_reset(ResetRequest(seed=9, course="random:3"))
    env = GateCourseEnv(course="random:3")
    env.reset(seed=9)
    np.testing.assert_array_equal(np.reshape(resp.gates, (-1, 4)), env.course.gate_array())
    np.testing.assert_array_equal(resp.state, env.world_state)
    # YAML text comes back as the same course
    resp2 = node._on_reset(ResetRequest(seed=0, course=resp.course_yaml))
    assert list(resp2.gates) == list(resp.gates)
    # a world start state
    state = [-6.0, 0.5, 1.0, 0.1, 0.5, 0.0, 0.0, 0.0]
    resp = node._on_reset(ResetRequest(seed=0, course="hairpin", use_state=True, state=state))
    assert list(resp.state) == state and resp.course == "hairpin"
    for bad, needle in (("random:x", "random:N"), ("nope", "unknown course"),
                        ("name: x\nstart: [0, 0, 1, 0]\n", "flight_volume")):
        with pytest.raises(rospy.ServiceException) as e:
            node._on_reset(ResetRequest(seed=0, course=bad))
        assert needle in str(e.value)


def test_single_gate_node_outcome_fields_and_course_on_demand():
    node, bridge = wire({"gate_x": 1.0, "gate_yaw": 0.5})
    obs, info = bridge.reset(seed=0, options={"state": [-1.5, 0, 0, 0, 0, 0, 0, 0]})
    assert obs.shape == (8,) and "target" not in info
    for _ in range(200):
        obs, r, term, trunc, inf = bridge.step(np.array([0.5, 0, 0, 0], np.float32))
        if term or trunc:
            break
    out = node._outcome_pub.sent[-1]
    assert (out.outcome, out.course, out.target_gate, out.gates_passed) == ("success", "", 0, 1)
    resp = node._on_reset(ResetRequest(seed=0))
    assert resp.course == "" and resp.course_yaml == "" and list(resp.gates) == [1.0, 0, 0, 0.5]
    # a single-gate node flies a course when a reset asks for one
    resp = node._on_reset(ResetRequest(seed=0, course="slalom"))
    assert resp.course == "slalom" and node._course is not None


@pytest.mark.parametrize("observation", ["gate+next", "gate+next+passed"])
def test_bridge_vec_env_course_mode_equals_vec_gate_course(observation):
    """Deterministic fixed course: the trajectory does not depend on the seed."""
    cfg = SimConfig(stochastic=False)
    node, bridge = wire({}, "slalom", observation, cfg)
    benv = GateBridgeVecEnv(1, connect=False, config=cfg, course="slalom",
                            observation=observation)
    benv.envs = [bridge]
    venv = VecGateCourse(1, course="slalom", observation=observation, config=cfg)
    assert benv.obs_dim == venv.obs_dim == len(bridge.obs_names)
    b_obs, _ = benv.reset(seed=0)
    v_obs, _ = venv.reset(seed=0)
    np.testing.assert_allclose(b_obs, v_obs, atol=1e-6)
    ends = 0
    for k in range(1200):
        act = pd(b_obs[0])[None]
        if k % 97 < 20:
            act = np.array([[1.0, 1.0, 0.0, 0.0]], np.float32)
        b = benv.step(act, repeat=3)
        v = venv.step(act, repeat=3)
        np.testing.assert_allclose(b[0], v[0], atol=1e-5)
        np.testing.assert_allclose(b[1], v[1], atol=1e-6)
        for i in (2, 3):
            np.testing.assert_array_equal(b[i], v[i])
        for key in ("outcome", "target", "gates_passed", "passed"):
            np.testing.assert_array_equal(b[4][key], v[4][key], key)
        if "done_index" in v[4]:
            ends += 1
            np.testing.assert_allclose(b[4]["final_observation"], v[4]["final_observation"],
                                       atol=1e-5)
            np.testing.assert_allclose(b[4]["episode_return"], v[4]["episode_return"],
                                       atol=1e-5)
            np.testing.assert_array_equal(b[4]["episode_length"], v[4]["episode_length"])
        b_obs = b[0]
    assert ends >= 2


@pytest.mark.parametrize("observation", ["gate+next", "gate+next+passed"])
def test_single_gate_bridge_refuses_course_layouts(observation):
    """The single-gate bridge gives the paper's 8 values: a course layout (the next gate, the
    passed gate) needs ``course=`` and is refused without one, naming the layout."""
    from gate_td3.bridge_env import GateBridgeEnv

    with pytest.raises(ValueError, match="observation '%s' needs a course"
                       % observation.replace("+", "\\+")):
        GateBridgeEnv(connect=False, observation=observation)
