"""End-to-end latency of the flight: mocap pose published -> setpoint received at mavros's place,
and a stalled viewer to test it against (``rosrun gate_policy latency_probe``; issue 19).

:class:`Recorder` subscribes to the mocap pose and to cmd_vel, as mavros would, and pairs each
setpoint with the pose it answers: the latest pose whose header stamp is not after the
setpoint's (the node stamps a setpoint when it computes it, from the newest pose). The latency is
the setpoint's arrival less that pose's stamp, so it holds the pose's transport, the node's work
and the setpoint's transport. Both stamps and the arrival must be read on one clock: run the
probe on the machine that stamps the poses, or keep the clocks synced (chrony).
:func:`stalled_subscriber` is a TCPROS subscriber that completes the handshake and never reads,
as a ground-station viewer on a dead Wi-Fi link does. benchmarks/e2e.py and
tests/ros/flight_stall_check.py use both; docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import io
import os
import socket
import subprocess
import sys
import threading
import time
import xmlrpc.client

import numpy as np

from gate_sim.ros import interface


def stalled_subscriber(master, topic, msg_class, caller_id):
    """A TCPROS connection to the publisher of ``topic`` that completes the handshake and then
    never reads (its receive buffer as small as the kernel allows). Returns the socket: close it
    to end the stall. ``master`` is a ``rosgraph.Master``."""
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


def stall_topics(topics, name="/latency_probe_viewer"):
    """A :func:`stalled_subscriber` on each ``(topic, msg_class)``; returns the sockets."""
    import rosgraph

    master = rosgraph.Master(name)
    return [stalled_subscriber(master, topic, cls, "%s_%d" % (name, i))
            for i, (topic, cls) in enumerate(topics)]


class Recorder:
    """Arrival times and header stamps (s, ``rospy.Time.now()``'s clock) of the mocap pose and
    the setpoints, from subscriptions with ``tcp_nodelay`` (needs ``rospy.init_node``)."""

    def __init__(self, pose_topic=None, cmd_topic=interface.CMD_TOPIC):
        import rospy
        from geometry_msgs.msg import PoseStamped, TwistStamped

        self._lock = threading.Lock()
        self.poses, self.cmds = [], []  # (arrival, stamp)
        self._now = rospy.get_rostime
        self._subs = [
            rospy.Subscriber(pose_topic or interface.pose_topic("drone"), PoseStamped,
                             self._cb, self.poses, tcp_nodelay=True),
            rospy.Subscriber(cmd_topic, TwistStamped, self._cb, self.cmds, tcp_nodelay=True)]

    def _cb(self, msg, out):
        t = self._now().to_sec()
        with self._lock:
            out.append((t, msg.header.stamp.to_sec()))

    def now(self):
        return self._now().to_sec()

    def snapshot(self):
        """``(poses, cmds)``: arrays of shape (n, 2), columns arrival and stamp."""
        with self._lock:
            return (np.asarray(self.poses, dtype=np.float64).reshape(-1, 2),
                    np.asarray(self.cmds, dtype=np.float64).reshape(-1, 2))


def pair_latency_ms(poses, cmds, t0=-np.inf, t1=np.inf):
    """Latencies (ms) of the setpoints that arrived in [t0, t1): each one's arrival less the stamp
    of the latest pose stamped at or before the setpoint's stamp (arrays as
    :meth:`Recorder.snapshot` gives them)."""
    poses, cmds = np.asarray(poses).reshape(-1, 2), np.asarray(cmds).reshape(-1, 2)
    c = cmds[(cmds[:, 0] >= t0) & (cmds[:, 0] < t1)]
    stamps = np.sort(poses[:, 1])
    i = np.searchsorted(stamps, c[:, 1], side="right") - 1
    ok = i >= 0
    return (c[ok, 0] - stamps[i[ok]]) * 1e3


def summary_ms(latencies):
    """``{"p50_ms", "p99_ms", "max_ms", "n"}`` of :func:`pair_latency_ms`'s values (None: none)."""
    a = np.asarray(latencies, dtype=np.float64)
    if a.size == 0:
        return None
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "n": int(a.size)}


def windows(times, t0, span):
    """Counts of ``times`` in each 1 s window of [t0, t0 + span), sliding by 0.1 s."""
    a = np.asarray(times)
    starts = t0 + np.arange(0.0, span - 1.0 + 1e-9, 0.1)
    return [int(np.count_nonzero((a >= s) & (a < s + 1.0))) for s in starts]


def max_gap(times, t0, t1):
    """The longest wait (s) between two of ``times`` in [t0, t1], the edges included."""
    a = np.asarray([t for t in times if t0 <= t <= t1])
    if a.size < 2:
        return t1 - t0
    return float(max(np.diff(a).max(), a[0] - t0, t1 - a[-1]))


def send_queues(top=4):
    """The largest TCP send queues on this host / network namespace (``ss -tn`` Send-Q, bytes):
    what the kernel holds toward stalled readers."""
    p = subprocess.run(["ss", "-tnH"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       universal_newlines=True)
    q = []
    for line in p.stdout.splitlines():
        f = line.split()
        if len(f) >= 3 and f[2].isdigit():
            q.append(int(f[2]))
    return sorted(q, reverse=True)[:top]


#: Send / receive buffer caps (min, default, max; bytes) that make a stall bite in seconds, not
#: the ~19 minutes Linux's default 4 MB maximum takes at a pose's 3.5 KB/s.
CAPPED_TCP_MEM = "4096 16384 32768"


def cap_namespace(tcp_mem=CAPPED_TCP_MEM):
    """In a network namespace of one's own (``unshare -n``): loopback up, ``net.ipv4.tcp_wmem`` /
    ``tcp_rmem`` = ``tcp_mem`` (both per namespace), and a ROS master URI on 127.0.0.1. Raises
    RuntimeError naming the step that failed (no root / CAP_NET_ADMIN, say)."""
    for cmd in (["ip", "link", "set", "lo", "up"],
                ["sysctl", "-w", "net.ipv4.tcp_wmem=%s" % tcp_mem],
                ["sysctl", "-w", "net.ipv4.tcp_rmem=%s" % tcp_mem]):
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           universal_newlines=True)
        if p.returncode != 0:
            raise RuntimeError("%s failed: %s" % (" ".join(cmd), p.stdout.strip()))
    with open("/proc/sys/net/ipv4/tcp_wmem") as f:
        if f.read().split() != tcp_mem.split():
            raise RuntimeError("net.ipv4.tcp_wmem did not take %r" % tcp_mem)
    os.environ["ROS_MASTER_URI"] = "http://127.0.0.1:11311"
    os.environ["ROS_IP"] = "127.0.0.1"
    os.environ.pop("ROS_HOSTNAME", None)


def wait_for_master(timeout=30.0):
    """Wait for the ROS master (``rosgraph.is_master_online``), RuntimeError after ``timeout``."""
    import rosgraph

    deadline = time.monotonic() + timeout
    while not rosgraph.is_master_online():
        if time.monotonic() > deadline:
            raise RuntimeError("no ROS master at %s after %.0f s"
                               % (os.environ.get("ROS_MASTER_URI"), timeout))
        time.sleep(0.2)


def launch_flight(args, workspace=None):
    """``roslaunch gate_bringup flight.launch ARGS`` (output to the log), in this workspace or,
    with ``workspace``, in that checkout's (``WORKSPACE/scripts/env.sh`` sourced first: another
    commit's nodes under this probe). Returns the Popen; end it with SIGINT."""
    cmd = ["roslaunch", "gate_bringup", "flight.launch"] + list(args) + ["output:=log"]
    if workspace:
        env_sh = os.path.join(os.path.abspath(workspace), "scripts", "env.sh")
        if not os.path.isfile(env_sh):
            raise RuntimeError("%s: no scripts/env.sh (bootstrapped checkout?)" % workspace)
        cmd = ["bash", "-c", 'source "$0" && exec "$@"', env_sh] + cmd
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)


def stop_launch(proc, timeout=20.0):
    proc.send_signal(2)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="rosrun gate_policy latency_probe",
        description="Pose published -> setpoint received latency of a running flight, as "
                    "mavros sees it (p50 / p99 / max), optionally with a stalled viewer.")
    p.add_argument("--seconds", type=float, default=10.0, help="measured span (default 10)")
    p.add_argument("--pose-topic", default=interface.pose_topic("drone"))
    p.add_argument("--cmd-topic", default=interface.CMD_TOPIC)
    p.add_argument("--stall", action="store_true",
                   help="after the first span, stall a viewer on cmd_vel and the pose (a "
                        "subscriber that never reads) and measure a second span")
    args = p.parse_args(argv)
    if not args.seconds > 0:
        p.error("--seconds must be > 0")
    return args


def _print(label, s):
    if s is None:
        print("%s: no setpoints" % label)
    else:
        print("%s: p50 %.3f ms, p99 %.3f ms, max %.3f ms over %d setpoints"
              % (label, s["p50_ms"], s["p99_ms"], s["max_ms"], s["n"]))


def main(argv=None):
    args = parse_args(argv)
    import rospy
    from geometry_msgs.msg import PoseStamped, TwistStamped

    rospy.init_node("latency_probe", anonymous=True)
    if rospy.get_param("/use_sim_time", False):
        print("latency_probe: error: /use_sim_time is set; the probe needs wall-clock stamps",
              file=sys.stderr)
        return interface.EXIT_BAD_PARAM
    rec = Recorder(args.pose_topic, args.cmd_topic)
    t0 = rec.now()
    time.sleep(args.seconds)
    poses, cmds = rec.snapshot()
    _print("no stall", summary_ms(pair_latency_ms(poses, cmds, t0)))
    if args.stall:
        stalls = stall_topics(((args.cmd_topic, TwistStamped), (args.pose_topic, PoseStamped)))
        t1 = rec.now()
        time.sleep(args.seconds)
        poses, cmds = rec.snapshot()
        _print("stalled viewer", summary_ms(pair_latency_ms(poses, cmds, t1)))
        for s in stalls:
            s.close()
    return 0
