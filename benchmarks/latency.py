"""Pose-in to setpoint-out latency of the flight node's processing path (target: p99 <= 5 ms).

:func:`bench_pipeline` (no ROS master): the node's per-setpoint work in one thread, in flight:
deserialise a ``PoseStamped``, ``FlightCore.on_pose`` + ``step`` (controller included), build and
serialise the ``TwistStamped`` setpoint; everything but the transport. The running node publishes
its own numbers on ``~latency`` (:func:`read_node_latency`). ``python -m benchmarks.latency
[--controller pd|tflite] [--policy PATH] [-n 5000] [--node /gate_policy]``; docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import io
import sys
import time

import numpy as np

from gate_policy.flight import FLY, WAIT_OFFBOARD, FlightCore, FlightParams
from gate_sim.core import frames, spec
from gate_sim.core.frames import GatePose
from gate_sim.ros.interface import MAVROS_FRAME, POLICY_NODE_NAME

from . import table


def _percentiles(seconds):
    a = np.asarray(seconds, dtype=np.float64) * 1e3
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "mean_ms": float(a.mean()), "n": int(a.size)}


def bench_pipeline(controller=None, n=5000, warmup=200, gate=None, seed=0):
    """Latency statistics (ms) of the node's per-setpoint processing, in flight.

    :param controller: callable obs (8,) -> action (4,); default the PD baseline.
    :return: dict ``p50_ms``, ``p99_ms``, ``max_ms``, ``mean_ms``, ``n``.
    """
    from geometry_msgs.msg import PoseStamped, TwistStamped

    from gate_sim.ros import ros_conversions as rc

    if controller is None:
        from gate_policy.pd import PDController

        controller = PDController()
    gate = gate or GatePose()
    core = FlightCore(controller, gate, FlightParams(geofence_gate=[[-100, 100]] * 3, sim=True,
                                                     max_fly_s=1e9))
    rng = np.random.default_rng(seed)
    # poses along a slow approach, pre-serialised (the wire bytes the callback deserialises)
    m = int(n) + int(warmup)
    xs = np.linspace(-4.0, -1.0, m)
    wires = []
    for i in range(m):
        p = np.array([xs[i], 0.3 * np.sin(0.01 * i), 0.2 * np.cos(0.013 * i)])
        p += rng.normal(0.0, 0.002, 3)  # mocap noise
        msg = rc.make_pose_stamped(frames.gate_to_world_position(p, gate),
                                   0.3 * np.sin(0.007 * i), stamp=1.0 + i * spec.TS_S)
        buf = io.BytesIO()
        msg.serialize(buf)
        wires.append(buf.getvalue())
    # into FLY: poses + velocities, then an armed OFFBOARD FCU after the zero stream
    t = 0.0
    while core.state != FLY:
        core.on_pose(t, frames.gate_to_world_position(np.array([-4.0, 0.0, 0.2]), gate), 0.0)
        core.on_velocity(t, np.zeros(3), 0.0)
        core.on_cmd_publishers(t, [])  # the node's master checks
        core.on_mav_frame(t, None)
        # the pilot switches to OFFBOARD once the node waits for it (takeover is edge-triggered)
        core.on_fcu_state(t, True, True, "OFFBOARD" if core.state == WAIT_OFFBOARD else "POSCTL")
        core.step(t)
        t += spec.TS_S
        if t > 10.0:
            raise RuntimeError("bench: FlightCore did not reach FLY: %s" % core.reason)
    pose_msg, cmd_msg = PoseStamped(), TwistStamped()
    out_buf = io.BytesIO()
    times = []
    clock = time.perf_counter
    heartbeat = int(round(1.0 / spec.TS_S))  # /mavros/state arrives with PX4's ~1 Hz heartbeat
    for i in range(m):
        t += spec.TS_S
        core.on_velocity(t, np.zeros(3), 0.0)
        if i % heartbeat == 0:  # (untimed: its own callback in the node)
            core.on_fcu_state(t, True, True, "OFFBOARD")
        t0 = clock()
        pose_msg.deserialize(wires[i])
        position, yaw = rc.pose_to_numpy(pose_msg)
        core.on_pose(t, position, yaw)
        out = core.step(t)
        rc.command_to_twist_stamped(out.command, t, MAVROS_FRAME, cmd_msg)
        out_buf.seek(0)
        cmd_msg.serialize(out_buf)
        dt = clock() - t0
        if out.state != FLY:
            raise RuntimeError("bench: left FLY (%s: %s)" % (out.state, core.reason))
        if i >= warmup:
            times.append(dt)
    return _percentiles(times)


def read_node_latency(node="/" + POLICY_NODE_NAME, timeout=5.0):
    """The running node's ``[p50, p99, max, n]`` (ms) from ``<node>/latency`` (needs rospy init)."""
    import rospy
    from std_msgs.msg import Float64MultiArray

    msg = rospy.wait_for_message(node.rstrip("/") + "/latency", Float64MultiArray, timeout)
    p50, p99, mx, n = msg.data
    return {"p50_ms": p50, "p99_ms": p99, "max_ms": mx, "n": int(n)}


def _latency_rows(controller_kind):
    """Two rows (p50, p99) of :func:`bench_pipeline` with the ``pd`` or ``tflite`` (a random
    exported actor) controller, measured once."""
    cache = {}

    def measure(seconds):
        if "r" not in cache:
            n = max(500, int(seconds * 4000))
            if controller_kind == "tflite":
                import tempfile

                from gate_policy.tflite_policy import TFLitePolicy

                from .learning import export_random_actor

                with tempfile.TemporaryDirectory() as d:
                    cache["r"] = bench_pipeline(TFLitePolicy(export_random_actor(d)), n=n)
            else:
                cache["r"] = bench_pipeline(None, n=n)
        return cache["r"]

    def row(pct):
        def f(seconds):
            r = measure(seconds)
            return ("node latency %s (pose in -> setpoint out, %s controller, in process)"
                    % (pct, controller_kind), r["%s_ms" % pct], "ms",
                    "p50 %.3f / p99 %.3f / max %.3f ms over %d setpoints"
                    % (r["p50_ms"], r["p99_ms"], r["max_ms"], r["n"]))

        return f

    return row("p50"), row("p99")


def register_rows():
    """Node latency p50 / p99 rows for the PD and the TFLite controller (group ``policy``)."""
    for kind in ("pd", "tflite"):
        p50, p99 = _latency_rows(kind)
        table.register(p50, name="node latency p50 %s" % kind, group="policy")
        table.register(p99, name="node latency p99 %s" % kind, group="policy")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks.latency",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--controller", choices=("pd", "tflite"), default="pd")
    parser.add_argument("--policy", default=None, help="actor.tflite (controller tflite)")
    parser.add_argument("-n", type=int, default=5000, help="timed setpoints")
    parser.add_argument("--node", default=None,
                        help="also read the running node's ~latency (e.g. /gate_policy)")
    args = parser.parse_args(argv)
    controller = None
    if args.controller == "tflite":
        if not args.policy:
            parser.error("--controller tflite needs --policy PATH")
        from gate_policy.tflite_policy import TFLitePolicy

        controller = TFLitePolicy(args.policy)
    r = bench_pipeline(controller, n=args.n)
    print("in-process pipeline (%s): p50 %.3f ms, p99 %.3f ms, max %.3f ms, mean %.3f ms over %d"
          % (args.controller, r["p50_ms"], r["p99_ms"], r["max_ms"], r["mean_ms"], r["n"]))
    if args.node:
        import rospy

        rospy.init_node("bench_latency", anonymous=True)
        r = read_node_latency(args.node)
        print("node %s: p50 %.3f ms, p99 %.3f ms, max %.3f ms over %d setpoints"
              % (args.node, r["p50_ms"], r["p99_ms"], r["max_ms"], r["n"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
