"""Closed-loop pass rate of the flight stack in the realtime simulator (``rosrun gate_bringup
sim_flights``): one ``flight.launch sim:=true`` per gate pose (or race course, ``--course``) and
seed, each on its own ROS master, judged from the node's states and the simulator's outcome.
Options and outputs: ``-h``; docs/flight.md.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import time

from gate_sim.core import spec
from gate_sim.core.course_file import CourseError, load_course
from gate_sim.ros import interface

FINAL = ("STOP", "HOLD")
NODES = ("/" + interface.POLICY_NODE_NAME, "/" + interface.SIM_NODE_NAME)
DEFAULT_GATES = "0,0,0,0;2,-1.5,1.2,2.3;-1,2,0.5,-1.0"
DESCRIPTION = "rosrun gate_bringup sim_flights: closed-loop pass rate in the realtime simulator."
EPILOG = """\
For each gate pose in --gates and each seed (--flights N: 0 .. N-1), one flight:

    roslaunch gate_bringup flight.launch sim:=true controller:=C policy:=P auto_offboard:=true \\
        stochastic:=true seed:=S gate_x:=.. gate_y:=.. gate_z:=.. gate_yaw:=.. output:=log

on its own ROS master (roscore -p PORT), watched by a listener node that records the node's
state, the simulator's outcome, the setpoints and /rosout_agg. A flight ends at STOP or HOLD
plus the outcome (or 3 s without one), or at --timeout (result timeout). It passes when the
simulator says success and the node went FLY -> PASSED -> STOP without HOLD.

--course NAME|FILE (repeatable; a shipped course or a course file) flies race courses instead
of --gates: flight.launch course:=NAME (the simulator starts at the course's start), and a flight
passes when the simulator reports "finished" (every gate passed) and the node went FLY ->
PASSED -> STOP without HOLD; the table adds the gates passed (simulator and ~gate_index) and
the lap time (FLY -> finished, wall s).

Output: a table per gate pose on stdout and, in --out DIR, flights.csv, summary.md /
summary.csv and logs/<gate>_s<seed>/ (launch output, ROS logs). Exit status 0 when every gate
pose reaches --min-pass (default 19/20 scaled to N), else 1; 2 on bad arguments.

    rosrun gate_bringup sim_flights --policy /tmp/default_run/actor.tflite \\
        --gates "0,0,0,0;2,-1.5,1.2,2.3" --flights 20 --out /tmp/sim_flights
    rosrun gate_bringup sim_flights --controller pd --gates "0,0,0,0" --flights 10
    rosrun gate_bringup sim_flights --controller pd --course single --course hairpin --flights 10
"""
#: Simulator outcome of a passed flight: single gate, race course.
PASS_OUTCOME = {False: "success", True: "finished"}


# -- listener (child process, a rospy node on the flight's master) --------------------------------


def listen(timeout, grace):
    """Record one flight; print ``READY`` once subscribed, then one JSON line; returns 0."""
    import rosgraph
    import rospy
    from geometry_msgs.msg import TwistStamped
    from rosgraph_msgs.msg import Log
    from std_msgs.msg import Int32, String

    from gate_sim.msg import EpisodeOutcome

    master = rosgraph.Master("/sim_flights_listener")
    t_wait = time.monotonic()
    while True:
        try:
            master.getPid()
            break
        except Exception:
            if time.monotonic() - t_wait > 30.0:
                print(json.dumps({"error": "no ROS master at %s" % rosgraph.get_master_uri()}))
                return 0
            time.sleep(0.1)
    rospy.init_node("sim_flights_listener", anonymous=True, disable_signals=True)
    rec = {"states": [], "outcome": None, "cmd_t": [], "log": [], "gate_index": []}

    def on_state(msg):
        s = rec["states"]
        if not s or s[-1][1] != msg.data:
            s.append((time.monotonic(), msg.data))

    def on_outcome(msg):
        if rec["outcome"] is None:
            rec["outcome"] = (time.monotonic(), msg.outcome, int(msg.steps),
                              float(msg.episode_return), list(msg.final_state),
                              int(getattr(msg, "gates_passed", -1)))

    def on_gate_index(msg):
        rec["gate_index"].append((time.monotonic(), int(msg.data)))

    def on_cmd(msg):
        rec["cmd_t"].append(time.monotonic())

    def on_log(msg):
        if msg.name in NODES and len(rec["log"]) < 300 and (
                msg.level >= Log.WARN or "->" in msg.msg or "start" in msg.msg
                or "outcome" in msg.msg):
            rec["log"].append((time.monotonic(), msg.name, int(msg.level), msg.msg))

    subs = [
        rospy.Subscriber(NODES[0] + "/state", String, on_state, queue_size=100),
        rospy.Subscriber(NODES[1] + "/outcome", EpisodeOutcome, on_outcome, queue_size=10),
        rospy.Subscriber(interface.CMD_TOPIC, TwistStamped, on_cmd, queue_size=200,
                         tcp_nodelay=True),
        rospy.Subscriber("/rosout_agg", Log, on_log, queue_size=200),
        rospy.Subscriber(NODES[0] + "/gate_index", Int32, on_gate_index, queue_size=50),
    ]
    # READY only once the master lists this node as a subscriber of every topic
    me = rospy.get_name()
    want = {s.resolved_name for s in subs}
    while True:
        try:
            _, subscribed, _ = master.getSystemState()
        except Exception:
            subscribed = []
        have = {topic for topic, nodes in subscribed if me in nodes}
        if want <= have:
            break
        if time.monotonic() - t_wait > 30.0:
            print(json.dumps({"error": "subscriptions not registered: %s" % sorted(want - have)}))
            return 0
        time.sleep(0.05)
    print("READY", flush=True)
    t0 = time.monotonic()
    timed_out = interrupted = False
    t_final = None
    try:
        while True:
            now = time.monotonic()
            states = rec["states"]
            if t_final is None and states and states[-1][1] in FINAL:
                t_final = now
            if t_final is not None and (rec["outcome"] is not None or now - t_final >= grace):
                time.sleep(0.2)  # let the last messages (rosout) arrive
                break
            if now - t0 >= timeout:
                timed_out = True
                break
            time.sleep(0.02)
    except KeyboardInterrupt:
        interrupted = True
    out = {"t0": t0, "timed_out": timed_out, "interrupted": interrupted,
           "states": list(rec["states"]), "outcome": rec["outcome"], "cmd_t": list(rec["cmd_t"]),
           "log": list(rec["log"]), "gate_index": list(rec["gate_index"])}
    print(json.dumps(out), flush=True)
    return 0


# -- parent ---------------------------------------------------------------------------------------


def parse_gates(text):
    gates = []
    for part in text.split(";"):
        part = part.strip()
        if not part:
            continue
        vals = [float(v) for v in part.split(",")]
        if len(vals) != 4 or not all(math.isfinite(v) for v in vals):
            raise ValueError("a gate pose is 4 finite numbers x,y,z,yaw, got %r" % part)
        gates.append(tuple(vals))
    if not gates:
        raise ValueError("no gate pose in %r" % text)
    return gates


def gate_label(g):
    return ",".join("%g" % v for v in g)


def free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
    finally:
        s.close()


def port_open(port):
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.settimeout(0.2)
    try:
        return s.connect_ex(("127.0.0.1", port)) == 0
    finally:
        s.close()


def stop(proc, wait_s, name, notes):
    """SIGINT to ``proc``; SIGKILL to its process group after ``wait_s`` s. Returns its status."""
    if proc is None:
        return None
    if proc.poll() is None:
        try:
            proc.send_signal(signal.SIGINT)
        except OSError:
            pass
        try:
            proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            notes.append("%s did not stop within %.0f s of SIGINT: killed" % (name, wait_s))
    # whatever is left in its (own) process group: nodes roslaunch did not reap
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except OSError:
        pass
    try:
        proc.wait(5.0)
    except subprocess.TimeoutExpired:
        notes.append("%s (pid %d) still there after SIGKILL" % (name, proc.pid))
    return proc.returncode


class LineReader(object):
    """Lines of a child's stdout pipe, read in chunks with a deadline (never blocks forever)."""

    def __init__(self, proc):
        self.proc = proc
        self.fd = proc.stdout.fileno()
        self.buf = b""
        self.eof = False

    def ready(self, wait_s):
        """True when a full line (or EOF) is there within ``wait_s`` s."""
        if b"\n" in self.buf or self.eof:
            return True
        r, _, _ = select.select([self.fd], [], [], wait_s)
        if r:
            chunk = os.read(self.fd, 65536)
            if chunk:
                self.buf += chunk
            else:
                self.eof = True
        return b"\n" in self.buf or self.eof

    def line(self, deadline):
        """The next line before ``deadline`` (monotonic), or None."""
        while time.monotonic() < deadline:
            if self.ready(0.1):
                if b"\n" in self.buf:
                    line, self.buf = self.buf.split(b"\n", 1)
                    return line.decode()
                if self.eof:
                    line, self.buf = self.buf, b""
                    return line.decode() if line else None
        return None


def flight_command(args, target, seed):
    """The roslaunch command of one flight; ``target`` a gate pose (4 numbers) or a course
    (name or file)."""
    cmd = ["roslaunch", "gate_bringup", "flight.launch", "sim:=true",
           "controller:=%s" % args.controller, "policy:=%s" % args.policy,
           "auto_offboard:=true", "stochastic:=%s" % ("true" if args.stochastic else "false"),
           "seed:=%d" % seed]
    if isinstance(target, str):
        cmd.append("course:=%s" % target)
    else:
        cmd += ["gate_x:=%r" % target[0], "gate_y:=%r" % target[1], "gate_z:=%r" % target[2],
                "gate_yaw:=%r" % target[3]]
    return cmd + list(getattr(args, "launch_arg", None) or []) + ["output:=log"]


def target_label(target):
    """A gate pose's ``x,y,z,yaw`` or the course as given."""
    return target if isinstance(target, str) else gate_label(target)


def fly_once(args, gate, seed, log_dir, timeout=None):
    """One flight (``gate``: a gate pose or a course); returns a dict row."""
    os.makedirs(log_dir, exist_ok=True)
    notes = []
    timeout = args.timeout if timeout is None else timeout
    course = isinstance(gate, str)
    row = {"controller": args.controller, "gate": target_label(gate), "seed": seed}
    core = listener = launch = None
    t_start = time.monotonic()
    result = None
    data = None
    launch_rc = None
    out_f = open(os.path.join(log_dir, "console.log"), "wb")
    try:
        for _ in range(5):
            port = free_port()
            env = dict(os.environ)
            env["ROS_MASTER_URI"] = "http://127.0.0.1:%d" % port
            env["ROS_LOG_DIR"] = os.path.join(log_dir, "ros")
            env["PYTHONUNBUFFERED"] = "1"
            core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=out_f,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True)
            t = time.monotonic()
            while time.monotonic() - t < 20.0 and core.poll() is None and not port_open(port):
                time.sleep(0.1)
            if core.poll() is None and port_open(port):
                break
            stop(core, 5.0, "roscore", notes)
            notes.append("roscore on port %d did not start" % port)
            core = None
        if core is None:
            raise RuntimeError("no roscore")
        row["port"] = port
        listener = subprocess.Popen(
            [sys.executable, "-m", "gate_policy.sim_flights", "--_listen", "--timeout",
             str(timeout)], env=env, stdout=subprocess.PIPE, stderr=out_f,
            stdin=subprocess.DEVNULL, start_new_session=True)
        reader = LineReader(listener)
        line = reader.line(time.monotonic() + 40.0)
        if line != "READY":
            raise RuntimeError("listener not ready: %r" % (line,))
        cmd = flight_command(args, gate, seed)
        if args.record:
            cmd.append("record:=%s" % os.path.join(log_dir, "flight.bag"))
        row["command"] = " ".join(cmd)
        launch = subprocess.Popen(cmd, env=env, stdout=out_f, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, start_new_session=True)
        hard = time.monotonic() + timeout + 20.0
        line = None
        while time.monotonic() < hard:
            if reader.ready(0.2):
                line = reader.line(hard)
                break
            if launch.poll() is not None:
                launch_rc = launch.returncode
                notes.append("roslaunch exited early with status %s" % launch_rc)
                time.sleep(1.0)
                listener.send_signal(signal.SIGINT)
                line = reader.line(time.monotonic() + 5.0)
                break
        if line:
            try:
                data = json.loads(line)
            except ValueError:
                notes.append("listener output not JSON: %r" % line[:200])
        else:
            notes.append("no result from the listener")
    except Exception as e:  # noqa: BLE001 - one broken flight must not end the run
        notes.append("harness error: %s: %s" % (type(e).__name__, e))
        result = "harness_error"
    finally:
        rc = stop(launch, args.kill_after, "roslaunch", notes)
        if launch_rc is None:
            launch_rc = rc
        stop(listener, 3.0, "listener", notes)
        stop(core, args.kill_after, "roscore", notes)
        out_f.close()
    row["wall_s"] = round(time.monotonic() - t_start, 2)
    row["launch_rc"] = launch_rc
    row.update(judge(data, result, notes, course=course))
    row["notes"] = "; ".join(notes)
    row["log_dir"] = log_dir
    return row


def judge(data, result, notes, course=False):
    """Per-flight fields from the listener's record; ``course``: a race course (passed on the
    simulator's ``finished``, else ``success``)."""
    want = PASS_OUTCOME[bool(course)]
    r = {"result": result or "no_data", "outcome": "", "states": "", "hold": False,
         "gates_passed": "", "gate_index": "",
         "hold_reason": "", "hold_from": "", "stop_no_hold": False, "time_to_gate_s": "",
         "sim_time_s": "",
         "fly_to_passed_s": "", "start_gate_frame": "", "final_state": "", "setpoint_hz": "",
         "setpoint_max_gap_ms": "", "first_state": ""}
    if not data:
        return r
    if "error" in data:
        notes.append("listener: %s" % data["error"])
        return r
    states = data["states"]
    seq = [s for _, s in states]
    r["states"] = ">".join(seq)
    r["first_state"] = seq[0] if seq else ""
    t = {}
    for ts, s in states:
        t.setdefault(s, ts)
    r["hold"] = "HOLD" in seq
    if r["hold"] and seq.index("HOLD") > 0:
        r["hold_from"] = seq[seq.index("HOLD") - 1]
    r["stop_no_hold"] = "STOP" in seq and not r["hold"]
    out = data["outcome"]
    if out is not None:
        t_out, name, steps, _ret, final = out[:5]
        r["outcome"] = name
        if len(out) > 5 and out[5] >= 0:
            r["gates_passed"] = out[5]
        r["sim_time_s"] = round(steps * spec.TS_S, 3)
        r["final_state"] = "[%s]" % ", ".join("%.3f" % v for v in final)
        if "FLY" in t and name == want:
            r["time_to_gate_s"] = round(t_out - t["FLY"], 3)
    if "FLY" in t and "PASSED" in t:
        r["fly_to_passed_s"] = round(t["PASSED"] - t["FLY"], 3)
    if data.get("gate_index"):
        r["gate_index"] = data["gate_index"][-1][1]
    for _, name, level, msg in data["log"]:
        m = re.search(r"(?:gate frame|\(world) \[([^\]]*)\]", msg)  # a course: world frame
        if name == NODES[1] and m and not r["start_gate_frame"]:
            r["start_gate_frame"] = "[%s]" % m.group(1)
        if name == NODES[0] and "-> HOLD" in msg and not r["hold_reason"]:
            r["hold_reason"] = msg.split("-> HOLD:", 1)[-1].strip()
    # setpoint stream while flying (FLY until PASSED / HOLD / the end)
    if "FLY" in t:
        end = min([t[s] for s in ("PASSED", "HOLD") if s in t] or [data["t0"] + 1e9])
        ct = [c for c in data["cmd_t"] if t["FLY"] <= c <= end]
        if len(ct) > 2:
            gaps = [b - a for a, b in zip(ct, ct[1:])]
            r["setpoint_hz"] = round((len(ct) - 1) / (ct[-1] - ct[0]), 2)
            r["setpoint_max_gap_ms"] = round(max(gaps) * 1e3, 1)
    if seq and seq[0] in ("FLY", "PASSED", "STOP", "HOLD"):
        notes.append("listener joined late (first state %s)" % seq[0])
    # the result
    if r["hold"]:
        r["result"] = "hold"
    elif out is not None and out[1] != want:
        r["result"] = out[1]
    elif data["timed_out"] or data["interrupted"]:
        r["result"] = "timeout" if data["timed_out"] else "launch_exited"
    elif out is None:
        r["result"] = "no_outcome"
    elif r["stop_no_hold"]:
        r["result"] = "pass"
    else:
        r["result"] = "no_stop"
    return r


FIELDS = ["controller", "gate", "seed", "result", "outcome", "gates_passed", "gate_index",
          "stop_no_hold", "hold",
          "hold_from", "hold_reason", "time_to_gate_s", "sim_time_s", "fly_to_passed_s",
          "start_gate_frame",
          "final_state", "states", "first_state", "setpoint_hz", "setpoint_max_gap_ms", "wall_s",
          "launch_rc", "port", "notes", "log_dir", "command"]


def summarise(rows):
    """One summary dict per (controller, gate) in order of appearance."""
    groups = {}
    for r in rows:
        groups.setdefault((r["controller"], r["gate"]), []).append(r)
    out = []
    for (controller, gate), rs in groups.items():
        ttg = [r["time_to_gate_s"] for r in rs
               if r["result"] == "pass" and r["time_to_gate_s"] != ""]
        sim = [r["sim_time_s"] for r in rs if r["result"] == "pass" and r["sim_time_s"] != ""]
        gp = [r["gates_passed"] for r in rs if r.get("gates_passed", "") != ""]
        fails = {}
        for r in rs:
            if r["result"] != "pass":
                fails.setdefault(r["result"], []).append(str(r["seed"]))
        out.append({
            "controller": controller, "gate": gate, "flights": len(rs),
            "passes": sum(r["result"] == "pass" for r in rs),
            "outcome_success": sum(r["outcome"] in PASS_OUTCOME.values() for r in rs),
            "mean_gates_passed": round(sum(gp) / len(gp), 2) if gp else "",
            "hold": sum(bool(r["hold"]) for r in rs),
            "timeouts": sum(r["result"] == "timeout" for r in rs),
            "mean_time_to_gate_s": round(sum(ttg) / len(ttg), 2) if ttg else "",
            "max_time_to_gate_s": round(max(ttg), 2) if ttg else "",
            "mean_sim_time_s": round(sum(sim) / len(sim), 2) if sim else "",
            "failures": "; ".join("%s: seeds %s" % (k, ",".join(v)) for k, v in fails.items()),
        })
    return out


def table(summary):
    head = ("| controller | gate x,y,z,yaw / course | pass / flights | sim success / finished | "
            "mean gates passed | HOLD | timeout | mean FLY->gate (lap) s | max s | mean sim s | "
            "failures |")
    lines = [head, "|" + "---|" * 11]
    for s in summary:
        lines.append("| %s | %s | %d / %d | %d | %s | %d | %d | %s | %s | %s | %s |" % (
            s["controller"], s["gate"], s["passes"], s["flights"], s["outcome_success"],
            s.get("mean_gates_passed", "") if s.get("mean_gates_passed", "") != "" else "-",
            s["hold"], s["timeouts"], s["mean_time_to_gate_s"], s["max_time_to_gate_s"],
            s["mean_sim_time_s"], s["failures"] or "-"))
    return "\n".join(lines)


def write_outputs(out_dir, rows, summary, header):
    with open(os.path.join(out_dir, "flights.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    if summary:
        with open(os.path.join(out_dir, "summary.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(summary[0].keys()))
            w.writeheader()
            for s in summary:
                w.writerow(s)
    with open(os.path.join(out_dir, "summary.md"), "w") as f:
        f.write(header + "\n\n" + table(summary) + "\n\n")
        f.write("| controller | gate | seed | result | outcome | gates passed | start (gate "
                "frame) | FLY->gate s | HOLD reason | states | notes |\n" + "|" + "---|" * 11
                + "\n")
        for r in rows:
            f.write("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n" % (
                r["controller"], r["gate"], r["seed"], r["result"], r["outcome"],
                r.get("gates_passed", ""),
                r["start_gate_frame"], r["time_to_gate_s"],
                "%s: %s" % (r["hold_from"], r["hold_reason"]) if r["hold"] else "", r["states"],
                r["notes"]))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(
        prog="sim_flights", description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--gates", default=DEFAULT_GATES,
                   help='gate poses "x,y,z,yaw;x,y,z,yaw;..." (world ENU, m and rad; default %s)'
                   % DEFAULT_GATES)
    p.add_argument("--course", action="append", default=[], metavar="NAME|FILE",
                   help="fly this race course (a shipped name or a course file; repeatable) "
                   "instead of --gates; passed = the simulator reports finished")
    p.add_argument("--flights", type=int, default=20,
                   help="flights (seeds) per gate pose / course")
    p.add_argument("--seed0", type=int, default=0, help="first seed (seeds seed0 .. seed0+N-1)")
    p.add_argument("--seeds", default="",
                   help='explicit seeds "3,3,7" (repeats allowed); overrides --flights/--seed0')
    p.add_argument("--record", action="store_true",
                   help="record each flight (flight.launch record:=) to logs/.../flight.bag")
    p.add_argument("--controller", default="tflite", choices=("tflite", "pd", "racer"))
    p.add_argument("--launch-arg", action="append", default=[], metavar="NAME:=VALUE",
                   help="an extra flight.launch argument for every flight (repeatable), e.g. "
                        "gate_offsets:=true (the gates off their survey, corrected on "
                        "~gate_poses)")
    p.add_argument("--policy", default=os.path.expanduser("~/.ros/gate_td3/latest/actor.tflite"),
                   help="actor.tflite (actor.json beside it); ignored by --controller pd")
    p.add_argument("--timeout", type=float, default=0.0,
                   help="per-flight limit, s from the launch start (then: result timeout); "
                   "0 (default): 40 s for a gate, 20 s + 6 s per gate for a course")
    p.add_argument("--kill-after", type=float, default=15.0,
                   help="SIGKILL the launch / master this long after SIGINT, s")
    p.add_argument("--deterministic", dest="stochastic", action="store_false",
                   help="the deterministic model (default: stochastic:=true)")
    p.add_argument("--min-pass", type=float, default=0.95,
                   help="pass fraction each gate pose needs for exit status 0 (default 0.95)")
    p.add_argument("--out", default="", help="folder for flights.csv, summary.md/.csv, logs/ "
                   "(default: ./sim_flights_<time>)")
    p.add_argument("--_listen", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--_grace", type=float, default=3.0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args._listen:
        return listen(args.timeout, args._grace)
    timeouts = {}
    if args.course:
        gates = []
        for c in args.course:
            try:
                course = load_course(c)
            except CourseError as e:
                p.error("--course: %s" % e)
            # a file travels to roslaunch as an absolute path (the launch runs elsewhere)
            target = os.path.abspath(c) if os.path.isfile(c) else c
            gates.append(target)
            timeouts[target] = args.timeout or 20.0 + 6.0 * course.n_gates
    else:
        try:
            gates = parse_gates(args.gates)
        except ValueError as e:
            p.error(str(e))
    if args.flights < 1 or args.timeout < 0:
        p.error("--flights must be >= 1 and --timeout >= 0")
    for a in args.launch_arg:
        name = a.split(":=", 1)[0]
        if ":=" not in a or not name or not name.replace("_", "").isalnum():
            p.error("--launch-arg must be NAME:=VALUE, got %r" % a)
        if name in ("sim", "controller", "policy", "auto_offboard", "stochastic", "seed",
                    "course", "output"):
            p.error("--launch-arg %s: set by sim_flights itself (use its own option)" % name)
    args.timeout = args.timeout or 40.0
    try:
        seeds = ([int(v) for v in args.seeds.split(",") if v.strip()] if args.seeds.strip()
                 else list(range(args.seed0, args.seed0 + args.flights)))
    except ValueError:
        p.error("--seeds must be comma-separated integers, got %r" % args.seeds)
    if not seeds:
        p.error("no seeds")
    args.policy = os.path.abspath(os.path.expanduser(args.policy))
    if args.controller == "tflite":
        for f in (args.policy, os.path.splitext(args.policy)[0] + ".json"):
            if not os.path.isfile(f):
                p.error("no %s (give --policy PATH/actor.tflite with its actor.json)" % f)
    out_dir = os.path.abspath(args.out or "sim_flights_%s"
                              % datetime.datetime.now().strftime("%Y%m%d_%H%M%S"))
    os.makedirs(out_dir, exist_ok=True)
    seed_text = ("%d..%d" % (seeds[0], seeds[-1]) if seeds == list(range(seeds[0], seeds[-1] + 1))
                 else ",".join(str(v) for v in seeds))
    header = ("sim_flights %s: controller %s%s, %s model, seeds %s, timeout %s s, %s"
              % (datetime.datetime.now().isoformat(timespec="seconds"), args.controller,
                 " (%s)" % args.policy if args.controller == "tflite" else "",
                 "stochastic" if args.stochastic else "deterministic", seed_text,
                 ", ".join("%s %.0f" % (os.path.basename(k), v) for k, v in timeouts.items())
                 if timeouts else "%.0f" % args.timeout, socket.gethostname()))
    print(header, flush=True)
    rows = []
    interrupted = False
    try:
        for gate in gates:
            for i, seed in enumerate(seeds):
                label = (re.sub(r"[^A-Za-z0-9_.-]", "_", os.path.basename(gate))
                         if isinstance(gate, str) else gate_label(gate).replace(",", "_"))
                log_dir = os.path.join(out_dir, "logs", "%s_%s_s%d" % (
                    args.controller, label, seed))
                if seeds.count(seed) > 1:
                    log_dir += "_%d" % seeds[:i].count(seed)
                row = fly_once(args, gate, seed, log_dir, timeouts.get(gate))
                rows.append(row)
                print("  [%s] %s %s seed %2d: %-13s outcome %-12s%s FLY->gate %-6s start %s%s%s"
                      % (args.controller, "course" if isinstance(gate, str) else "gate",
                         row["gate"], seed, row["result"], row["outcome"] or "-",
                         " gates %s" % row["gates_passed"] if row["gates_passed"] != "" else "",
                         row["time_to_gate_s"] or "-", row["start_gate_frame"] or "?",
                         " HOLD (from %s): %s" % (row["hold_from"], row["hold_reason"])
                         if row["hold"] else "",
                         " (%s)" % row["notes"] if row["notes"] else ""), flush=True)
                write_outputs(out_dir, rows, summarise(rows), header)
    except KeyboardInterrupt:
        interrupted = True
        print("interrupted: results so far", flush=True)
    summary = summarise(rows)
    write_outputs(out_dir, rows, summary, header)
    print("\n" + table(summary))
    print("\nresults: %s" % out_dir, flush=True)
    if interrupted:
        return 130
    ok = all(s["passes"] >= math.ceil(args.min_pass * s["flights"] - 1e-9) for s in summary)
    return 0 if ok and rows else 1


if __name__ == "__main__":
    sys.exit(main())
