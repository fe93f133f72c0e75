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
