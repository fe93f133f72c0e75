#!/usr/bin/env python3
"""rostest node of course_flight.test: the flight node on a race course in the realtime simulator
(flight.launch course:=FILE controller:=pd auto_offboard:=true).

Checks: ``/gate_policy/gate_index`` (latched Int32) goes 0, 1, ..., n_gates one step at a time;
the node goes FLY -> PASSED -> STOP without HOLD; ``/gate_sim/outcome`` says ``finished`` with
every gate passed and the course's name; the latched ``/gate_policy/course`` is the course file;
the FCU ends in AUTO.LOITER. Bad input: a second policy node (``__name:=gate_policy_bad``) given a
course file with a missing key exits with status 2, its log names the key, and it never publishes
a setpoint.
"""
import os
import subprocess
import sys
import tempfile
import threading
import unittest

import numpy as np
import rospy
import rostest
import yaml
from geometry_msgs.msg import TwistStamped
from mavros_msgs.msg import State
from std_msgs.msg import Int32, String

from gate_sim.core.course_file import course_from_dict, load_course
from gate_sim.msg import EpisodeOutcome
from gate_sim.ros import interface

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))  # ros_checks (module doc)
from ros_checks import policy_node_cmd, poll  # noqa: E402

POLICY = "/" + interface.POLICY_NODE_NAME
BAD_NODE = "gate_policy_bad"


class Recorder(object):
    def __init__(self):
        self.lock = threading.Lock()
        self.states, self.index, self.outcomes, self.course, self.fcu = [], [], [], [], []
        self.cmd_callers = set()
        self.subs = [
            rospy.Subscriber(POLICY + "/state", String, self._add(self.states, "data")),
            rospy.Subscriber(POLICY + "/gate_index", Int32, self._add(self.index, "data")),
            rospy.Subscriber(POLICY + "/course", String, self._add(self.course, "data")),
            rospy.Subscriber("/%s/outcome" % interface.SIM_NODE_NAME, EpisodeOutcome,
                             self._add(self.outcomes, None)),
            rospy.Subscriber(interface.STATE_TOPIC, State, self._add(self.fcu, None)),
            rospy.Subscriber(interface.CMD_TOPIC, TwistStamped, self._on_cmd, tcp_nodelay=True),
        ]

    def _add(self, store, attr):
        def cb(msg):
            with self.lock:
                store.append(msg if attr is None else getattr(msg, attr))
        return cb

    def _on_cmd(self, msg):
        with self.lock:
            self.cmd_callers.add(msg._connection_header.get("callerid", "?"))

    def wait(self, predicate, timeout):
        return poll(predicate, timeout, lock=self.lock, period_s=0.05)


def run_bad_node(result):
    """A policy node with a bad course file: its exit status and output (in ``result``)."""
    fd, path = tempfile.mkstemp(suffix=".yaml")
    with os.fdopen(fd, "w") as f:
        f.write("name: broken\nflight_volume: {x: [-8, 8], y: [-6, 6], z: [0, 3.5]}\n"
                "floor_z: 0.0\nstart: [-5.0, 0.0, 1.5, 0.0]\n")  # no gates
    cmd = policy_node_cmd(BAD_NODE, "_controller:=pd", "_course:=" + path)
    try:
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              timeout=60)
        result["rc"], result["out"] = proc.returncode, proc.stdout
    except subprocess.TimeoutExpired as e:
        result["rc"], result["out"] = None, str(e.output)
    finally:
        os.unlink(path)


class CourseFlight(unittest.TestCase):
    def test_course_flight(self):
        timeout = float(rospy.get_param("~timeout", 90.0))
        course = load_course(rospy.get_param("~course"))
        rec = REC
        bad = {}
        t_bad = threading.Thread(target=run_bad_node, args=(bad,))
        t_bad.start()

        ok = rec.wait(lambda: rec.states and rec.states[-1] in ("STOP", "HOLD"), timeout)
        with rec.lock:
            seq = [s for i, s in enumerate(rec.states) if i == 0 or rec.states[i - 1] != s]
        self.assertTrue(ok, "the course flight did not reach STOP within %.0f s: states %s"
                        % (timeout, seq))
        self.assertEqual(seq[-1], "STOP", "flight ended in %s: states %s" % (seq[-1], seq))
        self.assertNotIn("HOLD", seq)
        want = ["FLY", "PASSED", "STOP"]
        self.assertEqual([s for s in seq if s in want], want, "states %s" % seq)

        # ~gate_index: latched, one step at a time up to the number of gates
        self.assertTrue(rec.wait(lambda: rec.index and rec.index[-1] == course.n_gates, 5.0),
                        "gate_index %s" % rec.index)
        with rec.lock:
            index = list(rec.index)
        steps = [b - a for a, b in zip(index, index[1:])]
        self.assertEqual(index[0], 0, "gate_index %s" % index)
        self.assertTrue(all(s == 1 for s in steps), "gate_index %s" % index)

        # the simulator: finished, every gate passed
        self.assertTrue(rec.wait(lambda: rec.outcomes, 5.0), "no /gate_sim/outcome")
        out = rec.outcomes[0]
        self.assertEqual(out.outcome, "finished", "outcome %s (gates passed %d, world state %s)"
                         % (out.outcome, out.gates_passed, list(out.final_state)))
        self.assertEqual(out.gates_passed, course.n_gates)
        self.assertEqual(out.course, course.name)

        # the latched course topic is the course flown
        self.assertTrue(rec.wait(lambda: rec.course, 5.0), "no /gate_policy/course")
        flown = course_from_dict(yaml.safe_load(rec.course[-1]), "/gate_policy/course")
        self.assertEqual(flown.name, course.name)
        self.assertTrue(np.allclose(flown.gate_array(), course.gate_array()))
        self.assertTrue(np.allclose(flown.start, course.start))
        self.assertTrue(rec.wait(lambda: rec.fcu and rec.fcu[-1].mode == "AUTO.LOITER", 5.0),
                        "FCU mode %r at the end" % (rec.fcu[-1].mode if rec.fcu else None))

        # bad input: exit 2 naming the key, before anything was published
        t_bad.join(70.0)
        self.assertEqual(bad.get("rc"), interface.EXIT_BAD_PARAM, bad.get("out"))
        self.assertIn("~course", bad["out"])
        self.assertIn("gates", bad["out"])
        with rec.lock:
            callers = set(rec.cmd_callers)
        self.assertNotIn("/" + BAD_NODE, callers)
        self.assertIn(POLICY, callers)


if __name__ == "__main__":
    rospy.init_node("course_flight_check")
    REC = Recorder()
    rostest.rosrun("gate_bringup", "course_flight_check", CourseFlight, sys.argv)
