#!/usr/bin/env python3
"""rostest node of gate_sim_course.test: the realtime gate_sim node flying the slalom course.

Scripted flight (world velocity setpoints at 50 Hz from the mocap pose): at rest at the course's
start, through gate 0's opening, then straight at gate 1's right post. Checks: the start pose is
the course's; ~markers show all 4 gates with gate 0 highlighted at first and gate 1 after the
pass (gate 0 greyed); ~outcome is gate_crash on gate 1 with course slalom, target_gate 1 and
gates_passed 1, published once (latched); the drone keeps flying afterwards.
Waits use wall time.
"""
import sys
import threading
import time
import unittest
import warnings

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import PoseStamped, TwistStamped
from mavros_msgs.srv import CommandBool, SetMode
from visualization_msgs.msg import MarkerArray

from gate_sim.core import frames
from gate_sim.core.course_file import load_course
from gate_sim.msg import EpisodeOutcome
from gate_sim.ros import markers
from gate_sim.ros import ros_conversions as rc
from gate_sim.ros.interface import ARMING_SERVICE, CMD_TOPIC, SET_MODE_SERVICE, pose_topic

NODE = "/gate_sim"
WAIT_S = 10.0


def highlighted(arr):
    """Indices of the course gates drawn in the target colour."""
    out = set()
    for m in arr.markers:
        if m.ns == markers.COURSE_GATES_NS and np.allclose(
                (m.color.r, m.color.g, m.color.b, m.color.a), markers.TARGET_RGBA):
            out.add(m.id // 4)
    return sorted(out)


class TestGateSimCourse(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_gate_sim_course", disable_signals=True)
        cls.course = load_course("slalom")
        cls.cond = threading.Condition()
        cls.pose, cls.outcomes, cls.markers = None, [], None
        cls.subs = [
            rospy.Subscriber(pose_topic("drone"), PoseStamped, cls._on_pose, tcp_nodelay=True),
            rospy.Subscriber(NODE + "/outcome", EpisodeOutcome, cls._on_outcome),
            rospy.Subscriber(NODE + "/markers", MarkerArray, cls._on_markers),
        ]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)
            cls.pub = rospy.Publisher(CMD_TOPIC, TwistStamped, queue_size=None, tcp_nodelay=True)
        rospy.wait_for_service(ARMING_SERVICE, WAIT_S)
        rospy.wait_for_service(SET_MODE_SERVICE, WAIT_S)
        cls.arm = rospy.ServiceProxy(ARMING_SERVICE, CommandBool)
        cls.set_mode = rospy.ServiceProxy(SET_MODE_SERVICE, SetMode)
        with cls.cond:
            assert cls.cond.wait_for(lambda: cls.pose is not None and cls.markers is not None,
                                     WAIT_S), "no pose / markers from the gate_sim node"

    @classmethod
    def _on_pose(cls, msg):
        with cls.cond:
            cls.pose = msg
            cls.cond.notify_all()

    @classmethod
    def _on_outcome(cls, msg):
        with cls.cond:
            cls.outcomes.append(msg)
            cls.cond.notify_all()

    @classmethod
    def _on_markers(cls, msg):
        with cls.cond:
            cls.markers = msg
            cls.cond.notify_all()

    def position(self):
        with self.cond:
            return rc.pose_to_numpy(self.pose)[0]

    def send(self, v):
        self.pub.publish(rc.command_to_twist_stamped([v[0], v[1], v[2], 0.0], rospy.Time.now()))

    def test_1_start_markers_then_pass_and_crash(self):
        c = self.course
        np.testing.assert_allclose(self.position(), c.start[:3], atol=1e-9)
        with self.cond:
            arr = self.markers
        self.assertEqual(sum(m.ns == markers.COURSE_GATES_NS for m in arr.markers),
                         4 * c.n_gates)
        self.assertEqual(highlighted(arr), [0])
        # stream zero setpoints, then OFFBOARD and arm (PX4 needs the stream first)
        for _ in range(60):
            self.send(np.zeros(3))
            time.sleep(0.02)
        self.assertTrue(self.set_mode(custom_mode="OFFBOARD").mode_sent)
        self.assertTrue(self.arm(value=True).success)
        g0, g1 = c.gates[0], c.gates[1]
        post = frames.gate_to_world_position(np.array([0.0, -0.84, 0.0]), g1)
        through_g0 = False
        saw_target_1 = False
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline:
            p = self.position()
            if not through_g0 and p[0] > g0.x + 0.5:
                through_g0 = True
            aim = np.array([g0.x + 1.0, g0.y, g0.z]) if not through_g0 else post
            v = np.clip(2.0 * (aim - p), -1.5, 1.5)
            if not through_g0 and p[0] < g0.x - 0.3:
                v[0] = 1.5
            self.send(v)
            with self.cond:
                if self.markers is not None and highlighted(self.markers) == [1]:
                    saw_target_1 = True
                if self.outcomes:
                    break
            time.sleep(0.02)
        with self.cond:
            outs = list(self.outcomes)
        self.assertEqual(len(outs), 1, "no outcome within 40 s (drone at %s)" % self.position())
        out = outs[0]
        self.assertEqual(out.outcome, "gate_crash")
        self.assertEqual(out.course, "slalom")
        self.assertEqual((out.target_gate, out.gates_passed), (1, 1))
        self.assertTrue(np.isnan(out.episode_return))
        at = frames.world_to_gate_position(np.asarray(out.final_state[:3]), g1)
        self.assertLess(abs(at[0]), 0.5)  # at gate 1's plane, beside its opening
        self.assertTrue(saw_target_1, "gate 1 never highlighted in ~markers after the pass")
        # gate 0 greyed (passed)
        with self.cond:
            arr = self.markers
        bar0 = [m for m in arr.markers if m.ns == markers.COURSE_GATES_NS and m.id == 0][0]
        np.testing.assert_allclose((bar0.color.r, bar0.color.g, bar0.color.b, bar0.color.a),
                                   markers.PASSED_RGBA)
        # the drone keeps flying and no second outcome comes
        p0 = self.position()
        for _ in range(25):
            self.send(np.array([0.0, -1.0, 0.0]))
            time.sleep(0.02)
        self.assertLess(self.position()[1], p0[1] - 0.05)
        time.sleep(0.3)
        with self.cond:
            self.assertEqual(len(self.outcomes), 1)


if __name__ == "__main__":
    rostest.rosrun("gate_bringup", "test_gate_sim_course", TestGateSimCourse, sys.argv)
