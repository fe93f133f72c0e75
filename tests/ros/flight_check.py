#!/usr/bin/env python3
"""rostest node of flight_pd_origin.test / flight_pd_yawed.test: a closed-loop flight in the
realtime simulator (flight.launch sim:=true controller:=pd auto_offboard:=true).

Checks (``~from_start`` true, the node starts with the launch): at least 1 s of zero setpoints
reach the FCU before it switches to OFFBOARD; the node goes STREAM_ZERO -> WAIT_OFFBOARD -> FLY ->
PASSED -> STOP without HOLD; the simulator reports a gate ``success``; the FCU ends in
AUTO.LOITER; every setpoint stays within the trained limits; the node's pose-in to setpoint-out
latency (``/gate_policy/latency``) is reported (printed, not asserted: `make bench` measures
it). With ``~from_start`` false (the flight may have begun before this node subscribed), only the
end of the flight is checked.
"""
import os
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import TwistStamped
from mavros_msgs.msg import State
from std_msgs.msg import Float64MultiArray, String

from gate_sim.core import frames, spec
from gate_sim.core.frames import GatePose
from gate_sim.msg import EpisodeOutcome
from gate_sim.ros import interface

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))  # ros_checks (module doc)
from ros_checks import poll, twist_vector  # noqa: E402

POLICY = "/" + interface.POLICY_NODE_NAME


class Recorder(object):
    def __init__(self):
        self.lock = threading.Lock()
        self.states, self.fcu, self.cmds, self.outcomes, self.latency = [], [], [], [], []
        self.subs = [
            rospy.Subscriber(POLICY + "/state", String, self._add(self.states, "data")),
            rospy.Subscriber(interface.STATE_TOPIC, State, self._add(self.fcu, None),
                             tcp_nodelay=True),
            rospy.Subscriber(interface.CMD_TOPIC, TwistStamped, self._add(self.cmds, None),
                             tcp_nodelay=True),
            rospy.Subscriber("/%s/outcome" % interface.SIM_NODE_NAME, EpisodeOutcome,
                             self._add(self.outcomes, None)),
            rospy.Subscriber(POLICY + "/latency", Float64MultiArray,
                             self._add(self.latency, "data")),
        ]

    def _add(self, store, attr):
        def cb(msg):
            with self.lock:
                store.append((time.monotonic(), msg if attr is None else getattr(msg, attr)))
        return cb

    def state_sequence(self):
        with self.lock:
            seq = []
            for _, s in self.states:
                if not seq or seq[-1] != s:
                    seq.append(s)
            return seq

    def wait(self, predicate, timeout):
        return poll(predicate, timeout, lock=self.lock)


class FlightCheck(unittest.TestCase):
    def test_flight(self):
        timeout = float(rospy.get_param("~timeout", 40.0))
        from_start = bool(rospy.get_param("~from_start", True))
        gate = GatePose(*(float(rospy.get_param("~gate_" + k, 0.0))
                          for k in ("x", "y", "z", "yaw")))
        rec = REC
        ok = rec.wait(lambda: rec.states and rec.states[-1][1] in ("STOP", "HOLD"), timeout)
        seq = rec.state_sequence()
        self.assertTrue(ok, "the flight did not reach STOP within %.0f s: states %s"
                        % (timeout, seq))
        self.assertEqual(seq[-1], "STOP", "flight ended in %s: states %s" % (seq[-1], seq))
        self.assertNotIn("HOLD", seq)
        if from_start:
            want = ["STREAM_ZERO", "WAIT_OFFBOARD", "FLY", "PASSED", "STOP"]
            self.assertEqual([s for s in seq if s in want], want, "states %s" % seq)
        else:
            self.assertIn("STOP", seq)

        # the simulator's outcome: through the gate opening
        self.assertTrue(rec.wait(lambda: rec.outcomes, 2.0), "no /gate_sim/outcome")
        outcome = rec.outcomes[0][1]
        self.assertEqual(outcome.outcome, "success", "outcome %s, final gate-frame state %s"
                         % (outcome.outcome, list(outcome.final_state)))
        # the FCU was asked to hold at STOP
        self.assertTrue(rec.wait(lambda: rec.fcu and rec.fcu[-1][1].mode == "AUTO.LOITER", 3.0),
                        "FCU mode %r at the end, expected AUTO.LOITER"
                        % (rec.fcu[-1][1].mode if rec.fcu else None))

        with rec.lock:
            cmds = list(rec.cmds)
            fcu = list(rec.fcu)
            lat = list(rec.latency)
        self.assertGreater(len(cmds), 50)
        ts = np.array([t for t, _ in cmds])
        rate = (len(ts) - 1) / (ts[-1] - ts[0])
        gaps = np.diff(ts)
        rospy.loginfo("flight_check: setpoints received at %.2f Hz on average (%d), largest gap "
                      "%.1f ms, 99th percentile gap %.1f ms", rate, len(ts), gaps.max() * 1e3,
                      np.percentile(gaps, 99) * 1e3)
        self.assertGreaterEqual(rate, 45.0)
        for t, m in cmds:
            c = twist_vector(m)
            self.assertTrue(np.all(np.isfinite(c)))
            g = frames.world_command_to_gate(c, gate)
            self.assertTrue(np.all(np.abs(g) <= spec.ACTION_SCALE + 1e-6), "setpoint %s" % g)
        if from_start:
            t_offboard = [t for t, s in fcu if s.mode == "OFFBOARD"]
            self.assertTrue(t_offboard, "the FCU never reported OFFBOARD")
            before = [(t, m) for t, m in cmds if t < t_offboard[0]]
            self.assertTrue(before, "no setpoints before OFFBOARD")
            span = before[-1][0] - before[0][0]
            self.assertGreaterEqual(span, 1.0, "only %.2f s of setpoints before OFFBOARD" % span)
            for _, m in before:
                self.assertEqual((m.twist.linear.x, m.twist.linear.y, m.twist.linear.z,
                                  m.twist.angular.z), (0.0, 0.0, 0.0, 0.0))
            rospy.loginfo("flight_check: %d zero setpoints over %.2f s before OFFBOARD",
                          len(before), span)
        # latency (the node publishes it every 2 s)
        if not lat:
            self.assertTrue(rec.wait(lambda: rec.latency, 3.0), "no /gate_policy/latency")
            lat = list(rec.latency)
        p50, p99, mx, n = lat[-1][1]
        msg = ("pose-in to setpoint-out latency: p50 %.3f ms, p99 %.3f ms, max %.3f ms over %d "
               "setpoints" % (p50, p99, mx, n))
        rospy.loginfo("flight_check: %s", msg)
        print("flight_check: " + msg)
        # reported, not asserted: speed goals (p99 <= 5 ms) are measured by `make bench`, and
        # timing thresholds on a shared 2-core CI machine would only make this test flaky
        self.assertGreater(n, 50)
        self.assertTrue(0.0 <= p50 <= p99 <= mx, msg)


if __name__ == "__main__":
    rospy.init_node("flight_check")
    REC = Recorder()
    rostest.rosrun("gate_bringup", "flight_check", FlightCheck, sys.argv)
