#!/usr/bin/env python3
"""rostest node of step_test.test: the step test in the realtime gate_sim, then identify on its bag.

Waits for ``/step_test/status`` to reach DONE (not ABORT), stops the launch's recorder
(``rosnode kill ~recorder``: rosbag closes the bag on shutdown), waits for the closed bag, then
checks the bag (zero setpoints before OFFBOARD, every setpoint inside the test's limits, the FCU in
``~hold_mode`` at the end) and runs ``rosrun gate_sim identify`` on it: ``~axis``'s tau within
``~tolerance`` (relative) of ``~tau``, delay in ``[~min_delay, ~max_delay]`` samples, the YAML
loads with SimConfig.from_yaml and the plot exists. The bag and the outputs are removed on success.

Why a looser tolerance than the 5 % of the offline tests (step_test.test sets 25 %): here the
simulator runs on a wall-clock timer (rospy.Timer, 100 Hz pose ticks) and the setpoints come from
another process on their own 50 Hz loop, so a setpoint reaches the simulated PX4 anywhere within
a period of when it was stamped, and either timer can slip under load; that timing noise, not the
model, sets the tolerance.
"""
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import rosnode
import rospy
import rostest
from std_msgs.msg import String

from gate_policy import step_test_node
from gate_sim.ros import interface


class StepTestIdentify(unittest.TestCase):
    def setUp(self):
        self.lock = threading.Lock()
        self.status = []
        rospy.Subscriber("/%s/status" % step_test_node.NODE_NAME, String, self._on_status)

    def _on_status(self, msg):
        with self.lock:
            self.status.append(msg.data)

    def wait_final(self, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            with self.lock:
                if self.status and self.status[-1].split()[0] in ("DONE", "ABORT"):
                    return self.status[-1]
            time.sleep(0.05)
        return None

    def test_step_test_then_identify(self):
        bag = rospy.get_param("~bag")
        axis = rospy.get_param("~axis", "vx")
        tau = float(rospy.get_param("~tau", 0.4))
        tol = float(rospy.get_param("~tolerance", 0.1))
        min_delay = int(rospy.get_param("~min_delay", 0))
        max_delay = int(rospy.get_param("~max_delay", 1))
        recorder = rospy.get_param("~recorder", "/step_test_record")
        hold_mode = rospy.get_param("~hold_mode", "AUTO.LOITER")
        final = self.wait_final(float(rospy.get_param("~timeout", 40.0)))
        with self.lock:
            seen = list(self.status)
        self.assertIsNotNone(final, "step test did not finish; status: %s" % seen[-10:])
        self.assertTrue(final.startswith("DONE"), "step test ended %r; status: %s" % (final, seen))
        self.assertTrue(any(s.startswith("TEST %s+" % axis) for s in seen), seen)
        time.sleep(0.5)  # the last zero setpoints and the LOITER state reach the recorder
        rosnode.kill_nodes([recorder])
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and not (
                os.path.isfile(bag) and not os.path.exists(bag + ".active")):
            time.sleep(0.1)
        self.assertTrue(os.path.isfile(bag), "the recorder left no closed bag at %s" % bag)
        self.check_bag(bag, hold_mode)

        out_dir = tempfile.mkdtemp(prefix="step_test_identify_")
        out, png = os.path.join(out_dir, "tau.yaml"), os.path.join(out_dir, "fit.png")
        proc = subprocess.run(["rosrun", "gate_sim", "identify", bag, "--axes", axis,
                               "--out", out, "--plot", png], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, timeout=120)
        log = proc.stdout
        rospy.loginfo("identify:\n%s", log)
        self.assertEqual(proc.returncode, 0, log)
        from gate_sim.core.sim_config import SimConfig
        from gate_sim.tools.sysid import AXES

        cfg = SimConfig.from_yaml(out)
        got = cfg.tau_nominal_s[AXES.index(axis)]
        self.assertLess(abs(got / tau - 1.0), tol,
                        "identified tau %.4f s vs gate_sim's %.4f s (tolerance %.0f %%)\n%s"
                        % (got, tau, 100 * tol, log))
        self.assertTrue(min_delay <= cfg.latency_steps_min <= max_delay, log)
        self.assertTrue(os.path.isfile(png) and os.path.getsize(png) > 5000, log)
        shutil.rmtree(out_dir, ignore_errors=True)
        os.remove(bag)

    def check_bag(self, bag, hold_mode):
        import rosbag

        cmds, states = [], []
        with rosbag.Bag(bag) as b:
            for topic, msg, t in b.read_messages(
                    topics=[interface.CMD_TOPIC, interface.STATE_TOPIC]):
                if topic == interface.STATE_TOPIC:
                    states.append((t.to_sec(), msg.armed, msg.mode))
                else:
                    tw = msg.twist
                    cmds.append((t.to_sec(), tw.linear.x, tw.linear.y, tw.linear.z,
                                 tw.angular.z))
        self.assertGreater(len(cmds), 100, "too few setpoints in the bag")
        self.assertTrue(states, "no /mavros/state in the bag")
        on = [t for t, armed, mode in states if armed and mode == "OFFBOARD"]
        self.assertTrue(on, "the FCU never reported armed + OFFBOARD: %s" % states[-5:])
        before = [c for c in cmds if c[0] < on[0] - 0.05]
        self.assertGreater(len(before), 25, "less than 0.5 s of setpoints before OFFBOARD")
        self.assertTrue(all(max(abs(v) for v in c[1:]) == 0.0 for c in before),
                        "non-zero setpoints before OFFBOARD")
        self.assertTrue(all(abs(c[1]) <= 0.5 + 1e-9 and abs(c[2]) <= 0.5 + 1e-9
                            and abs(c[3]) <= 0.5 + 1e-9 and abs(c[4]) <= 0.5 + 1e-9
                            for c in cmds), "a setpoint beyond the step test's limits")
        self.assertEqual(states[-1][2], hold_mode, "the FCU did not end in %s: %s"
                         % (hold_mode, states[-3:]))


if __name__ == "__main__":
    rospy.init_node("step_test_check")
    rostest.rosrun("gate_bringup", "step_test_identify", StepTestIdentify, sys.argv)
