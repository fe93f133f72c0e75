#!/usr/bin/env python3
"""rostest node of flight_takeover.test (issue 10, bug 1 and bug 2 in the simulator).

a. Early OFFBOARD: while the policy node streams zeros (STREAM_ZERO), the "pilot" arms and
   switches to OFFBOARD. When the node reaches WAIT_OFFBOARD it must not fly: it stays there,
   every setpoint is zero and ``~status`` says the FCU was in OFFBOARD before the node was ready.
   Leaving OFFBOARD (POSCTL) and re-entering is the fresh edge: FLY, non-zero setpoints.
b. Killing the policy node (SIGKILL, a crash) while it flies leaves the realtime gate_sim running:
   the PX4 stand-in falls back to COM_OBL_RC_ACT (PX4's default, Position mode), its velocity
   decays to ~0 and the mocap pose keeps
   coming (flight.launch no longer marks either node ``required``).
"""
import os
import signal
import sys
import threading
import time
import unittest
import xmlrpc.client

import numpy as np
import rosgraph
import rospy
import rostest
from geometry_msgs.msg import PoseStamped, TwistStamped
from mavros_msgs.msg import State
from mavros_msgs.srv import CommandBool, SetMode
from std_msgs.msg import String

from gate_sim.ros import interface

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))  # ros_checks (module doc)
from ros_checks import twist_vector, wait_for  # noqa: E402

POLICY = "/" + interface.POLICY_NODE_NAME


class World(object):
    def __init__(self):
        self.lock = threading.Lock()
        self.state, self.status, self.fcu = None, "", None
        self.cmds, self.poses, self.vels = [], [], []
        rospy.Subscriber(POLICY + "/state", String, self._set("state"))
        rospy.Subscriber(POLICY + "/status", String, self._set("status"))
        rospy.Subscriber(interface.STATE_TOPIC, State, self._on_fcu, tcp_nodelay=True)
        rospy.Subscriber(interface.CMD_TOPIC, TwistStamped, self._add(self.cmds, True),
                         tcp_nodelay=True)
        rospy.Subscriber(interface.VELOCITY_TOPIC, TwistStamped, self._add(self.vels, True),
                         tcp_nodelay=True)
        rospy.Subscriber(interface.pose_topic("drone"), PoseStamped, self._add(self.poses, False),
                         tcp_nodelay=True)

    def _set(self, name):
        def cb(msg):
            with self.lock:
                setattr(self, name, msg.data)
        return cb

    def _on_fcu(self, msg):
        with self.lock:
            self.fcu = (msg.armed, msg.mode)

    def _add(self, buf, twist):
        def cb(msg):
            if twist:
                v = twist_vector(msg)
            else:
                p = msg.pose.position
                v = np.array([p.x, p.y, p.z])
            with self.lock:
                buf.append((time.monotonic(), v))
        return cb

    def get(self, name):
        with self.lock:
            return getattr(self, name)

    def since(self, buf, t0):
        with self.lock:
            return [v for t, v in buf if t >= t0]

    def wait(self, predicate, timeout, what):
        wait_for(predicate, timeout, what,
                 detail=lambda: " (state %s, status %r, FCU %s)"
                 % (self.get("state"), self.get("status"), self.get("fcu")))


def node_pid(name):
    """The pid of a ROS node (its XML-RPC getPid)."""
    uri = rosgraph.Master("/flight_takeover_check").lookupNode(name)
    code, msg, pid = xmlrpc.client.ServerProxy(uri).getPid("/flight_takeover_check")
    assert code == 1, msg
    return int(pid)


class FlightTakeover(unittest.TestCase):
    def test_early_offboard_then_kill(self):
        w = WORLD
        rospy.wait_for_service(interface.ARMING_SERVICE, 30.0)
        arm = rospy.ServiceProxy(interface.ARMING_SERVICE, CommandBool)
        set_mode = rospy.ServiceProxy(interface.SET_MODE_SERVICE, SetMode)
        # -- a. early OFFBOARD --------------------------------------------------------------------
        w.wait(lambda: w.get("state") == "STREAM_ZERO", 40.0, "STREAM_ZERO")
        t_stream = time.monotonic()

        def offboard():
            return w.get("fcu") == (True, "OFFBOARD")
        self.assertTrue(arm(value=True).success)
        # PX4 (the stand-in) takes OFFBOARD after > 1 s of setpoints: retry inside the stream
        while not offboard() and w.get("state") == "STREAM_ZERO":
            set_mode(base_mode=0, custom_mode="OFFBOARD")
            time.sleep(0.3)
        self.assertTrue(offboard(), "OFFBOARD not reached during the zero stream (state %s)"
                        % w.get("state"))
        self.assertEqual(w.get("state"), "STREAM_ZERO", "switched too late for the test")
        rospy.loginfo("flight_takeover: armed + OFFBOARD %.2f s into the zero stream",
                      time.monotonic() - t_stream)
        w.wait(lambda: w.get("state") == "WAIT_OFFBOARD", 15.0, "WAIT_OFFBOARD")
        t_wait = time.monotonic()
        time.sleep(3.0)
        self.assertEqual(w.get("state"), "WAIT_OFFBOARD", "the node took over without an edge")
        self.assertTrue(offboard())
        cmds = w.since(w.cmds, t_stream)
        self.assertGreater(len(cmds), 100)
        self.assertTrue(all(np.all(c == 0) for c in cmds), "non-zero setpoint before the edge")
        self.assertIn("before the node was ready", w.get("status"))
        rospy.loginfo("flight_takeover: %.1f s in WAIT_OFFBOARD with zeros: %s",
                      time.monotonic() - t_wait, w.get("status"))
        # the fresh edge: the pilot leaves OFFBOARD and re-enters it
        set_mode(base_mode=0, custom_mode="POSCTL")
        w.wait(lambda: w.get("fcu") == (True, "POSCTL"), 5.0, "POSCTL")
        time.sleep(0.5)
        self.assertEqual(w.get("state"), "WAIT_OFFBOARD")
        t_edge = time.monotonic()
        set_mode(base_mode=0, custom_mode="OFFBOARD")
        w.wait(lambda: w.get("state") == "FLY", 10.0, "FLY after the fresh edge")
        w.wait(lambda: any(np.any(c != 0) for c in w.since(w.cmds, t_edge)), 5.0,
               "non-zero setpoints in FLY")
        time.sleep(1.0)
        self.assertEqual(w.get("state"), "FLY")
        # -- b. kill the policy node while it flies ---------------------------------------------
        pid = node_pid(POLICY)
        os.kill(pid, signal.SIGKILL)
        t_kill = time.monotonic()
        rospy.loginfo("flight_takeover: SIGKILL to %s (pid %d)", POLICY, pid)
        # the PX4 stand-in takes COM_OBL_RC_ACT, PX4's default: Position mode (not AUTO.LOITER)
        w.wait(lambda: w.get("fcu") is not None and w.get("fcu")[1] == "POSCTL", 10.0,
               "Position mode after the policy node died (COM_OF_LOSS_T, COM_OBL_RC_ACT)")
        time.sleep(4.0)
        t_end = time.monotonic()
        poses = w.since(w.poses, t_end - 1.0)
        self.assertGreater(len(poses), 50, "the mocap pose stopped with the policy node")
        vels = w.since(w.vels, t_end - 1.0)
        self.assertGreater(len(vels), 20, "mavros velocity stopped with the policy node")
        speed = max(float(np.linalg.norm(v[0:3])) for v in vels)
        self.assertLess(speed, 0.05, "not holding: %.3f m/s" % speed)
        drift = float(np.linalg.norm(poses[-1] - poses[0]))
        self.assertLess(drift, 0.05, "not holding: moved %.3f m in 1 s" % drift)
        self.assertEqual(w.get("fcu"), (True, "POSCTL"))
        rospy.loginfo("flight_takeover: %.1f s after the kill: POSCTL, %.4f m/s, pose at %d Hz",
                      t_end - t_kill, speed, len(poses))


if __name__ == "__main__":
    rospy.init_node("flight_takeover_check")
    WORLD = World()
    rostest.rosrun("gate_bringup", "flight_takeover", FlightTakeover, sys.argv)
