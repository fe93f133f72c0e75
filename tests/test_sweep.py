"""``gate_td3.sweep``: a tiny Ray Tune sweep on a local Ray instance (ok, failed and killed
trials, sweep.csv / sweep.md / sweep_curves.png, resume), and argument errors (docs/sweep.md)."""
import contextlib
import csv
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gate_td3 import sweep
from gate_td3.config import TrainConfig

REPO = Path(__file__).resolve().parents[1]

# Tiny trainings: 4 drones, 100-period episodes, 10-episode evaluations every second, a
# checkpoint at each evaluation; each trial trains for 0.1 min (--minutes).
TINY = ["--set", "num_envs=4", "--set", "demo_decisions=50", "--set", "learning_starts=50",
        "--set", "batch_size=32", "--set", "eval_episodes=10", "--set", "eval_screen_episodes=0",
        "--set", "eval_every_s=1", "--set", "checkpoint_every_s=0",
        "--set", "sim={max_episode_steps: 100}", "--set", "torch_threads=1"]
if "report_episodes" in TrainConfig.__dataclass_fields__:  # the exported actor's fresh report
    TINY += ["--set", "report_episodes=10"]
#: the paper preset's trials fail inside the trainer: the replay buffer cannot be allocated
FAIL = ["--set", "paper:buffer_size=1000000000000000"]


def subprocess_env():
    env = dict(os.environ)
    srcs = [str(p) for p in sorted((REPO / "src").glob("*/src"))]
    env["PYTHONPATH"] = os.pathsep.join([p for p in [env.get("PYTHONPATH", "")] if p] + srcs)
    return env


def run_sweep(argv, timeout=600):
    p = subprocess.run([sys.executable, "-m", "gate_td3.sweep"] + argv, capture_output=True,
                       text=True, env=subprocess_env(), timeout=timeout)
    return p.returncode, p.stdout + p.stderr


def trainer_pids(run_dir):
    """Trainer processes (the sweep's children) writing into ``run_dir``."""
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open("/proc/%s/cmdline" % d, "rb") as f:
                args = f.read().split(b"\0")
        except OSError:
            continue
        if b"gate_td3.train" in b" ".join(args) and str(run_dir).encode() in args:
            pids.append(int(d))
    return pids


def kill_at_checkpoint(run_dir, done, timeout_s=300.0):
    """SIGKILL the trainer of ``run_dir`` once it has written its first checkpoint."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not done.is_set():
        if (Path(run_dir) / "checkpoint.pt").exists():
            pids = trainer_pids(run_dir)
            for pid in pids:
                os.kill(pid, signal.SIGKILL)
            if pids:
                return
        time.sleep(0.05)


def read_csv(path):
    with open(path, newline="") as f:
        return {(r["preset"], int(r["seed"])): r for r in csv.DictReader(f)}


def headers(run_dir):
    """The trainer invocations logged in a run folder's train.log."""
    return [ln for ln in (Path(run_dir) / "train.log").read_text().splitlines()
            if ln.startswith("# ") and " train " in ln]


def test_tiny_sweep_reports_failed_and_killed_trials_and_resumes(tmp_path):
    out = tmp_path / "sw"
    argv = ["--presets", "default,paper", "--seeds", "0-1", "--minutes", "0.1",
            "--out", str(out)] + TINY + FAIL
    killed_dir = out / "runs" / "default-seed1"
    done = threading.Event()
    killer = threading.Thread(target=kill_at_checkpoint, args=(killed_dir, done), daemon=True)
    killer.start()
    try:
        rc, log = run_sweep(argv)
    finally:
        done.set()
        killer.join()
    assert rc == 1, log  # some trial not ok
    rows = read_csv(out / "sweep.csv")
    assert set(rows) == {("default", 0), ("default", 1), ("paper", 0), ("paper", 1)}
    ok = rows[("default", 0)]
    assert ok["status"] == "ok" and ok["error"] == "", ok
    # the row is the run folder's own record: best / final of its evaluations, its steps
    with open(out / "runs" / "default-seed0" / "progress.csv", newline="") as f:
        progress = list(csv.DictReader(f))
    succ = [float(r["eval_success_pct"]) for r in progress]
    assert float(ok["best_success_pct"]) == max(succ), (ok, succ)
    assert float(ok["final_success_pct"]) == succ[-1], (ok, succ)
    run_summary = json.loads((out / "runs" / "default-seed0" / "summary.json").read_text())
    assert int(ok["steps"]) == run_summary["steps"] > 0
    assert 0.0 < float(ok["wall_s"]) < 60.0
    assert Path(ok["run_dir"]) == out / "runs" / "default-seed0"
    for name in ("config.yaml", "progress.csv", "summary.json", "actor.pt", "checkpoint.pt"):
        assert (out / "runs" / "default-seed0" / name).is_file(), name
    for s in (0, 1):
        bad = rows[("paper", s)]
        assert bad["status"] == "failed" and "Unable to allocate" in bad["error"], bad
    k = rows[("default", 1)]
    assert k["status"] == "killed" and "SIGKILL" in k["error"], k
    md = (out / "sweep.md").read_text()
    assert "| default | 1/2 |" in md and "| paper | 0/2 |" in md, md
    assert "default-seed1: **killed**" in md and "paper-seed0: **failed**" in md, md
    png = (out / "sweep_curves.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert len(headers(killed_dir)) == 1
    mtime_ok = (out / "runs" / "default-seed0" / "train.log").stat().st_mtime

    # resume: the killed trial continues from its checkpoint, finished trials are not run again
    rc, log = run_sweep(["--resume", "--out", str(out)])
    assert rc == 1, log  # the failed trials stay failed
    rows = read_csv(out / "sweep.csv")
    assert rows[("default", 1)]["status"] == "ok", rows[("default", 1)]
    assert rows[("paper", 0)]["status"] == "failed"
    h = headers(killed_dir)
    assert len(h) == 2 and "--resume" in h[1], h
    assert (out / "runs" / "default-seed0" / "train.log").stat().st_mtime == mtime_ok
    assert len(headers(out / "runs" / "paper-seed0")) == 1
    trial = json.loads((killed_dir / sweep.TRIAL_JSON).read_text())
    assert trial["status"] == "ok" and trial["steps"] > 0
    assert "| default | 2/2 |" in (out / "sweep.md").read_text()

    # the same command on the same folder with other seeds is refused
    rc, log = run_sweep(argv[:3] + ["0-2"] + argv[4:])
    assert rc == 2 and "holds a different sweep" in log and "seeds" in log, log


def run_main(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = sweep.main(argv)
    return rc, out.getvalue() + err.getvalue()


@pytest.mark.parametrize("argv, words", [
    (["--seeds", "3-1"], ["3-1", "empty"]),
    (["--seeds", "a"], ["--seeds", "'a'"]),
    (["--seeds", "1,1"], ["twice"]),
    (["--presets", "default,no_such_preset"], ["no_such_preset", "known: ", "default", "paper"]),
    (["--set", "no_such_key=1"], ["no_such_key"]),
    (["--set", "gamma=0"], ["gamma"]),
    (["--set", "sim={max_episode_steps:100}"], ["max_episode_steps:100"]),  # YAML needs ": "
    (["--set", "robust:num_envs=2"], ["robust", "not in --presets"]),
    (["--minutes", "-1"], ["--minutes"]),
    (["--resume"], ["--resume needs --out"]),
])
def test_bad_arguments_exit_2_before_any_trial(tmp_path, argv, words):
    out = tmp_path / "sw"
    rc, msg = run_main(argv + (["--out", str(out)] if "--resume" not in argv else []))
    assert rc == 2, msg
    for w in words:
        assert w in msg, (w, msg)
    assert not (out / "ray").exists()


def test_resume_needs_an_existing_sweep(tmp_path):
    rc, msg = run_main(["--resume", "--out", str(tmp_path / "none")])
    assert rc == 2 and "has no sweep.json" in msg, msg


def test_parse_seeds():
    assert sweep.parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert sweep.parse_seeds("2") == [2]
    assert sweep.parse_seeds("1-2,7") == [1, 2, 7]


def test_collect_run_time_to_95_uses_full_evaluations_only(tmp_path):
    (tmp_path / "config.yaml").write_text("train: {eval_episodes: 1000, target_success: 0.95}\n")
    rows = [(10, 96.0, 200), (20, 95.5, 1000), (30, 99.0, 1000), (40, 94.0, 1000)]
    with open(tmp_path / "progress.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["wall_s", "steps", "eval_success_pct", "eval_episodes",
                    "eval_time_to_gate_mean_s"])
        for t, s, n in rows:
            w.writerow([t, t * 100, s, n, 3.5])
    r = sweep.collect_run(str(tmp_path))
    assert r["time_to_95_s"] == 20  # the 200-episode screen at 10 s does not count
    assert r["best_success_pct"] == 99.0 and r["final_success_pct"] == 94.0
    assert r["min_full_success_after_95_pct"] == 94.0
    assert r["steps"] == 4000 and r["final_time_to_gate_s"] == 3.5


def test_preset_stats_mean_sd_over_seeds_that_reached():
    rows = [{"status": "ok", "time_to_95_s": 10.0, "best_success_pct": 100.0,
             "final_success_pct": 98.0, "final_time_to_gate_s": 3.0},
            {"status": "ok", "time_to_95_s": 20.0, "best_success_pct": 99.0,
             "final_success_pct": 96.0, "final_time_to_gate_s": 4.0},
            {"status": "failed", "time_to_95_s": float("nan"), "best_success_pct": 50.0,
             "final_success_pct": 50.0, "final_time_to_gate_s": float("nan")}]
    st = sweep.preset_stats(rows)
    assert st["reached"] == 2 and st["ok"] == 2 and st["trials"] == 3
    assert st["t95_mean"] == 15.0 and abs(st["t95_sd"] - 7.0711) < 1e-3
    assert st["final"] == (float((98 + 96 + 50) / 3), 50.0)
    assert st["ttg_mean"] == 3.5


def test_hard_time_limit_stops_the_trainer(tmp_path, monkeypatch):
    """Past ``--trial-timeout`` the trainer gets SIGINT (then SIGKILL) and the limit is reported."""
    monkeypatch.setenv("PYTHONPATH", subprocess_env()["PYTHONPATH"])
    log = tmp_path / "train.log"
    t0 = time.monotonic()
    rc, timed_out = sweep._run_child(["--preset", "default", "--run-dir", str(tmp_path / "r")],
                                     str(log), 0.5)
    assert timed_out and rc != 0
    assert time.monotonic() - t0 < sweep.KILL_GRACE_S + 30.0
    assert "train --preset default" in log.read_text()
