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
