"""gate_policy.sim_flights (``rosrun gate_bringup sim_flights``): argument parsing, the per-flight
verdict from a listener record and the summary, without launching a flight."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gate_policy import sim_flights

ROOT = Path(__file__).resolve().parents[1]


def _record(states, outcome="success", steps=150):
    t0 = 100.0
    return {"t0": t0, "timed_out": False, "interrupted": False,
            "states": [(t0 + i, s) for i, s in enumerate(states)],
            "outcome": None if outcome is None else (t0 + 5.5, outcome, steps, 300.0, [0.0] * 8),
            "cmd_t": [t0 + 3.0 + 0.02 * i for i in range(100)],
            "log": [(t0, "/gate_sim", 2, "start: gate frame [-3.0, 0.4, 0.1, 0.2]")]}


def test_parse_gates():
    assert sim_flights.parse_gates("0,0,0,0; 2,-1.5,1.2,2.3;") == [(0, 0, 0, 0),
                                                                   (2, -1.5, 1.2, 2.3)]
    for bad in ("", "1,2,3", "0,0,0,nan"):
        with pytest.raises(ValueError):
            sim_flights.parse_gates(bad)
    assert sim_flights.gate_label((2.0, -1.5, 1.2, 2.3)) == "2,-1.5,1.2,2.3"


def test_judge_pass_hold_and_crash():
    ok = sim_flights.judge(_record(["WAIT_POSE", "STREAM_ZERO", "WAIT_OFFBOARD", "FLY", "PASSED",
                                    "STOP"]), None, [])
    assert ok["result"] == "pass" and ok["time_to_gate_s"] == 2.5 and ok["sim_time_s"] == 3.0
    assert ok["start_gate_frame"] == "[-3.0, 0.4, 0.1, 0.2]"
    assert ok["setpoint_hz"] == pytest.approx(50.0)
    held = sim_flights.judge(_record(["WAIT_POSE", "FLY", "HOLD"], outcome=None), None, [])
    assert held["result"] == "hold" and held["hold_from"] == "FLY"
    crash = sim_flights.judge(_record(["WAIT_POSE", "FLY", "STOP"], outcome="gate_crash"), None,
                              [])
    assert crash["result"] == "gate_crash"
    rows = [dict(ok, controller="pd", gate="0,0,0,0", seed=0),
            dict(crash, controller="pd", gate="0,0,0,0", seed=1)]
    (summary,) = sim_flights.summarise(rows)
    assert summary["passes"] == 1 and summary["flights"] == 2
    assert summary["failures"] == "gate_crash: seeds 1"
    assert "| pd | 0,0,0,0 | 1 / 2 |" in sim_flights.table([summary])


def test_entry_point_help():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    script = ROOT / "src" / "gate_bringup" / "scripts" / "sim_flights"
    assert os.access(script, os.X_OK)
    for cmd in ([sys.executable, str(script), "--help"],
                [sys.executable, "-m", "gate_policy.sim_flights", "--help"]):
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, timeout=60)
        assert proc.returncode == 0, proc.stdout
        assert "closed-loop pass rate" in proc.stdout and "--min-pass" in proc.stdout


def test_course_flights_pass_on_finished_and_count_gates():
    """--course: the flight passes on the simulator's ``finished`` (not ``success``); the gates
    passed come from the outcome message and ~gate_index; the launch gets course:=."""
    seq = ["WAIT_POSE", "STREAM_ZERO", "WAIT_OFFBOARD", "FLY", "PASSED", "STOP"]
    rec = _record(seq, outcome="finished", steps=1200)
    rec["outcome"] = rec["outcome"] + (7,)
    rec["gate_index"] = [(100.0, 0), (103.0, 1), (104.0, 7)]
    rec["log"] = [(100.0, "/gate_sim", 2, "gate_sim realtime: body drone, course hairpin, start "
                   "(-6.5, -3.0, 1.0) m yaw 0.0 rad (world [-6.5, -3.0, 1.0, 0.0]), floor")]
    ok = sim_flights.judge(rec, None, [], course=True)
    assert ok["start_gate_frame"] == "[-6.5, -3.0, 1.0, 0.0]"
    assert ok["result"] == "pass" and ok["gates_passed"] == 7 and ok["gate_index"] == 7
    assert ok["time_to_gate_s"] == 2.5  # FLY -> finished (the lap)
    # a course flight is not passed on a single gate's "success" ...
    assert sim_flights.judge(_record(seq), None, [], course=True)["result"] == "success"
    # ... nor a single-gate flight on "finished"
    assert sim_flights.judge(_record(seq, outcome="finished"), None, [])["result"] == "finished"
    crash = _record(["WAIT_POSE", "FLY", "HOLD"], outcome="gate_crash")
    crash["outcome"] = crash["outcome"] + (2,)
    crash = sim_flights.judge(crash, None, [], course=True)
    assert crash["result"] == "hold" and crash["gates_passed"] == 2
    rows = [dict(ok, controller="pd", gate="hairpin", seed=0),
            dict(crash, controller="pd", gate="hairpin", seed=1)]
    (summary,) = sim_flights.summarise(rows)
    assert summary["passes"] == 1 and summary["outcome_success"] == 1
    assert summary["mean_gates_passed"] == 4.5
    assert "| pd | hairpin | 1 / 2 | 1 | 4.5 |" in sim_flights.table([summary])

    class Args(object):
        controller, policy, stochastic = "pd", "/x/actor.tflite", True

    cmd = sim_flights.flight_command(Args, "hairpin", 3)
    assert "course:=hairpin" in cmd and "seed:=3" in cmd
    assert not any(c.startswith("gate_x:=") for c in cmd)
    cmd = sim_flights.flight_command(Args, (1.0, 2.0, 0.5, 0.1), 0)
    assert "gate_x:=1.0" in cmd and not any(c.startswith("course:=") for c in cmd)
    Args.launch_arg = ["gate_offsets:=true"]
    cmd = sim_flights.flight_command(Args, "hairpin", 3)
    assert cmd[-2:] == ["gate_offsets:=true", "output:=log"]


@pytest.mark.parametrize("bad", ["gate_offsets", "seed:=3", ":=1"])
def test_bad_launch_arg_exits_2(tmp_path, bad):
    with pytest.raises(SystemExit) as e:
        sim_flights.main(["--controller", "pd", "--course", "hairpin", "--out", str(tmp_path),
                          "--launch-arg", bad])
    assert e.value.code == 2


def test_bad_course_argument_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\n")
    for arg in ("nope", str(bad)):
        with pytest.raises(SystemExit) as e:
            sim_flights.main(["--controller", "pd", "--course", arg, "--out", str(tmp_path)])
        assert e.value.code == 2
