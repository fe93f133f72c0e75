"""``make results`` (benchmarks/results.py, issue 24): the file it writes opens with the commit,
date, CPU, flags, cores and load, then each command with its wall time, exit status, what the
README quotes from it and its figures; a failing step is reported with its output, the others
still run, and the exit status is 1. The steps themselves are the repository's commands (their
own tests cover them); here they are replaced by small ones."""
import sys

from benchmarks import results


def test_results_file_and_a_failing_step(tmp_path, monkeypatch):
    table = "print('| benchmark | value |'); print('|---|---:|'); print('| a row | 42 |')"
    steps = [("A table", [sys.executable, "-c", table], results.table_lines, "the row"),
             ("A failure", [sys.executable, "-c", "import sys; print('boom'); sys.exit(3)"],
              results.table_lines, "nothing"),
             ("Figures", [sys.executable, "-c", "print('x')"], lambda text: ["one figure"],
              "the figure")]
    monkeypatch.setattr(results, "steps", lambda quick, work: steps)
    out = tmp_path / "r.md"
    rc = results.main(["--out", str(out), "--work", str(tmp_path)])
    assert rc == 1
    text = out.read_text()
    head = text.split("## 1.")[0]
    for key in ("| commit |", "| date |", "| CPU |", "| CPU flags", "| cores |",
                "| load average", "| whole run |"):
        assert key in head, key
    assert results.machine()["cpu"] in head
    assert "## 1. A table" in text and "| a row | 42 |" in text
    assert "exit status 0. README: the row." in text
    assert "## 2. A failure" in text and "exit status 3" in text and "boom" in text
    assert "## 3. Figures" in text and "- one figure" in text
    assert "`python -c " in text  # the interpreter is written as python


def test_the_named_course_actor_is_shipped():
    import json
    import os

    meta = json.load(open(os.path.join(os.path.dirname(results.COURSE_ACTOR), "actor.json")))
    assert os.path.getsize(results.COURSE_ACTOR) == meta["file_size_bytes"]
    assert meta["input"]["layout"] == "gate+next+passed"


def _run_folder(d, first, evals):
    """A run folder with summary.json (first 95 % at ``first`` s) and progress.csv rows
    ``(wall_s, success %, episodes)``."""
    import json

    d.mkdir()
    (d / "summary.json").write_text(json.dumps({"first_reached_target_s": first, "steps": 10,
                                                "wall_s": 150.0, "best_eval_success_pct": 99.0}))
    rows = ["wall_s,eval_success_pct,eval_episodes"] + ["%s,%s,%s" % r for r in evals]
    (d / "progress.csv").write_text("\n".join(rows) + "\n")
    return str(d)


def test_scratch_figures_count_the_goal_over_the_seeds(tmp_path):
    """Issue 23's goal read off the run folders: 95 % within 90 s, then >= 99 % in every full
    evaluation from 90 s on (a 200-episode screen does not count)."""
    # the solving evaluation's row is logged a little after first_reached_target_s (40.0 s),
    # and it is not "after it"
    ok = _run_folder(tmp_path / "ok", 40.0, [(30, 60.0, 200), (40.01, 96.0, 1000),
                                              (60, 98.0, 1000), (95, 99.5, 1000),
                                              (120, 100.0, 1000)])
    dip = _run_folder(tmp_path / "dip", 50.0, [(50, 95.0, 1000), (100, 98.9, 1000)])
    late = _run_folder(tmp_path / "late", 95.0, [(95, 97.0, 1000), (120, 99.0, 1000)])
    never = _run_folder(tmp_path / "never", None, [(30, 0.0, 200), (60, 1.0, 200)])
    figs = results._train_figures(ok)
    assert "after 40 s" in figs[0]
    assert "lowest full evaluation after it: 98.0 % of 3; from 90 s on: 99.5 % of 2" in figs[1]
    evals = results._full_evals(ok)
    assert evals[0] == (40.01, 96.0) and results._after_first(evals) == [98.0, 99.5, 100.0]
    assert "not reached" in results._train_figures(never)[0]
    summary = results._scratch_summary([ok, dip, late, never])[0]
    assert "all 4 seeds: 2 reached 95 % within 90 s, 1 of them stayed >= 99 %" in summary
