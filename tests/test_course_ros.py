"""The ROS side of race courses without a ROS master (issue 11; docs/course.md "ROS"):

* the realtime drone on a course (RealtimeSim(course=...)) flies exactly like GateCourseEnv for
  the same seed and commands (stochastic model), passes gates in order with the course's rules
  and reports ``finished`` / ``gate_crash`` with the target and gates passed;
* ``~course`` is read and validated by gate_sim.ros.sim_params (a bad course names ~course and the
  course file's key or gate; the node exits 2 before anything runs);
* course markers: every gate's four bars, the target highlighted, passed gates greyed, the
  flight volume as bounds.
"""
import os
import subprocess
import sys

import numpy as np
import pytest
from flight_helpers import in_control
from workspace import require, require_executable

from gate_sim.core import frames, spec
from gate_sim.core.course_file import load_course
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_env import GateCourseEnv
from gate_sim.ros.interface import EXIT_BAD_PARAM, ParamError
from gate_sim.ros.realtime_sim import WORLD_POSE, RealtimeSim, course_start_state
from gate_sim.ros.sim_params import read_params

TS = spec.TS_S
HERE = os.path.dirname(os.path.abspath(__file__))
NODE = os.path.join(HERE, "..", "src", "gate_sim", "nodes", "gate_sim_node")


def pd_action(obs):
    """A plain chained gate-frame controller (normalised action from the 8 target values)."""
    x, y, z, yaw, vx, vy, vz, wz = obs[:8]
    cmd = np.array([1.2, -1.5 * y - 0.3 * vy, -1.5 * z - 0.3 * vz, -2.0 * yaw - 0.2 * wz])
    return spec.unscale_command(cmd)


def course_sim(course, seed, cfg):
    state, key = course_start_state(course, seed)
    return RealtimeSim(cfg, None, state, key, course=course)


@pytest.mark.parametrize("stochastic", [False, True])
def test_realtime_course_flight_equals_the_course_env(stochastic):
    cfg = SimConfig(stochastic=stochastic)
    course = load_course("slalom")
    env = GateCourseEnv(course=course, config=cfg)
    obs, info = env.reset(seed=5)
    sim = course_sim(course, 5, cfg)
    np.testing.assert_array_equal(sim.state, env.world_state)
    np.testing.assert_array_equal(sim.tau, info["tau"])
    t = in_control(sim)
    for k in range(1500):
        action = pd_action(obs)
        target_gate = course.gate(env.target)
        # the flight node's command: the action in the target gate's frame, sent in the world
        sim.px4.setpoint(frames.action_to_world_command(action, target_gate), t)
        outcome = sim.step(t)
        obs, _, term, trunc, info = env.step(action)
        t += TS
        np.testing.assert_allclose(sim.state, env.world_state, rtol=0, atol=1e-9)
        assert sim.target == info["target"] and sim.gates_passed == info["gates_passed"]
        if term or trunc:
            assert outcome == info["outcome"]
            break
        assert outcome is None
    assert info["outcome"] == "finished" and sim.gates_passed == course.n_gates
    assert np.isnan(sim.episode_return)
    # it keeps flying and reports nothing more
    for _ in range(20):
        sim.px4.setpoint((1.0, 0.0, 0.0, 0.0), t)
        assert sim.step(t) is None
        t += TS


def test_realtime_course_gate_crash_on_the_second_gate_after_passing_the_first():
    course = load_course("slalom")
    sim = course_sim(course, 0, SimConfig())
    t = in_control(sim)
    g0, g1 = course.gates[0], course.gates[1]
    outcome = None
    for k in range(2000):
        pos = sim.state[0:3]
        # through gate 0's centre, then straight at gate 1's right post (gate-frame y -0.84 m)
        aim = (np.array([g0.x + 1.0, g0.y, g0.z]) if sim.target == 0
               else frames.gate_to_world_position(np.array([0.0, -0.84, 0.0]), g1))
        v = np.clip(2.0 * (aim - pos), -1.5, 1.5)
        if sim.target == 0 and pos[0] < g0.x - 0.3:
            v[0] = 1.5
        sim.px4.setpoint((v[0], v[1], v[2], 0.0), t)
        outcome = sim.step(t)
        t += TS
        if outcome is not None:
            break
    assert outcome == "gate_crash"
    assert sim.target == 1 and sim.gates_passed == 1
    g1_pos = frames.world_to_gate_position(sim.state[0:3], g1)
    assert abs(g1_pos[0]) < 0.5 and abs(g1_pos[1]) > 0.5  # at gate 1's frame, not gate 0's


def test_realtime_course_start_floor_and_override():
    course = load_course("hairpin")
    state, key = course_start_state(course, 3)
    np.testing.assert_array_equal(state, course.start_state())
    sim = RealtimeSim(SimConfig(), None, state, key, course=course)
    assert sim.gate == WORLD_POSE and sim.floor_gate_z == course.floor_z
    state2, key2 = course_start_state(course, 3, [1.0, 2.0, 1.0, 0.5])
    np.testing.assert_array_equal(state2, [1.0, 2.0, 1.0, 0.5, 0, 0, 0, 0])
    assert key2 == key
    sim = RealtimeSim(SimConfig(), None, state2, key2, floor_z=0.5, course=course)
    assert sim.floor_gate_z == 0.5


# -- parameters ----------------------------------------------------------------------------------
def test_course_param_read_and_validated(tmp_path):
    p = read_params({"course": "slalom"}.get)
    assert p.course == "slalom" and p.course_source.fixed.n_gates == 4
    p = read_params({"course": "random:3"}.get)
    assert p.course_source.n_random == 3
    p = read_params({"course": "  "}.get)
    assert p.course == "" and p.course_source is None
    assert read_params({}.get).course_source is None
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nflight_volume: {x: [-8, 8], y: [-6, 6], z: [0, 3.5]}\n"
                   "floor_z: 0.0\nstart: [-5, 0, 1, 0]\ngates:\n  - [0, 0, 1.5, 0]\n"
                   "  - [0.05, 0, 1.5, 0]\n")
    cases = [(str(bad), "gates[1]"), ("no_such_course", "unknown course"),
             ("random:0", "random:N"), (5, "~course must be")]
    for value, needle in cases:
        with pytest.raises(ParamError) as e:
            read_params({"course": value}.get)
        assert "~course" in str(e.value) and needle in str(e.value), str(e.value)


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_bad_course_exits_2_before_anything_runs(tmp_path, mode):
    """Needs a ROS master for rospy.init_node: started here on a free port."""
    require("rospy")
    import socket

    require_executable("rosmaster")
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:%d" % port,
               ROS_HOME=str(tmp_path), ROS_LOG_DIR=str(tmp_path))
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        bad = tmp_path / "c.yaml"
        bad.write_text("name: c\nflight_volume: {x: [-8, 8], y: [-6, 6], z: [0, 3.5]}\n"
                       "floor_z: 0.0\nstart: [-5, 0, 1, 0]\n")  # no gates key
        out = subprocess.run([sys.executable, NODE, "_mode:=%s" % mode, "_course:=%s" % bad],
                             env=env, capture_output=True, text=True, timeout=60)
        text = out.stdout + out.stderr
        assert out.returncode == EXIT_BAD_PARAM, text
        assert "~course" in text and "gates" in text, text
        assert "Traceback" not in text
    finally:
        master.terminate()
        master.wait(10)


# -- markers -------------------------------------------------------------------------------------
def test_course_markers_all_gates_target_highlighted():
    require("visualization_msgs")
    from gate_sim.ros import markers

    course = load_course("hairpin")
    arr = markers.course_marker_array(course, 2, "world", (np.array([0.0, 0.0, 1.0]), 0.3))
    bars = [m for m in arr.markers if m.ns == markers.COURSE_GATES_NS]
    assert len(bars) == 4 * course.n_gates
    assert sorted(m.id for m in bars) == list(range(4 * course.n_gates))
    for m in bars:
        i = m.id // 4
        rgba = (m.color.r, m.color.g, m.color.b, m.color.a)
        expected = (markers.PASSED_RGBA if i < 2 else markers.TARGET_RGBA if i == 2
                    else markers.GATE_RGBA)
        assert rgba == pytest.approx(expected), (i, rgba)
        # the bars sit on their gate: centre within the gate box of gate i
        g = course.gates[i]
        p = frames.world_to_gate_position(
            np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]), g)
        assert np.all(np.abs(p) <= spec.GATE_HALF_M + 1e-9)
        yaw = frames.quaternion_to_yaw(m.pose.orientation.x, m.pose.orientation.y,
                                       m.pose.orientation.z, m.pose.orientation.w)
        assert abs(spec.wrap_angle(yaw - g.yaw)) < 1e-9
    labels = [m for m in arr.markers if m.ns == markers.COURSE_LABELS_NS]
    assert [m.text for m in labels] == [str(i) for i in range(course.n_gates)]
    (vol,) = [m for m in arr.markers if m.ns == "bounds"]
    pts = np.array([[p.x, p.y, p.z] for p in vol.points])
    assert len(pts) == 24  # 12 edges
    np.testing.assert_array_equal(pts.min(axis=0), course.flight_volume[:, 0])
    np.testing.assert_array_equal(pts.max(axis=0), course.flight_volume[:, 1])
    assert sum(m.ns == "drone" for m in arr.markers) == 2
    # finished: nothing highlighted, all passed
    done = markers.course_marker_array(course, course.n_gates, "world")
    assert all((m.color.r, m.color.g, m.color.b, m.color.a) == pytest.approx(markers.PASSED_RGBA)
               for m in done.markers if m.ns == markers.COURSE_GATES_NS)


def test_single_gate_markers_unchanged():
    require("visualization_msgs")
    from gate_sim.core.frames import GatePose
    from gate_sim.ros import markers

    gate = GatePose(1.0, -2.0, 1.5, 0.6)
    arr = markers.marker_array(gate, SimConfig().bounds, "world", (np.array([0.0, 0.0, 1.0]), 0.2))
    assert [(m.ns, m.id) for m in arr.markers] == [
        ("gate", 0), ("gate", 1), ("gate", 2), ("gate", 3), ("bounds", 0), ("drone", 0),
        ("drone", 1)]
    top = arr.markers[0]
    p = frames.world_to_gate_position(
        np.array([top.pose.position.x, top.pose.position.y, top.pose.position.z]), gate)
    np.testing.assert_allclose(p, [0.0, 0.0, (spec.GATE_BOX_M[2] - spec.GATE_WALL_M) / 2],
                               atol=1e-12)
