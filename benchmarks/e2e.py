"""End-to-end flight latency: mocap pose published -> setpoint received at the mavros stand-in,
with and without a stalled viewer (issue 19; :mod:`gate_policy.latency_probe` measures).

Each measurement runs ``flight.launch`` (realtime gate_sim, PD, auto_offboard) on a master of its
own in a network namespace of its own (``unshare -n``, needs root / CAP_SYS_ADMIN) whose TCP
buffers are capped at 32 KB, so that a viewer that stops reading fills its send buffer within
seconds, as it would after minutes on a real link. Once the node flies: a span without a stall,
then raw subscribers that never read connect to cmd_vel, the pose and velocity_local, and after
5 s a second span. ``python -m benchmarks.e2e [--seconds S] [--workspace DIR]`` measures once;
``--compare DIR --rounds N`` interleaves this checkout with another (bootstrapped) one, both
measured by this probe, and prints medians with after / before ratios; docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from . import table

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH_ARGS = ("controller:=pd", "auto_offboard:=true", "start:=[-4.0, 0.3, 0.3, 0.1]")
SETTLE_S = 5.0  #: after the stalled viewers connect, before the second span (buffers fill)
CASES = ("no stall", "stalled viewer")


# -- inside the namespace -----------------------------------------------------------------------
def _inner(path, workspace, span_s):
    from gate_policy import latency_probe as lp

    res = {"ok": False}
    try:
        lp.cap_namespace()
        proc = lp.launch_flight(LAUNCH_ARGS, workspace)
        try:
            res.update(_measure(span_s))
            res["ok"] = True
        finally:
            lp.stop_launch(proc)
    except Exception as e:  # the outer process reports it
        res["error"] = "%s: %s" % (type(e).__name__, e)
    with open(path, "w") as f:
        json.dump(res, f)
    return 0


def _measure(span_s):
    import rospy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from std_msgs.msg import String

    from gate_policy import latency_probe as lp
    from gate_sim.ros import interface

    lp.wait_for_master()
    rospy.init_node("bench_e2e", disable_signals=True)
    state = [None]
    rospy.Subscriber("/%s/state" % interface.POLICY_NODE_NAME, String,
                     lambda m: state.__setitem__(0, m.data))
    rec = lp.Recorder()
    deadline = time.monotonic() + 60.0
    while state[0] != "FLY":
        if time.monotonic() > deadline:
            raise RuntimeError("the node did not reach FLY (state %s)" % state[0])
        time.sleep(0.02)
    t0 = rec.now()
    time.sleep(span_s)
    t_stall = rec.now()
    stalls = lp.stall_topics(((interface.CMD_TOPIC, TwistStamped),
                              (interface.pose_topic("drone"), PoseStamped),
                              (interface.VELOCITY_TOPIC, TwistStamped)), "/bench_e2e_viewer")
    time.sleep(SETTLE_S)
    t1 = rec.now()
    time.sleep(span_s)
    t2 = rec.now()
    queues = lp.send_queues()
    poses, cmds = rec.snapshot()
    for s in stalls:
        s.close()
    out = {"send_queues_bytes": queues}
    for case, (a, b) in zip(CASES, ((t0, t_stall), (t1, t2))):
        n = int(((cmds[:, 0] >= a) & (cmds[:, 0] < b)).sum())
        inside = poses[(poses[:, 0] >= a) & (poses[:, 0] < b)]
        out[case] = {"latency": lp.summary_ms(lp.pair_latency_ms(poses, cmds, a, b)),
                     "setpoints_per_s": n / (b - a),
                     "pose_transport": lp.summary_ms((inside[:, 0] - inside[:, 1]) * 1e3)}
    return out


# -- outside ------------------------------------------------------------------------------------
def measure(workspace=None, span_s=10.0):
    """One measurement (both cases) in a capped network namespace; ``workspace`` runs another
    checkout's nodes. Returns ``{case: {"latency": {p50_ms, p99_ms, max_ms, n} | None,
    "setpoints_per_s"}, "send_queues_bytes"}``; raises :class:`table.SkipRow` when the namespace
    cannot be made, RuntimeError when the flight failed."""
    fd, path = tempfile.mkstemp(prefix="bench_e2e_", suffix=".json")
    os.close(fd)
    cmd = ["unshare", "-n", "--", sys.executable, "-m", "benchmarks.e2e", "--inner", path,
           "--seconds", str(span_s)] + (["--workspace", workspace] if workspace else [])
    try:
        p = subprocess.run(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           universal_newlines=True, timeout=2 * span_s + SETTLE_S + 150)
        if p.returncode != 0:
            raise table.SkipRow("needs a network namespace of its own (unshare -n, root): %s"
                                % p.stdout.strip()[-300:])
        with open(path) as f:
            res = json.load(f)
    finally:
        os.unlink(path)
    if not res.get("ok"):
        err = res.get("error", "no result")
        if "failed:" in err:  # a namespace step (sysctl, ip)
            raise table.SkipRow("cannot cap the namespace's TCP buffers: %s" % err)
        raise RuntimeError(err)
    return res


def _fmt_case(c):
    lat = c["latency"]
    if lat is None:
        return "no setpoints (%.1f/s)" % c["setpoints_per_s"]
    pose = c.get("pose_transport") or {"p50_ms": float("nan")}
    return ("p50 %.3f / p99 %.3f / max %.3f ms over %d setpoints, %.1f setpoints/s (pose "
            "stamp -> the probe: p50 %.3f ms)" % (lat["p50_ms"], lat["p99_ms"], lat["max_ms"],
                                                  lat["n"], c["setpoints_per_s"], pose["p50_ms"]))


def register_rows():
    """Four rows (p50, p99; without and with a stalled viewer) from one measurement, group
    ``policy``."""
    cache = {}

    def row(case, pct):
        def f(seconds):
            if "r" not in cache:
                cache["r"] = measure(span_s=max(5.0, 4.0 * seconds))
            c = cache["r"][case]
            if c["latency"] is None:
                raise table.SkipRow("no setpoints reached the mavros stand-in (%s)" % case)
            return ("e2e latency %s (pose published -> setpoint at mavros, %s)" % (pct, case),
                    c["latency"]["%s_ms" % pct], "ms", _fmt_case(c))

        return f

    for case in CASES:
        for pct in ("p50", "p99"):
            table.register(row(case, pct), name="e2e latency %s %s" % (pct, case),
                           group="policy")


def compare(other, rounds, span_s):
    """Interleaved rounds of this checkout and ``other`` (order alternating); prints every round
    and the medians with after / before ratios (lower latency is better)."""
    import numpy as np

    trees = (("after", None), ("before", other))
    runs = {tag: [] for tag, _ in trees}
    for r in range(rounds):
        for tag, ws in (trees if r % 2 == 0 else trees[::-1]):
            res = measure(ws, span_s)
            runs[tag].append(res)
            print("round %d %-6s %s" % (r + 1, tag, "; ".join(
                "%s: %s" % (case, _fmt_case(res[case])) for case in CASES)), flush=True)
    print("\n| case | statistic | after (ms) | before (ms) | after / before |")
    print("|---|---|---|---|---|")
    for case in CASES:
        for pct in ("p50_ms", "p99_ms"):
            med = {}
            for tag in runs:
                vals = [x[case]["latency"][pct] for x in runs[tag] if x[case]["latency"]]
                med[tag] = float(np.median(vals)) if vals else None
            ratio = ("%.2f" % (med["after"] / med["before"])
                     if med["after"] is not None and med["before"] else "-")
            print("| %s | %s | %s | %s | %s |" % (case, pct[:3], _num(med["after"]),
                                                  _num(med["before"]), ratio))
        rates = {tag: float(np.median([x[case]["setpoints_per_s"] for x in runs[tag]]))
                 for tag in runs}
        print("| %s | setpoints/s | %.1f | %.1f | |" % (case, rates["after"], rates["before"]))
    print("\n(medians of %d rounds, %.0f s spans; before = %s)" % (rounds, span_s, other))


def _num(v):
    return "-" if v is None else "%.3f" % v


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.e2e",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=10.0, help="each measured span (s)")
    p.add_argument("--workspace", default=None, help="run another checkout's nodes")
    p.add_argument("--compare", default=None, metavar="DIR",
                   help="interleave with this (bootstrapped) checkout, the 'before'")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--inner", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if not args.seconds > 0 or args.rounds < 1:
        p.error("--seconds must be > 0 and --rounds >= 1")
    if args.inner:
        return _inner(args.inner, args.workspace, args.seconds)
    if args.compare:
        compare(args.compare, args.rounds, args.seconds)
        return 0
    res = measure(args.workspace, args.seconds)
    for case in CASES:
        print("%s: %s" % (case, _fmt_case(res[case])))
    print("send queues (bytes): %s" % res["send_queues_bytes"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
