#!/usr/bin/env python3
"""rostest node of flight_stall.test (issue 19, defect 1): a viewer that stops reading must not
stop the setpoints, the mocap pose or the e-stop.

rospy's ``queue_size=None`` publishes synchronously, to every subscriber, in the caller's thread:
once the kernel's send buffer toward a subscriber that stopped reading is full, ``publish()``
blocks. With Linux's default buffers that takes minutes, so the test caps them: it re-runs itself
(``--inner``) under ``unshare -n`` (a network namespace of its own, loopback only) with
``net.ipv4.tcp_wmem`` / ``tcp_rmem`` capped at 32 KB (per namespace). When the namespace or the
caps cannot be made, the test FAILS (it does not skip): without them it passes on broken code.

Inside the namespace: ``flight.launch`` (realtime gate_sim, PD, auto_offboard) on its own master;
once the node flies, raw TCPROS subscribers that complete the handshake and never read (a
stalled viewer on Wi-Fi) connect to cmd_vel, the mocap pose and velocity_local. Over the next
30 s a healthy subscriber of cmd_vel (standing in for mavros) must get >= 45 setpoints in every
1 s window and never wait more than 50 ms for one; the mocap pose likewise keeps flowing. Then
``/estop``: ``~state`` HOLD within 100 ms, the reason the e-stop (not a stale pose). The latency
from the pose published to the setpoint received (:mod:`gate_policy.latency_probe`), before and
during the stall, is reported (p50, p99), not asserted: ``make bench`` times it
(benchmarks/e2e.py).
"""
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import unittest

from gate_policy import latency_probe as lp

#: The send / receive buffer caps in the namespace (min, default, max), bytes.
TCP_MEM = lp.CAPPED_TCP_MEM
WINDOW_S = 30.0  #: measured span after the stalled subscribers connected
MIN_PER_S = 45  #: setpoints (and poses) required in every 1 s window
MAX_GAP_S = 0.05  #: longest allowed gap between two setpoints
ESTOP_MAX_S = 0.1  #: e-stop to ~state HOLD
INNER_TIMEOUT_S = 150.0
UNSTALLED_S = 5.0  #: measured before the stalled subscribers connect (latency without them)


# -- inside the namespace -----------------------------------------------------------------------
def inner(result_path):
    """Runs in the namespace: the flight, the stalls, the measurements; writes JSON results."""
    res = {"ok": False}
    try:
        lp.cap_namespace(TCP_MEM)
    except RuntimeError as e:
        res["error"] = str(e)
        _write(result_path, res)
        return 1
    with open("/proc/sys/net/ipv4/tcp_wmem") as f:
        res["tcp_wmem"] = f.read().split()
    launch = lp.launch_flight(["controller:=pd", "auto_offboard:=true",
                               "start:=[-4.0, 0.3, 0.3, 0.1]"])
    try:
        res.update(_measure())
        res["ok"] = True
    except Exception as e:  # the outer test reports it
        res["error"] = "%s: %s" % (type(e).__name__, e)
    finally:
        _write(result_path, res)
        lp.stop_launch(launch)
    return 0


def _write(path, res):
    with open(path, "w") as f:
        json.dump(res, f)


def _measure():
    import rospy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from std_msgs.msg import Empty, String

    from gate_sim.ros import interface

    lp.wait_for_master()
    rospy.init_node("flight_stall_check", disable_signals=True)
    lock = threading.Lock()
    states = []

    def on_state(msg):
        with lock:
            states.append((rospy.get_rostime().to_sec(), msg.data))

    status = [""]
    policy = "/" + interface.POLICY_NODE_NAME
    rec = lp.Recorder()  # cmd_vel as mavros, and the mocap pose (arrival, stamp)
    rospy.Subscriber(policy + "/state", String, on_state, tcp_nodelay=True)
    rospy.Subscriber(policy + "/status", String, lambda m: status.__setitem__(0, m.data))
    estop = rospy.Publisher(interface.ESTOP_TOPIC, Empty, queue_size=1)

    def state():
        with lock:
            return states[-1][1] if states else None

    deadline = time.monotonic() + 60.0
    while state() != "FLY":
        if time.monotonic() > deadline:
            raise RuntimeError("the node did not reach FLY (state %s, status %r)"
                               % (state(), status[0]))
        time.sleep(0.02)
    t_fly = rec.now()
    time.sleep(UNSTALLED_S)  # the latency without a stalled viewer first
    stalls = lp.stall_topics(((interface.CMD_TOPIC, TwistStamped),
                              (interface.pose_topic("drone"), PoseStamped),
                              (interface.VELOCITY_TOPIC, TwistStamped)), "/flight_stall_viewer")
    t0 = rec.now()
    while estop.get_num_connections() < 1 and rec.now() < t0 + 5.0:
        time.sleep(0.01)
    time.sleep(max(0.0, t0 + WINDOW_S - rec.now()))
    send_queues = lp.send_queues()
    t1 = rec.now()
    with lock:
        n_states = len(states)
    t_stop = rec.now()
    estop.publish(Empty())
    deadline = t_stop + 3.0
    hold = None
    while hold is None and rec.now() < deadline:
        with lock:
            hold = next((t for t, s in states[n_states:] if s == "HOLD"), None)
        time.sleep(0.005)
    time.sleep(1.0)
    poses, cmds = rec.snapshot()
    c, p = cmds[:, 0], poses[:, 0]
    out = {
        "cmd_windows": lp.windows(c, t0, WINDOW_S), "pose_windows": lp.windows(p, t0, WINDOW_S),
        "cmd_max_gap_s": lp.max_gap(c, t0, t1), "pose_max_gap_s": lp.max_gap(p, t0, t1),
        "estop_to_hold_s": None if hold is None else hold - t_stop,
        "status_after_estop": status[0],
        "cmds_after_estop": int((c > t_stop).sum()),
        "send_queues_bytes": send_queues,
        "latency_ms_unstalled": lp.summary_ms(lp.pair_latency_ms(poses, cmds, t_fly, t0)),
        "latency_ms_stalled": lp.summary_ms(lp.pair_latency_ms(poses, cmds, t0 + 5.0, t1)),
    }
    for s in stalls:
        s.close()
    return out


# -- the rostest --------------------------------------------------------------------------------
class FlightStall(unittest.TestCase):
    def test_stalled_viewer(self):
        fd, path = tempfile.mkstemp(prefix="flight_stall_", suffix=".json")
        os.close(fd)
        try:
            proc = subprocess.run(["unshare", "-n", "--", sys.executable,
                                   os.path.realpath(__file__), "--inner", path],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  timeout=INNER_TIMEOUT_S)
            self.assertEqual(proc.returncode, 0, "cannot make the capped network namespace "
                             "(unshare -n, needs root / CAP_SYS_ADMIN): this test fails rather "
                             "than skip:\n" + proc.stdout[-3000:])
            with open(path) as f:
                res = json.load(f)
        finally:
            os.unlink(path)
        print("flight_stall: %s" % json.dumps(res))
        self.assertTrue(res.get("ok"), res.get("error"))
        self.assertEqual(res["tcp_wmem"], TCP_MEM.split())
        self.assertGreaterEqual(max(res["send_queues_bytes"] or [0]), 8192,
                                "no send buffer toward a stalled viewer filled up: the stall "
                                "did not happen, so this run tests nothing")
        self.assertGreaterEqual(min(res["cmd_windows"]), MIN_PER_S,
                                "setpoints per 1 s window with a stalled viewer: min %d, "
                                "windows %s" % (min(res["cmd_windows"]), res["cmd_windows"][::10]))
        self.assertLessEqual(res["cmd_max_gap_s"], MAX_GAP_S)
        self.assertGreaterEqual(min(res["pose_windows"]), MIN_PER_S,
                                "mocap poses per 1 s window with a stalled viewer: min %d, "
                                "windows %s" % (min(res["pose_windows"]),
                                                res["pose_windows"][::10]))
        self.assertIsNotNone(res["estop_to_hold_s"], "no HOLD after /estop: %s"
                             % res["status_after_estop"])
        self.assertLessEqual(res["estop_to_hold_s"], ESTOP_MAX_S)
        self.assertIn("e-stop", res["status_after_estop"])
        self.assertGreater(res["cmds_after_estop"], 40)


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "--inner":
        sys.exit(inner(sys.argv[2]))
    import rostest

    rostest.rosrun("gate_bringup", "flight_stall", FlightStall, sys.argv)
