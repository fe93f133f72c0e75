"""The paper-run benchmark (``python -m benchmarks.paper``, benchmarks/paper.py): the table's
numbers against a hand-written progress.csv, a tiny ``paper`` run resumed in the same folder
(rows after the checkpoint dropped), ``--plot-only`` and bad input.

The tiny run: 1 drone, 200 + 100 simulator steps, an evaluation every 100 steps on 4 episodes of
at most 50 steps; each TFLite export of a better actor costs about 2 s.
"""
import contextlib
import csv
import io
import os
import runpy
import sys

import pytest

from benchmarks import paper

TINY = ["--set", "learning_starts=50", "--set", "batch_size=32", "--set", "eval_every_steps=100",
        "--set", "eval_episodes=4", "--set", "sim={max_episode_steps: 50}",
        "--set", "report_episodes=0", "--set", "buffer_size=5000", "--set", "torch_threads=1"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_paper(argv):
    """``paper.main(argv)`` in process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = paper.main(argv)
    return rc, out.getvalue(), err.getvalue()


def read_csv(run_dir):
    with open(os.path.join(str(run_dir), "progress.csv"), newline="") as f:
        return list(csv.DictReader(f))


def write_csv(path, rows):
    with open(str(path), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def row(steps, succ, ret, episodes, wall, sps=100.0):
    return {"wall_s": wall, "steps": steps, "episodes": episodes, "steps_per_s": sps,
            "train_return_mean": ret - 10, "eval_return_mean": ret, "eval_success_pct": succ,
            "eval_episodes": 200}


def table_line(table, quantity):
    line = next(ln for ln in table.splitlines() if ln.startswith("| " + quantity))
    return line.split(" | ")[1]


def test_milestones_by_hand(tmp_path):
    rows = [row(25_000, 0.0, -50.0, 100, 200.0, 120.0), row(50_000, 0.0, 12.5, 230, 400.0),
            row(75_000, 3.0, 80.0, 380, 600.0, 90.0), row(100_000, 96.5, 390.25, 500, 900.0),
            row(125_000, 99.0, 380.0, 640, 1000.0),
            # 125k evaluated again after a resume from the 100k checkpoint: the last row counts
            row(125_000, 98.0, 385.0, 650, 1050.0)]
    write_csv(tmp_path / "progress.csv", rows)
    got = paper.read_progress(str(tmp_path))
    assert [r["steps"] for r in got] == [25_000, 50_000, 75_000, 100_000, 125_000]
    m = paper.milestones(got)
    assert m["first_success_steps"] == 75_000 and m["first_success_pct"] == 3.0
    assert m["target_steps"] == 100_000  # first >= 95 %
    assert (m["best_success_pct"], m["best_success_steps"]) == (98.0, 125_000)
    assert (m["best_return"], m["best_return_steps"]) == (390.25, 100_000)
    assert m["episodes"] == 650 and m["steps"] == 125_000 and m["evaluations"] == 5
    assert m["train_steps_per_s"] == 100.0  # median of 120, 100, 90, 100, 100
    assert m["overall_steps_per_s"] == pytest.approx(125_000 / 1050.0)
    t = paper.format_table(m)
    assert table_line(t, "steps to first success").startswith("75,000 (3.0 %)")
    assert table_line(t, "steps to 95 % success") == "100,000"
    assert table_line(t, "best mean evaluation return") == "390.2 at 100,000 steps"
    assert table_line(t, "episodes so far").startswith("650 in 125,000 steps (192 steps")
    assert "500,000" in t and "1,500,000" in t and "15,000" in t and "400" in t  # the paper's

    # never reached: said so, not a number
    write_csv(tmp_path / "progress.csv", rows[:2])
    t = paper.format_table(paper.milestones(paper.read_progress(str(tmp_path))))
    assert table_line(t, "steps to first success").startswith("not reached")
    assert table_line(t, "steps to 95 % success") == "not reached"

    # truncation to a checkpoint at 50k steps keeps the header and the first two rows
    write_csv(tmp_path / "progress.csv", rows)
    assert paper.truncate_progress(str(tmp_path), 50_000) == 4
    assert [int(r["steps"]) for r in read_csv(tmp_path)] == [25_000, 50_000]
    assert paper.truncate_progress(str(tmp_path), 50_000) == 0


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A fresh 200-step run, then a resume to 300 steps after a row past the checkpoint was
    appended (as a run killed between an evaluation and its checkpoint leaves it)."""
    d = tmp_path_factory.mktemp("paper_run")
    fig = d / "fig.png"
    first = run_paper(["--run-dir", str(d), "--steps", "200", "--figure", str(fig)] + TINY)
    rows_first = read_csv(d)
    with open(str(d / "progress.csv"), "a", newline="") as f:
        ghost = dict(rows_first[-1], steps="250")
        csv.DictWriter(f, fieldnames=list(rows_first[0])).writerow(ghost)
    resumed = run_paper(["--run-dir", str(d), "--steps", "300", "--resume", "--figure", str(fig)]
                        + TINY)
    return d, fig, first, rows_first, resumed


def test_tiny_run_then_resume_continues_the_folder(tiny_run):
    from gate_td3.checkpoints import load_checkpoint

    d, fig, (rc, out, err), rows_first, (rc2, out2, err2) = tiny_run
    assert rc == 0, err
    assert [int(r["steps"]) for r in rows_first] == [100, 200]
    assert "--preset paper --backend local" in out
    assert rc2 == 0, err2
    assert "--resume %s" % d in out2 and "resumed %s at 200 steps" % d in out2
    assert "1 row(s) after the checkpoint (200 steps) dropped" in out2
    rows = read_csv(d)
    assert [int(r["steps"]) for r in rows] == [100, 200, 300]  # the ghost 250 row is gone
    assert rows[:2] == rows_first
    ck = load_checkpoint(str(d))["trainer"]
    assert ck["steps"] == 300 and ck["config"]["eval_every_steps"] == 100
    assert ck["config"]["checkpoint_every_s"] == 0.0 and ck["config"]["actor_lr"] == 1e-5
    assert fig.read_bytes()[:8] == PNG_MAGIC
    # the printed table (also paper_table.md) comes from progress.csv
    table = (d / "paper_table.md").read_text()
    assert table.strip() in out2
    last = rows[-1]
    assert table_line(table, "episodes so far").startswith(
        "%d in 300 steps" % int(float(last["episodes"])))
    assert table_line(table, "evaluations") == "3 (4 episodes each)"
    best = max(rows, key=lambda r: float(r["eval_return_mean"]))
    assert table_line(table, "best mean evaluation return") == "%.1f at %d steps" % (
        float(best["eval_return_mean"]), int(best["steps"]))


def test_resume_at_target_trains_nothing(tiny_run):
    d, fig = tiny_run[0], tiny_run[1]
    before = read_csv(d)
    rc, out, err = run_paper(["--run-dir", str(d), "--steps", "300", "--resume",
                              "--figure", str(fig)])
    assert rc == 0, err
    assert "nothing to train" in out and "gate_td3.train" not in out
    assert read_csv(d) == before


def test_plot_only_writes_png(tiny_run, tmp_path):
    d = tiny_run[0]
    before = read_csv(d)
    png = tmp_path / "sub" / "curve.png"
    rc, out, err = run_paper(["--run-dir", str(d), "--plot-only", "--figure", str(png)])
    assert rc == 0, err
    assert png.read_bytes()[:8] == PNG_MAGIC and "figure: %s" % png in out
    assert read_csv(d) == before  # nothing trained
    # also as ``python -m benchmarks --paper``
    png2 = tmp_path / "curve2.png"
    argv = sys.argv
    sys.argv = ["benchmarks", "--paper", "--run-dir", str(d), "--plot-only", "--figure", str(png2)]
    try:
        with contextlib.redirect_stdout(io.StringIO()), pytest.raises(SystemExit) as e:
            runpy.run_module("benchmarks", run_name="__main__")
    finally:
        sys.argv = argv
    assert e.value.code == 0 and png2.read_bytes()[:8] == PNG_MAGIC


def test_fresh_run_refuses_an_existing_run(tiny_run):
    rc, out, err = run_paper(["--run-dir", str(tiny_run[0]), "--steps", "400"] + TINY)
    assert rc == 2 and "already holds a run" in err and "--resume" in err


def test_bad_input(tmp_path):
    rc, out, err = run_paper(["--run-dir", str(tmp_path / "none"), "--plot-only",
                              "--figure", str(tmp_path / "f.png")])
    assert rc == 2 and "has no progress.csv" in err
    rc, out, err = run_paper(["--run-dir", str(tmp_path / "none"), "--resume"])
    assert rc == 2 and "checkpoint.pt" in err
    # a bad pass-through key: the trainer names it, no traceback, no report
    rc, out, err = run_paper(["--run-dir", str(tmp_path / "bad"), "--steps", "100",
                              "--set", "no_such_key=1"])
    assert rc == 2 and "no_such_key" in err
    for argv, needle in ((["--steps", "0"], "--steps"),
                         (["--resume", "--seed", "3"], "--seed"),
                         (["--plot-only", "--resume"], "--plot-only"),
                         (["--checkpoint-every-s", "-1"], "--checkpoint-every-s")):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as e:
            paper.main(argv)
        assert e.value.code == 2 and needle in err.getvalue()
