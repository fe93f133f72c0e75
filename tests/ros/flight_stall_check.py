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
``/estop``: ``~state`` HOLD within 100 ms, the reason the e-stop (not a stale pose). The pose-in
to setpoint-out latency at a subscriber of both, before and during the stall, is reported (p50,
p99), not asserted.
"""
import io
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import xmlrpc.client

#: The send / receive buffer caps in the namespace (min, default, max), bytes.
TCP_MEM = "4096 16384 32768"
WINDOW_S = 30.0  #: measured span after the stalled subscribers connected
MIN_PER_S = 45  #: setpoints (and poses) required in every 1 s window
MAX_GAP_S = 0.05  #: longest allowed gap between two setpoints
ESTOP_MAX_S = 0.1  #: e-stop to ~state HOLD
INNER_TIMEOUT_S = 150.0
UNSTALLED_S = 5.0  #: measured before the stalled subscribers connect (latency without them)


# -- the stalled subscriber -----------------------------------------------------------------------
def stalled_subscriber(master, topic, msg_class, caller_id):
    """A TCPROS connection to the publisher of ``topic`` that completes the handshake and then
    never reads (its receive buffer is made as small as the kernel allows). Returns the socket."""
    from rosgraph.network import encode_ros_handshake_header, read_ros_handshake_header

    pubs, _, _ = master.getSystemState()
    nodes = [n for name, ns in pubs if name == topic for n in ns]
    if not nodes:
        raise RuntimeError("no publisher of %s" % topic)
    uri = master.lookupNode(nodes[0])
    code, text, proto = xmlrpc.client.ServerProxy(uri).requestTopic(caller_id, topic,
                                                                    [["TCPROS"]])
    if code != 1:
        raise RuntimeError("requestTopic %s: %s" % (topic, text))
    _, host, port = proto
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1)  # before connect: a tiny window
    s.connect((host, port))
    s.sendall(encode_ros_handshake_header({
        "callerid": caller_id, "topic": topic, "md5sum": msg_class._md5sum,
        "type": msg_class._type, "tcp_nodelay": "1"}))
    header = read_ros_handshake_header(s, io.BytesIO(), 65536)
    if "error" in header:
        raise RuntimeError("TCPROS handshake on %s: %s" % (topic, header["error"]))
    return s  # never read again


def windows(times, t0, span):
    """Counts of ``times`` in each 1 s window of [t0, t0 + span), sliding by 0.1 s."""
    import numpy as np

    a = np.asarray(times)
    starts = t0 + np.arange(0.0, span - 1.0 + 1e-9, 0.1)
    return [int(np.count_nonzero((a >= s) & (a < s + 1.0))) for s in starts]


def latency_ms(poses, cmds, t0, t1):
    """``[p50, p99, n]`` of mocap pose in to setpoint out, as a subscriber of both sees it: each
    setpoint received in [t0, t1) less the latest pose received before it, ms (the node computes
    a setpoint on the first pose of each period); None without setpoints."""
    import numpy as np

    p = np.asarray(poses)
    c = np.asarray([t for t in cmds if t0 <= t < t1])
    i = np.searchsorted(p, c) - 1
    d = (c[i >= 0] - p[i[i >= 0]]) * 1e3
    if d.size == 0:
        return None
    return [float(np.percentile(d, 50)), float(np.percentile(d, 99)), int(d.size)]


def max_gap(times, t0, t1):
    import numpy as np

    a = np.asarray([t for t in times if t0 <= t <= t1])
    if a.size < 2:
        return t1 - t0
    return float(max(np.diff(a).max(), a[0] - t0, t1 - a[-1]))


# -- inside the namespace -----------------------------------------------------------------------
def inner(result_path):
    """Runs in the namespace: the flight, the stalls, the measurements; writes JSON results."""
    res = {"ok": False}
    for cmd in (["ip", "link", "set", "lo", "up"],
                ["sysctl", "-w", "net.ipv4.tcp_wmem=%s" % TCP_MEM],
                ["sysctl", "-w", "net.ipv4.tcp_rmem=%s" % TCP_MEM]):
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if p.returncode != 0:
            res["error"] = "%s failed: %s" % (" ".join(cmd), p.stdout.strip())
            _write(result_path, res)
            return 1
    with open("/proc/sys/net/ipv4/tcp_wmem") as f:
        res["tcp_wmem"] = f.read().split()
    os.environ["ROS_MASTER_URI"] = "http://127.0.0.1:11311"
    os.environ["ROS_IP"] = "127.0.0.1"
    os.environ.pop("ROS_HOSTNAME", None)
    launch = subprocess.Popen(
        ["roslaunch", "gate_bringup", "flight.launch",
         "controller:=pd", "auto_offboard:=true", "start:=[-4.0, 0.3, 0.3, 0.1]",
         "output:=log"], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        res.update(_measure())
        res["ok"] = True
    except Exception as e:  # the outer test reports it
        res["error"] = "%s: %s" % (type(e).__name__, e)
    finally:
        _write(result_path, res)
        launch.send_signal(2)
        try:
            launch.wait(20.0)
        except subprocess.TimeoutExpired:
            launch.kill()
    return 0


def _write(path, res):
    with open(path, "w") as f:
        json.dump(res, f)


def _measure():
    import rosgraph
    import rospy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from std_msgs.msg import Empty, String

    from gate_sim.ros import interface

    deadline = time.monotonic() + 30.0
    while not rosgraph.is_master_online():
        if time.monotonic() > deadline:
            raise RuntimeError("no master in the namespace")
        time.sleep(0.2)
    rospy.init_node("flight_stall_check", disable_signals=True)
    lock = threading.Lock()
    cmds, poses, states = [], [], []

    def on_cmd(msg):
        with lock:
            cmds.append(time.monotonic())

    def on_pose(msg):
        with lock:
            poses.append(time.monotonic())

    def on_state(msg):
        with lock:
            states.append((time.monotonic(), msg.data))

    status = [""]
    policy = "/" + interface.POLICY_NODE_NAME
    rospy.Subscriber(interface.CMD_TOPIC, TwistStamped, on_cmd, tcp_nodelay=True)
    rospy.Subscriber(interface.pose_topic("drone"), PoseStamped, on_pose, tcp_nodelay=True)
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
    t_fly = time.monotonic()
    time.sleep(UNSTALLED_S)  # the latency without a stalled viewer first
    master = rosgraph.Master("/flight_stall_viewer")
    stalls = [stalled_subscriber(master, topic, cls, "/flight_stall_viewer_%d" % i)
              for i, (topic, cls) in enumerate(
                  ((interface.CMD_TOPIC, TwistStamped),
                   (interface.pose_topic("drone"), PoseStamped),
                   (interface.VELOCITY_TOPIC, TwistStamped)))]
    t0 = time.monotonic()
    while estop.get_num_connections() < 1 and time.monotonic() < t0 + 5.0:
        time.sleep(0.01)
    time.sleep(max(0.0, t0 + WINDOW_S - time.monotonic()))
    send_queues = _send_queues()
    t1 = time.monotonic()
    with lock:
        n_states = len(states)
    t_stop = time.monotonic()
    estop.publish(Empty())
    deadline = t_stop + 3.0
    hold = None
    while hold is None and time.monotonic() < deadline:
        with lock:
            hold = next((t for t, s in states[n_states:] if s == "HOLD"), None)
        time.sleep(0.005)
    time.sleep(1.0)
    with lock:
        c, p = list(cmds), list(poses)
    out = {
        "cmd_windows": windows(c, t0, WINDOW_S), "pose_windows": windows(p, t0, WINDOW_S),
        "cmd_max_gap_s": max_gap(c, t0, t1), "pose_max_gap_s": max_gap(p, t0, t1),
        "estop_to_hold_s": None if hold is None else hold - t_stop,
        "status_after_estop": status[0],
        "cmds_after_estop": len([t for t in c if t > t_stop]),
        "send_queues_bytes": send_queues,
        "latency_ms_unstalled": latency_ms(p, c, t_fly, t0),
        "latency_ms_stalled": latency_ms(p, c, t0 + 5.0, t1),
    }
    for s in stalls:
        s.close()
    return out


def _send_queues():
    """The largest send queues in the namespace (``ss -tn`` Send-Q, bytes): the data the kernel
    holds toward the stalled readers (their buffers are full when these reach the caps)."""
    p = subprocess.run(["ss", "-tnH"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    q = []
    for line in p.stdout.splitlines():
        f = line.split()
        if len(f) >= 3 and f[2].isdigit():
            q.append(int(f[2]))
    return sorted(q, reverse=True)[:4]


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
