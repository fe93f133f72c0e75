#!/usr/bin/env python3
"""rostest node of course_survey.test: a course flown with its real gates off the course file and
the corrections arriving on ``~gate_poses`` (issue 20, item 5).

Checks: ``/gate_sim/gate_poses`` (the simulator's camera stand-in) publishes one pose per gate;
the policy node's latched ``~gates`` (the gates it flies to) ends equal to one of those messages
and off the course file by more than the noise; the node goes FLY -> PASSED -> STOP without HOLD;
``/gate_sim/outcome`` (judged on the real gates) is ``finished`` with every gate passed.
"""
import sys
import threading
import unittest

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import PoseArray
from std_msgs.msg import String

from gate_sim.core.course_file import load_course
from gate_sim.msg import EpisodeOutcome
from gate_sim.ros import interface
from gate_sim.ros.ros_conversions import pose_array_to_numpy

POLICY = "/" + interface.POLICY_NODE_NAME
SIM = "/" + interface.SIM_NODE_NAME


class Recorder(object):
    def __init__(self):
        self.lock = threading.Lock()
        self.states, self.outcomes, self.seen, self.gates = [], [], [], []
        self.subs = [
            rospy.Subscriber(POLICY + "/state", String, self._add(self.states, "data")),
            rospy.Subscriber(SIM + "/outcome", EpisodeOutcome, self._add(self.outcomes, None)),
            rospy.Subscriber(SIM + "/gate_poses", PoseArray, self._add(self.seen, "array")),
            rospy.Subscriber(POLICY + "/gates", PoseArray, self._add(self.gates, "array")),
        ]

    def _add(self, store, attr):
        def cb(msg):
            if attr == "array":
                msg = pose_array_to_numpy(msg)[0]
            elif attr is not None:
                msg = getattr(msg, attr)
            with self.lock:
                store.append(msg)
        return cb

    def wait(self, predicate, timeout):
        from ros_checks import poll

        return poll(predicate, timeout, lock=self.lock, period_s=0.05)


class CourseSurvey(unittest.TestCase):
    def test_flies_the_real_gates_from_the_corrections(self):
        timeout = float(rospy.get_param("~timeout", 90.0))
        course = load_course(rospy.get_param("~course"))
        surveyed = np.array([g.position for g in course.gates])
        rec = REC
        ok = rec.wait(lambda: rec.states and rec.states[-1] in ("STOP", "HOLD"), timeout)
        with rec.lock:
            seq = [s for i, s in enumerate(rec.states) if i == 0 or rec.states[i - 1] != s]
            seen, gates = list(rec.seen), list(rec.gates)
        self.assertTrue(ok, "the flight did not reach STOP within %.0f s: states %s"
                        % (timeout, seq))
        self.assertEqual(seq[-1], "STOP", "flight ended in %s: states %s" % (seq[-1], seq))
        self.assertNotIn("HOLD", seq)
        # the camera stand-in saw the real gates; the node took them
        self.assertTrue(seen, "no /gate_sim/gate_poses")
        self.assertTrue(all(s.shape == (course.n_gates, 3) for s in seen))
        self.assertGreater(len(gates), 1, "the node's ~gates never changed from the file")
        final = gates[-1]
        self.assertTrue(any(np.allclose(final, s, atol=1e-9) for s in seen),
                        "the node's gates %s are none of the gate poses it was sent"
                        % final.tolist())
        dist = np.linalg.norm(final - surveyed, axis=1)
        off = float(dist.min())
        # seed 10 puts every real gate 0.196 m or more from the file's (course_survey.test); the
        # camera's noise (2 cm per axis) stays well within the margin
        self.assertGreater(off, 0.1, "a gate flown is near the file's: %s m" % dist.tolist())
        self.assertLessEqual(float(np.abs(final - surveyed).max()), 0.15 + 0.1,
                             "offsets %s beyond the bound + noise" % (final - surveyed).tolist())
        # the simulator judged the flight on the real gates: finished
        self.assertTrue(rec.wait(lambda: rec.outcomes, 5.0), "no /gate_sim/outcome")
        out = rec.outcomes[0]
        self.assertEqual(out.outcome, "finished", "outcome %s (gates passed %d)"
                         % (out.outcome, out.gates_passed))
        self.assertEqual(out.gates_passed, course.n_gates)
        print("course_survey: %d gate_poses messages, %d node gate updates, the gates flown "
              "%s m from the file's" % (len(seen), len(gates) - 1, np.round(dist, 3).tolist()))


if __name__ == "__main__":
    import os

    sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))  # ros_checks
    rospy.init_node("course_survey_check")
    REC = Recorder()
    rostest.rosrun("gate_bringup", "course_survey_check", CourseSurvey, sys.argv)
