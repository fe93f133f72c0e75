#!/usr/bin/env python3
"""rostest node of flight_faults.test: the policy node refuses FLY on the realtime gate_sim's
injected faults, and the simulator shuts down cleanly on Ctrl-C (issue 10, gaps 8, 9, 11).

Per scenario this node starts ``gate_sim_node`` (realtime, fault params) and ``gate_policy_node``
(sim, PD, auto_offboard + auto_arm: it would take off by itself if nothing refused), waits for
WAIT_OFFBOARD, checks for 3 s that the node neither flies nor requests anything (the FCU stays
disarmed in MANUAL) and that ``~status`` names the check, then SIGINTs both: neither prints a
traceback, and a subscriber of cmd_vel receives at least the zero setpoints the policy node says
it queued on shutdown (issue 19: counted, not the log line), and nothing else after the Ctrl-C.
"""
import os
import re
import subprocess
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import TwistStamped
from mavros_msgs.msg import State
from std_msgs.msg import String

from gate_sim.ros import interface

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))  # ros_checks (module doc)
from ros_checks import HERE, ctrl_c, policy_node_cmd, start, twist_vector, wait_for  # noqa: E402

PROBE = os.path.join(HERE, "realtime_shutdown_probe.py")
START = "_start:=[-4.0,0.3,0.3,0.1]"


class World(object):
    def __init__(self):
        self.lock = threading.Lock()
        self.fcu = []
        self.nodes = {}
        self.cmds = []  # (t, command (4,)) received on cmd_vel
        rospy.Subscriber(interface.STATE_TOPIC, State, self._on_fcu)
        rospy.Subscriber(interface.CMD_TOPIC, TwistStamped, self._on_cmd, tcp_nodelay=True)

    def _on_cmd(self, msg):
        with self.lock:
            self.cmds.append((time.monotonic(), twist_vector(msg)))

    def _on_fcu(self, msg):
        with self.lock:
            self.fcu.append((time.monotonic(), msg.armed, msg.mode))

    def watch(self, name):
        self.nodes[name] = {"state": None, "status": ""}

        def cb(key):
            def f(msg):
                with self.lock:
                    self.nodes[name][key] = msg.data
            return f
        rospy.Subscriber("/%s/state" % name, String, cb("state"))
        rospy.Subscriber("/%s/status" % name, String, cb("status"))

    def get(self, name, key):
        with self.lock:
            return self.nodes[name][key]


class FlightFaults(unittest.TestCase):
    def test_faults_refuse_fly_and_clean_shutdown(self):
        self.check_refused("gp_battery", ["_battery_start:=0.1"],
                           "battery low: 10 %")
        self.check_refused("gp_frame", ["_px4_frame_yaw:=0.5"],
                           "frames check: mocap yaw and mavros local yaw differ by 28.")
        self.check_probe()

    def check_refused(self, name, fault_args, words):
        w = WORLD
        w.watch(name)
        sim = start(["rosrun", "gate_sim", "gate_sim_node", "__name:=gate_sim", "_mode:=realtime",
                     START] + list(fault_args))
        policy = None
        try:
            rospy.wait_for_service(interface.ARMING_SERVICE, 30.0)
            policy = start(policy_node_cmd(name, "_controller:=pd", "_auto_offboard:=true",
                                           "_auto_arm:=true"))
            wait_for(lambda: w.get(name, "state") == "WAIT_OFFBOARD", 40.0,
                     "%s in WAIT_OFFBOARD" % name)
            t0 = time.monotonic()
            wait_for(lambda: words in w.get(name, "status"), 5.0, "%r in ~status" % words,
                     detail=lambda: " (got %r)" % w.get(name, "status"))
            time.sleep(3.0)
            self.assertEqual(w.get(name, "state"), "WAIT_OFFBOARD")
            self.assertIn(words, w.get(name, "status"))
            with w.lock:
                fcu = [(a, m) for t, a, m in w.fcu if t >= t0]
            self.assertTrue(fcu and all(f == (False, "MANUAL") for f in fcu),
                            "the FCU was armed or switched: %s" % sorted(set(fcu)))
            rospy.loginfo("flight_faults: %s: %s", name, w.get(name, "status"))
        finally:
            t_int = time.monotonic()
            rc_p, out_p = ctrl_c(policy) if policy is not None else (None, "")
            time.sleep(0.5)  # the last setpoints in flight
            rc_s, out_s = ctrl_c(sim)
        self.assertNotIn("Traceback", out_p)
        # the zero setpoints a subscriber actually received after the Ctrl-C, not the log line
        match = re.search(r"queued (\d+) zero setpoint\(s\)", out_p)
        self.assertIsNotNone(match, out_p[-2000:])
        with w.lock:
            after = [c for t, c in w.cmds if t >= t_int]
        self.assertGreaterEqual(len(after), int(match.group(1)),
                                "%d setpoint(s) received after the Ctrl-C, the node queued %s"
                                % (len(after), match.group(1)))
        self.assertTrue(all(np.all(c == 0) for c in after), after)
        self.assertEqual(rc_s, 0, out_s)
        self.assertNotIn("Traceback", out_s)
        self.assertIn("fault injection", out_s)

    def check_probe(self):
        proc = subprocess.run([sys.executable, PROBE], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, timeout=60)
        self.assertEqual(proc.returncode, 0, proc.stdout)
        self.assertIn("hook fired 1 time(s)", proc.stdout)
        self.assertNotIn("Traceback", proc.stdout)


if __name__ == "__main__":
    rospy.init_node("flight_faults_check")
    WORLD = World()
    rostest.rosrun("gate_bringup", "flight_faults", FlightFaults, sys.argv)
