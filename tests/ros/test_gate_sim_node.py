#!/usr/bin/env python3
"""rostest node of gate_sim_node.test: the gate_sim node in lockstep mode and the bridge env.

Checks: the reset service returns the requested state; one command gives exactly one pose and
one velocity (same stamp, one Ts later); the trajectory through the node (via the bridge) equals
GateFlightEnv's for the same seed and actions to 1e-9; reset(seed) is reproducible; a NaN command
counts as zero velocity; ~outcome fires on success and the node then holds; the bridge passes
gymnasium's check_env; BridgeTimeout comes within a few seconds for a wrong body or node name;
bad parameters make the node exit with status 2 naming the parameter. Race courses (issue 11):
a reset's course field gives a course episode (response: course name, YAML, gates, world start),
whose trajectory through the course-mode bridge equals GateCourseEnv's, and the outcome message
carries course, target_gate and gates_passed; a bad course is a service error naming it.

All waits use wall time: /use_sim_time is true, and sim time only moves when commanded.
"""
import subprocess
import sys
import threading
import time
import unittest
import warnings

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock

from gate_sim.core import frames, spec
from gate_sim.envs.env import GateFlightEnv
from gate_sim.msg import EpisodeOutcome
from gate_sim.ros import ros_conversions as rc
from gate_sim.ros.interface import CMD_TOPIC, VELOCITY_TOPIC
from gate_sim.srv import Reset, ResetRequest
from gate_td3.bridge_env import BridgeTimeout, GateBridgeEnv

NODE = "/gate_sim"
TS_NS = int(round(spec.TS_S * 1e9))
WAIT_S = 5.0


class RawClient:
    """Plain rospy client of the node's topics: counts and keeps every message."""

    def __init__(self, body):
        self.cond = threading.Condition()
        self.poses, self.vels, self.outcomes, self.clock = [], [], [], []
        self.subs = [
            rospy.Subscriber("/vrpn_client_node/%s/pose" % body, PoseStamped, self._add(self.poses),
                             tcp_nodelay=True),
            rospy.Subscriber(VELOCITY_TOPIC, TwistStamped, self._add(self.vels), tcp_nodelay=True),
            rospy.Subscriber(NODE + "/outcome", EpisodeOutcome, self._add(self.outcomes),
                             tcp_nodelay=True),
            rospy.Subscriber("/clock", Clock, self._add(self.clock), tcp_nodelay=True),
        ]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)
            self.pub = rospy.Publisher(CMD_TOPIC, TwistStamped, queue_size=None, tcp_nodelay=True)
        rospy.wait_for_service(NODE + "/reset", WAIT_S)
        self.reset_srv = rospy.ServiceProxy(NODE + "/reset", Reset)
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline and (
                self.pub.get_num_connections() < 1
                or any(s.get_num_connections() < 1 for s in self.subs[:2])):
            time.sleep(0.01)

    def _add(self, store):
        def cb(msg):
            with self.cond:
                store.append(msg)
                self.cond.notify_all()
        return cb

    def wait(self, pred, timeout=WAIT_S):
        with self.cond:
            ok = self.cond.wait_for(pred, timeout)
        if not ok:
            raise AssertionError("timed out waiting for the gate_sim node")

    def counts(self):
        with self.cond:
            return len(self.poses), len(self.vels)

    def reset(self, seed=-1, state=None, course=""):
        req = ResetRequest(seed=seed, use_state=state is not None,
                           state=list(state) if state is not None else [0.0] * 8, course=course)
        n = self.counts()[0]
        resp = self.reset_srv(req)
        self.wait(lambda: len(self.poses) > n and len(self.vels) > n)
        return resp

    def command(self, cmd_world):
        n_p, n_v = self.counts()
        self.pub.publish(rc.command_to_twist_stamped(cmd_world))
        self.wait(lambda: len(self.poses) > n_p and len(self.vels) > n_v)
        with self.cond:
            return self.poses[-1], self.vels[-1]

    def close(self):
        for s in self.subs:
            s.unregister()
        self.pub.unregister()


class TestGateSimNode(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_gate_sim_node", disable_signals=True)
        cls.bridge = GateBridgeEnv.from_node_params(NODE, timeout_s=WAIT_S)
        cls.raw = RawClient(cls.bridge.body)

    @classmethod
    def tearDownClass(cls):
        cls.raw.close()
        cls.bridge.close()

    def core(self):
        return GateFlightEnv(config=self.bridge.config)

    # ------------------------------------------------------------------------------------------
    def test_01_params_reach_the_bridge(self):
        g = self.bridge.gate
        self.assertEqual((g.x, g.y, g.z, g.yaw), (1.5, -2.0, 1.0, 0.7))
        self.assertTrue(self.bridge.config.stochastic)
        self.assertTrue(rospy.get_param("/use_sim_time"))

    def test_02_reset_returns_requested_state(self):
        state = [-4.0, 0.5, -0.25, 0.3, 0.4, -0.1, 0.05, 0.2]
        resp = self.raw.reset(seed=3, state=state)
        self.assertEqual(list(resp.state), state)
        self.assertEqual(len(resp.tau), 4)
        self.assertTrue(np.all(np.asarray(resp.tau) >= spec.TAU_LOW_S))
        got = rc.msgs_to_gate_state(self.raw.poses[-1], self.raw.vels[-1], self.bridge.gate)
        np.testing.assert_allclose(got, state, atol=1e-12)
        # and through the bridge, with an observation of the requested state
        obs, info = self.bridge.reset(seed=0, options={"state": state})
        np.testing.assert_allclose(obs, np.float32(state), atol=1e-6)
        with self.assertRaises(ValueError):
            self.bridge.reset(options={"state": [0.0] * 7})
        with self.assertRaises(ValueError):
            self.bridge.reset(options={"state": [float("nan")] * 8})

    def test_03_one_command_one_pose(self):
        self.raw.reset(seed=1)
        n_p, n_v = self.raw.counts()
        pose, vel = self.raw.command([0.5, 0.2, 0.0, 0.1])
        time.sleep(0.3)  # nothing else may follow
        self.assertEqual(self.raw.counts(), (n_p + 1, n_v + 1))
        self.assertEqual(pose.header.stamp, vel.header.stamp)
        self.assertEqual(rc.stamp_nsec(pose) - rc.stamp_nsec(self.raw.poses[-2]), TS_NS)
        self.assertEqual(pose.header.frame_id, "world")
        self.assertGreater(pose.header.seq, self.raw.poses[-2].header.seq)
        self.raw.wait(lambda: self.raw.clock and self.raw.clock[-1].clock == pose.header.stamp)

    def test_04_trajectory_equals_core(self):
        """Straight flight through the node == GateFlightEnv, same seed and actions, to 1e-9."""
        for seed in (11, 12):
            obs, info = self.bridge.reset(seed=seed)
            core = self.core()
            c_obs, c_info = core.reset(seed=info["node_seed"])
            np.testing.assert_allclose(self.bridge.state, core.state, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(info["tau"], c_info["tau"])
            action = np.array([0.6, 0.0, 0.0, 0.0], np.float32)
            steps = 0
            while True:
                obs, r, term, trunc, inf = self.bridge.step(action)
                c_obs, c_r, c_term, c_trunc, c_inf = core.step(action)
                steps += 1
                np.testing.assert_allclose(self.bridge.state, core.state, rtol=0, atol=1e-9)
                self.assertAlmostEqual(r, c_r, delta=1e-9)
                self.assertEqual((term, trunc), (c_term, c_trunc))
                if term or trunc:
                    self.assertEqual(inf["outcome"], c_inf["outcome"])
                    break
                self.assertLess(steps, spec.MAX_EPISODE_STEPS + 1)
            self.assertGreater(steps, 10)
        self.assertEqual(self.bridge.disagreements, 0)

    def test_05_reset_seed_reproducible(self):
        runs = []
        for _ in range(2):
            obs, info = self.bridge.reset(seed=42)
            traj = [obs]
            for k in range(20):
                traj.append(self.bridge.step(np.array([0.3, -0.2, 0.1, 0.4], np.float32))[0])
            runs.append((np.array(traj), info["tau"], info["node_seed"]))
        np.testing.assert_array_equal(runs[0][0], runs[1][0])
        np.testing.assert_array_equal(runs[0][1], runs[1][1])
        self.assertEqual(runs[0][2], runs[1][2])
        other, _ = self.bridge.reset(seed=43)
        self.assertFalse(np.array_equal(other, runs[0][0][0]))

    def test_06_nan_command_is_zero_velocity(self):
        state = [-5.0, 0.0, 0.5, 0.0, 1.0, 0.2, 0.0, 0.0]
        self.raw.reset(seed=5, state=state)
        core = self.core()
        core.reset(seed=5, options={"state": state})
        for cmd in ([float("nan"), 0.0, 0.0, 0.0], [0.0, float("inf"), 0.0, float("-inf")]):
            pose, vel = self.raw.command(cmd)
            core.step(np.zeros(4))
            got = rc.msgs_to_gate_state(pose, vel, self.bridge.gate)
            self.assertTrue(np.all(np.isfinite(got)))
            np.testing.assert_allclose(got, core.state, atol=1e-9)
        # and the node keeps going normally
        pose, vel = self.raw.command([0.5, 0.0, 0.0, 0.0])
        gate = self.bridge.gate
        core.step(spec.unscale_command(frames.world_command_to_gate([0.5, 0, 0, 0], gate)))
        np.testing.assert_allclose(rc.msgs_to_gate_state(pose, vel, gate), core.state, atol=1e-9)

    def test_07_outcome_on_success_then_hold(self):
        n_out = len(self.raw.outcomes)
        obs, _ = self.bridge.reset(seed=7, options={"state": [-1.5, 0, 0, 0, 0, 0, 0, 0]})
        for k in range(200):
            obs, r, term, trunc, info = self.bridge.step(np.array([0.5, 0, 0, 0], np.float32))
            if term or trunc:
                break
        self.assertTrue(term)
        self.assertEqual(info["outcome"], "success")
        self.assertGreater(r, 100.0)
        last_stamp = self.raw.poses[-1].header.stamp
        self.raw.wait(lambda: len(self.raw.outcomes) > n_out)
        out = self.raw.outcomes[-1]
        self.assertEqual(out.outcome, "success")
        self.assertEqual(out.steps, k + 1)
        self.assertEqual(out.header.stamp, last_stamp)
        np.testing.assert_allclose(out.final_state, self.bridge.state, atol=1e-9)
        with self.assertRaises(RuntimeError):  # as GateFlightEnv: reset first
            self.bridge.step(np.zeros(4, np.float32))
        # hold: later commands republish the final state with new stamps
        final = self.bridge.state
        for _ in range(3):
            pose, vel = self.raw.command([1.0, 1.0, 0.5, 0.3])
            np.testing.assert_allclose(rc.msgs_to_gate_state(pose, vel, self.bridge.gate), final,
                                       atol=1e-9)
        self.assertGreater(rc.stamp_nsec(pose), rc.stamp_nsec(out))
        self.assertEqual(len(self.raw.outcomes), n_out + 1)
        time.sleep(0.2)
        self.assertEqual(self.bridge.disagreements, 0)

    def test_08_check_env(self):
        from gymnasium.utils.env_checker import check_env

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(self.bridge)
        # gymnasium's own findings only (rospy's threads warn about deprecations meanwhile);
        # "not having a spec": the bridge is not registered with gymnasium.make
        messages = [str(w.message) for w in caught
                    if "gymnasium" in w.filename and "spec" not in str(w.message)]
        self.assertEqual(messages, [])

    def test_09_bridge_timeout_wrong_body(self):
        t0 = time.monotonic()
        with self.assertRaises(BridgeTimeout) as ctx:
            GateBridgeEnv(body="no_such_body", timeout_s=1.0)
        self.assertLess(time.monotonic() - t0, 4.0)
        self.assertIn("/vrpn_client_node/no_such_body/pose", str(ctx.exception))
        self.assertIsInstance(ctx.exception, TimeoutError)

    def test_10_bridge_timeout_wrong_node(self):
        t0 = time.monotonic()
        with self.assertRaises(BridgeTimeout) as ctx:
            GateBridgeEnv(node="/no_such_node", timeout_s=1.0)
        self.assertLess(time.monotonic() - t0, 4.0)
        self.assertIn("/no_such_node/reset", str(ctx.exception))

    def test_12_bridge_timeout_when_the_node_does_not_answer(self):
        env = GateBridgeEnv.from_node_params(NODE, timeout_s=1.0)
        try:
            env.reset(seed=0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SyntaxWarning)
                env._cmd_pub = rospy.Publisher("/nobody_listens/cmd_vel", TwistStamped,
                                               queue_size=None)
            t0 = time.monotonic()
            with self.assertRaises(BridgeTimeout) as ctx:
                env.step(np.zeros(4, np.float32))
            self.assertLess(time.monotonic() - t0, 3.0)
            self.assertIn("/vrpn_client_node/drone/pose", str(ctx.exception))
            self.assertIn(VELOCITY_TOPIC, str(ctx.exception))
        finally:
            env.close()

    def test_11_bad_params_exit_non_zero(self):
        cases = [("_gate_x:=abc", "~gate_x"), ("_mode:=bogus", "~mode"), ("_body:=a/b", "~body"),
                 ("_course:=no_such_course", "~course")]
        procs = []
        for i, (arg, _) in enumerate(cases):
            procs.append(subprocess.Popen(
                ["rosrun", "gate_sim", "gate_sim_node", "__name:=bad_params_%d" % i, arg],
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
        for p, (arg, needle) in zip(procs, cases):
            try:
                out, _ = p.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                self.fail("gate_sim_node %s did not exit" % arg)
            self.assertEqual(p.returncode, 2,
                             "%s: status %s, output:\n%s" % (arg, p.returncode, out))
            self.assertIn(needle, out, arg)


    def test_13_course_reset_via_the_service(self):
        from gate_sim.core.course_file import load_course

        slalom = load_course("slalom")
        resp = self.raw.reset(seed=2, course="slalom")
        self.assertEqual(resp.course, "slalom")
        np.testing.assert_array_equal(np.reshape(resp.gates, (-1, 4)), slalom.gate_array())
        np.testing.assert_array_equal(resp.state, slalom.start_state())
        self.assertIn("gates:", resp.course_yaml)
        # the pose is the course's start in the world
        pos, yaw = rc.pose_to_numpy(self.raw.poses[-1])
        np.testing.assert_allclose(pos, slalom.start[:3], atol=1e-12)
        # one command moves it in the world, as the course env does
        pose, vel = self.raw.command([1.0, 0.0, 0.0, 0.0])
        self.assertGreater(rc.twist_to_numpy(vel)[0][0], 0.0)
        with self.assertRaises(rospy.ServiceException) as ctx:
            self.raw.reset_srv(ResetRequest(seed=0, course="random:zero"))
        self.assertIn("random:N", str(ctx.exception))
        # back to the node's own task (the single gate): gate-frame state as before
        state = [-4.0, 0.5, -0.25, 0.3, 0.4, -0.1, 0.05, 0.2]
        resp = self.raw.reset(seed=3, state=state)
        self.assertEqual((resp.course, resp.course_yaml), ("", ""))
        self.assertEqual(list(resp.gates), [1.5, -2.0, 1.0, 0.7])
        self.assertEqual(list(resp.state), state)

    def test_14_course_bridge_equals_the_course_env_and_outcome_fields(self):
        from gate_sim.envs.course_env import GateCourseEnv

        env = GateBridgeEnv.from_node_params(NODE, timeout_s=WAIT_S, course="random:3",
                                             observation="gate+next")
        try:
            n_out = len(self.raw.outcomes)
            obs, info = env.reset(seed=5)
            core = GateCourseEnv(course="random:3", observation="gate+next",
                                 config=env.config)
            c_obs, c_info = core.reset(seed=info["node_seed"])
            np.testing.assert_array_equal(env.course.gate_array(), core.course.gate_array())
            np.testing.assert_allclose(obs, c_obs, atol=1e-6)
            for k in range(3000):
                x, y, z, yaw = c_obs[:4]
                action = spec.unscale_command([1.5, -1.5 * y, -1.5 * z, -2.0 * yaw]).astype(
                    np.float32)
                obs, r, term, trunc, inf = env.step(action)
                c_obs, c_r, c_term, c_trunc, c_inf = core.step(action)
                np.testing.assert_allclose(env.world_state, core.world_state, atol=1e-9)
                self.assertAlmostEqual(r, c_r, delta=1e-6)
                self.assertEqual((inf["target"], inf["gates_passed"], term, trunc),
                                 (c_inf["target"], c_inf["gates_passed"], c_term, c_trunc))
                if term or trunc:
                    break
            self.assertEqual(inf["outcome"], c_inf["outcome"])
            self.raw.wait(lambda: len(self.raw.outcomes) > n_out)
            out = self.raw.outcomes[-1]
            self.assertEqual(out.outcome, inf["outcome"])
            self.assertEqual(out.course, core.course.name)
            self.assertEqual((out.target_gate, out.gates_passed),
                             (inf["target"], inf["gates_passed"]))
            self.assertEqual(out.steps, k + 1)
            np.testing.assert_allclose(out.final_state, core.world_state, atol=1e-9)
            self.assertEqual(env.disagreements, 0)
        finally:
            env.close()

    def test_15_course_bridge_check_env(self):
        from gymnasium.utils.env_checker import check_env

        env = GateBridgeEnv.from_node_params(NODE, timeout_s=WAIT_S, course="slalom",
                                             observation="gate+next")
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                check_env(env)
            messages = [str(w.message) for w in caught
                        if "gymnasium" in w.filename and "spec" not in str(w.message)]
            self.assertEqual(messages, [])
        finally:
            env.close()


if __name__ == "__main__":
    rostest.rosrun("gate_bringup", "test_gate_sim_node", TestGateSimNode, sys.argv)
