#!/usr/bin/env python3
"""rostest node of flight_safety.test: the gate_policy node's failure paths against the realtime
simulator (gate_sim ~mode realtime, launched by the test file).

The node is started here as a subprocess per scenario (``rosrun gate_policy gate_policy_node``,
each under its own name), in this order:

1. missing policy file, 2. corrupt policy file (sha256 matches, not a TFLite flatbuffer) and
   3. a policy whose json does not match it: the node exits with status 3 and a clear message,
   without advertising a setpoint and while the FCU stays disarmed;
4. stale pose (the test relays the simulator's pose to the node and stops): zero velocity within
   0.3 s of the last pose, HOLD, AUTO.LOITER requested;
5. TFLite pipeline with a random-weights actor (``python -m gate_td3.export --random``, cached in
   ``build/``): FLY with finite, limited setpoints; then the e-stop: zero velocity, HOLD, LOITER;
6. geofence (a fence 0.4 m ahead of the drone): HOLD and LOITER once the drone reaches it
   less the braking margin (issue 19).
"""
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import warnings

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import PoseStamped, TwistStamped
from mavros_msgs.msg import State
from std_msgs.msg import Empty, String

from gate_policy.flight import FlightParams
from gate_sim.core import frames, spec
from gate_sim.core.frames import GatePose
from gate_sim.ros import interface

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))  # ros_checks (module doc)
from ros_checks import REPO, ctrl_c, policy_node_cmd, start, twist_vector, wait_for  # noqa: E402

GATE = GatePose()
COMMON = ["_controller:=pd", "_auto_offboard:=true", "_auto_arm:=true"]


class World(object):
    """Everything the test watches: FCU state, setpoints, the simulator's pose (relayed)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.fcu = []  # (t, State)
        self.cmds = []  # (t, command (4,))
        self.pose = None  # latest sim PoseStamped
        self.relay = False
        self.last_relayed = None
        self.states = {}  # node name -> [(t, state)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)
            self.relay_pub = rospy.Publisher("/test/pose", PoseStamped, queue_size=None,
                                             tcp_nodelay=True)
        rospy.Subscriber(interface.STATE_TOPIC, State, self._on_fcu, tcp_nodelay=True)
        rospy.Subscriber(interface.CMD_TOPIC, TwistStamped, self._on_cmd, tcp_nodelay=True)
        rospy.Subscriber(interface.pose_topic("drone"), PoseStamped, self._on_pose,
                         tcp_nodelay=True)
        self._state_subs = []

    def _on_fcu(self, msg):
        with self.lock:
            self.fcu.append((time.monotonic(), msg))

    def _on_cmd(self, msg):
        c = twist_vector(msg)
        with self.lock:
            self.cmds.append((time.monotonic(), c))

    def _on_pose(self, msg):
        with self.lock:
            self.pose = msg
            relay = self.relay
        if relay:
            self.relay_pub.publish(msg)
            with self.lock:
                self.last_relayed = time.monotonic()

    def watch_node(self, name):
        self.states[name] = []

        def cb(msg):
            with self.lock:
                self.states[name].append((time.monotonic(), msg.data))
        self._state_subs.append(rospy.Subscriber("/%s/state" % name, String, cb))

    def node_state(self, name):
        with self.lock:
            s = self.states.get(name) or []
            return s[-1][1] if s else None

    def mode(self):
        with self.lock:
            return (self.fcu[-1][1].mode, self.fcu[-1][1].armed) if self.fcu else (None, None)

    def gate_x(self):
        with self.lock:
            p = self.pose.pose.position
        return float(frames.world_to_gate_position(np.array([p.x, p.y, p.z]), GATE)[0])

    def wait(self, predicate, timeout, what):
        wait_for(predicate, timeout, what, period_s=0.01)


def start_node(name, *args):
    """``gate_policy_node`` named ``name`` in simulation with private params ``args``."""
    return start(policy_node_cmd(name, *args))


def stop_node(proc, timeout=10.0):
    """Ctrl-C ``proc``; returns its output."""
    return ctrl_c(proc, timeout)[1]


def random_actor():
    """A random-weights actor exported with gate_td3.export, cached in <repo>/build."""
    path = os.path.join(REPO, "build", "gate_policy_test", "actor.tflite")
    if not (os.path.isfile(path) and os.path.isfile(path[:-7] + ".json")):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        proc = subprocess.run([sys.executable, "-m", "gate_td3.export", "--random", "--out", path,
                               "--seed", "0", "--n-check", "100"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              timeout=120)
        assert proc.returncode == 0, "random actor export failed:\n" + proc.stdout
    return path


class FlightSafety(unittest.TestCase):
    """One test method, scenarios in order (they share the simulator and its drone)."""

    def test_scenarios(self):
        w = WORLD
        w.wait(lambda: w.pose is not None and w.fcu, 15.0, "the simulator")
        self.assertEqual(w.mode(), ("MANUAL", False))
        tmp = tempfile.mkdtemp(prefix="gate_flight_safety_")
        try:
            self.check_policy_errors(w, tmp)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        self.check_stale_pose(w)
        self.check_tflite_and_estop(w)
        self.check_geofence(w)

    # -- 1-3: policy files ------------------------------------------------------------------------
    def check_policy_errors(self, w, tmp):
        bad = os.path.join(tmp, "corrupt", "actor.tflite")
        os.makedirs(os.path.dirname(bad))
        content = b"\x00" * 4 + b"TFL3" + os.urandom(300)
        with open(bad, "wb") as f:
            f.write(content)
        meta = {"sha256": hashlib.sha256(content).hexdigest(),
                "input": {"shape": [1, 8], "dtype": "float32"},
                "output": {"shape": [1, 4], "dtype": "float32"},
                "action_scale": spec.ACTION_SCALE.tolist()}
        with open(bad[:-7] + ".json", "w") as f:
            json.dump(meta, f)
        mismatch = os.path.join(tmp, "mismatch", "actor.tflite")
        os.makedirs(os.path.dirname(mismatch))
        with open(mismatch, "wb") as f:
            f.write(content + b"x")
        with open(mismatch[:-7] + ".json", "w") as f:
            json.dump(meta, f)
        cases = [("gp_missing", os.path.join(tmp, "nope", "actor.tflite"), "not found"),
                 ("gp_corrupt", bad, "corrupt"),
                 ("gp_mismatch", mismatch, "sha256 mismatch")]
        with w.lock:
            n_cmds = len(w.cmds)
        for name, path, words in cases:
            t0 = time.monotonic()
            proc = start_node(name, "_controller:=tflite", "_policy:=" + path,
                              "_auto_offboard:=true", "_auto_arm:=true")
            try:
                rc = proc.wait(30.0)
            except subprocess.TimeoutExpired:
                stop_node(proc)
                self.fail("%s: the node did not exit" % name)
            out = proc.stdout.read()
            rospy.loginfo("flight_safety: %s exited with %d in %.2f s", name, rc,
                          time.monotonic() - t0)
            self.assertEqual(rc, 3, "%s: exit status %d, output:\n%s" % (name, rc, out))
            self.assertIn("cannot load the policy", out)
            self.assertIn(words, out)
            self.assertIn(path, out)
        time.sleep(0.3)
        with w.lock:
            self.assertEqual(len(w.cmds), n_cmds, "a failed node published setpoints")
            self.assertTrue(all(not s.armed and s.mode == "MANUAL" for _, s in w.fcu),
                            "the FCU was armed or switched")

    # -- 4: stale pose ----------------------------------------------------------------------------
    def check_stale_pose(self, w):
        name = "gp_stale"
        w.watch_node(name)
        with w.lock:
            w.relay = True
        proc = start_node(name, "_pose_topic:=/test/pose", *COMMON)
        try:
            w.wait(lambda: w.node_state(name) == "FLY", 20.0, "%s in FLY" % name)
            w.wait(lambda: w.mode() == ("OFFBOARD", True), 2.0, "armed + OFFBOARD")
            time.sleep(0.4)
            with w.lock:
                flying = [c for t, c in w.cmds[-10:]]
            self.assertTrue(any(np.any(c != 0) for c in flying), "PD commands are all zero")
            with w.lock:
                w.relay = False
            time.sleep(0.05)
            with w.lock:
                t_last = w.last_relayed
            w.wait(lambda: w.node_state(name) == "HOLD", 2.0, "HOLD after the pose stopped")
            with w.lock:
                zeros = [t for t, c in w.cmds if t > t_last and np.all(c == 0)]
            self.assertTrue(zeros, "no zero setpoint after the pose stopped")
            delay = zeros[0] - t_last
            rospy.loginfo("flight_safety: stale pose -> zero velocity after %.3f s", delay)
            print("flight_safety: stale pose -> zero velocity %.3f s after the last pose" % delay)
            self.assertLessEqual(delay, 0.3)
            w.wait(lambda: w.mode()[0] == "AUTO.LOITER", 2.0, "AUTO.LOITER after the stale pose")
        finally:
            out = stop_node(proc)
        self.assertIn("pose stale", out)

    # -- 5: TFLite pipeline + e-stop ---------------------------------------------------------------
    def check_tflite_and_estop(self, w):
        actor = random_actor()
        name = "gp_tflite"
        w.watch_node(name)
        estop = rospy.Publisher("/%s/estop" % name, Empty, queue_size=1)
        proc = start_node(name, "_controller:=tflite", "_policy:=" + actor,
                          "_auto_offboard:=true", "_auto_arm:=true")
        try:
            w.wait(lambda: w.node_state(name) == "FLY", 25.0, "%s in FLY" % name)
            w.wait(lambda: w.mode() == ("OFFBOARD", True), 2.0, "armed + OFFBOARD")
            t_fly = time.monotonic()
            time.sleep(0.5)
            with w.lock:
                flying = [c for t, c in w.cmds if t > t_fly]
            self.assertGreater(len(flying), 15)
            for c in flying:
                self.assertTrue(np.all(np.isfinite(c)))
                self.assertTrue(np.all(np.abs(frames.world_command_to_gate(c, GATE))
                                       <= spec.ACTION_SCALE + 1e-6))
            w.wait(lambda: estop.get_num_connections() > 0, 5.0, "the e-stop subscriber")
            t_stop = time.monotonic()
            estop.publish(Empty())
            w.wait(lambda: w.node_state(name) == "HOLD", 1.0, "HOLD after the e-stop")
            time.sleep(0.1)
            with w.lock:
                after = [(t, c) for t, c in w.cmds if t > t_stop]
            zeros = [t for t, c in after if np.all(c == 0)]
            self.assertTrue(zeros)
            rospy.loginfo("flight_safety: e-stop -> zero velocity after %.3f s",
                          zeros[0] - t_stop)
            # the next setpoint is zero (typically 2-3 ms); the bound allows for scheduler
            # stalls on a loaded machine
            self.assertLessEqual(zeros[0] - t_stop, 0.5)
            self.assertTrue(all(np.all(c == 0) for t, c in after if t >= zeros[0]))
            w.wait(lambda: w.mode()[0] == "AUTO.LOITER", 2.0, "AUTO.LOITER after the e-stop")
        finally:
            out = stop_node(proc)
        self.assertIn("e-stop", out)
        self.assertIn("TFLite", out)

    # -- 6: geofence -------------------------------------------------------------------------------
    def check_geofence(self, w):
        name = "gp_fence"
        w.watch_node(name)
        x0 = w.gate_x()
        fence_x = x0 + 0.4
        fence = "[[-10.0, %.3f], [-3.0, 3.0], [-1.5, 2.5]]" % fence_x
        proc = start_node(name, "_geofence_gate:=" + fence, *COMMON)
        try:
            w.wait(lambda: w.node_state(name) == "FLY", 20.0, "%s in FLY" % name)
            w.wait(lambda: w.node_state(name) == "HOLD", 5.0, "HOLD at the geofence")
            x = w.gate_x()
            # issue 19: the fence holds the braking margin before the face, (fence_brake_tau_s +
            # fence_latency_s) * the speed toward it (at most the trained vx)
            lead = FlightParams().fence_brake_tau_s + FlightParams().fence_latency_s
            self.assertGreater(x, fence_x - 0.1 - lead * spec.ACTION_SCALE[0],
                               "held at x %.3f before the fence %.3f" % (x, fence_x))
            self.assertLess(x, fence_x + 0.1)
            w.wait(lambda: w.mode()[0] == "AUTO.LOITER", 2.0, "AUTO.LOITER at the geofence")
        finally:
            out = stop_node(proc)
        self.assertIn("outside the geofence", out)
        self.assertIn("braking margin", out)


if __name__ == "__main__":
    rospy.init_node("flight_safety_check")
    WORLD = World()
    rostest.rosrun("gate_bringup", "flight_safety", FlightSafety, sys.argv)
