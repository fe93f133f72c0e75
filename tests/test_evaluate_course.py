"""The course evaluator (``evaluate --course``, gate_td3.course_rollouts, report's course table and
top view): tiny episode counts of pd and a random 12-input actor on random and shipped courses,
the PD baseline chained beside them, the summary numbers against hand-made episodes, and bad
course input (exit 2 with the message).
"""
import csv
import json

import numpy as np
import pytest
import torch
import yaml

from gate_sim.core.course_file import load_course
from gate_sim.core.course_rules import FINISHED
from gate_sim.core.course_source import parse_course_arg
from gate_sim.core.reward import GATE_CRASH, TIMEOUT
from gate_td3 import evaluate as ev
from gate_td3.course_rollouts import lap_time_vs, run_controller, summarize_course
from gate_td3.networks import Actor
from gate_td3.report import COURSE_METRICS
from gate_td3.torch_policy import load_controller

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def actor12(tmp_path_factory):
    """A random 12-input actor as a trainer-style ``actor.pt`` (action_repeat 5)."""
    run = tmp_path_factory.mktemp("run12")
    torch.manual_seed(0)
    torch.save(Actor(12).state_dict(), run / "actor.pt")
    (run / "config.yaml").write_text(yaml.safe_dump({"train": {"action_repeat": 5}}))
    return str(run / "actor.pt")


def _main(argv, capsys):
    rc = ev.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_course_evaluation_cli(actor12, tmp_path, capsys):
    out_dir = tmp_path / "ev"
    rc, out, err = _main(["--course", "random:3", "--course", "hairpin", "--policy", actor12,
                          "--episodes", "3", "--seed", "5", "--plot-episodes", "2",
                          "--plot-courses", "2", "--out", out_dir], capsys)
    assert rc == 0, err
    labels = [actor12, "pd (chained)"]  # the PD baseline is added
    with open(out_dir / "results.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["course", "metric"] + labels
    names = [name for _, name, _ in COURSE_METRICS]
    assert [r[1] for r in rows[1:]] == names * 2
    assert [r[0] for r in rows[1:]] == ["random:3"] * len(names) + ["hairpin"] * len(names)
    md = (out_dir / "results.md").read_text()
    assert "### course random:3" in md and "### course hairpin" in md and "completion %" in md
    assert "Course evaluation" in out
    assert (out_dir / "trajectories.png").read_bytes()[:8] == PNG_MAGIC
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["courses"] == ["random:3", "hairpin"]
    pols = {p["label"]: p for p in summary["policies"]}
    assert pols[actor12]["inputs"] == 12 and pols["pd (chained)"]["inputs"] == 8
    pd_hairpin = summary["results"]["hairpin"]["pd (chained)"]
    # the chained PD flies the hairpin; against itself its lap-time ratio is 1
    assert pd_hairpin["completion_pct"] == 100.0 and pd_hairpin["lap_time_vs_pd"] == 1.0
    assert pd_hairpin["both_finished"] == 3
    assert pd_hairpin["gates_passed_mean"] == 7.0
    assert 1.0 < pd_hairpin["lap_time_over_bound_mean"] < 5.0
    assert "completion" in err and "x" in err


def test_pd_alone_is_not_doubled(tmp_path, capsys):
    rc, out, err = _main(["--course", "slalom", "--policy", "pd", "--episodes", "2",
                          "--plot-episodes", "0", "--out", tmp_path / "ev"], capsys)
    assert rc == 0, err
    with open(tmp_path / "ev" / "results.csv", newline="") as f:
        assert next(csv.reader(f)) == ["course", "metric", "pd"]
    assert not (tmp_path / "ev" / "trajectories.png").exists()


def test_same_seed_same_courses_and_noise():
    pd = load_controller("pd")
    a = run_controller(pd, 4, "random:5", seed=11, stochastic=True)
    b = run_controller(pd, 4, "random:5", seed=11, stochastic=True)
    c = run_controller(pd, 4, "random:5", seed=12, stochastic=True)
    assert [x.gate_array().tolist() for x in a["courses"]] == \
        [x.gate_array().tolist() for x in b["courses"]]
    np.testing.assert_array_equal(a["steps"], b["steps"])
    assert a["courses"][0].gate_array().tolist() != c["courses"][0].gate_array().tolist()
    # drone i is seeded seed + i: episode 1 of seed 11 is episode 0 of seed 12
    assert a["courses"][1].gate_array().tolist() == c["courses"][0].gate_array().tolist()


def test_summary_numbers_by_hand():
    course = load_course("slalom")
    bound = course.lower_bound_s()
    res = {"outcome": np.array([FINISHED, FINISHED, GATE_CRASH, TIMEOUT], np.int8),
           "steps": np.array([500, 700, 100, 2100]), "ret": np.array([4.0, 2.0, 0.0, -2.0]),
           "gates_passed": np.array([4, 4, 1, 2]), "n_gates": np.array([4, 4, 4, 4]),
           "lower_bound_s": np.full(4, bound)}
    row = summarize_course(res)
    assert row["completion_pct"] == 50.0 == row["success_pct"] == row["finished_pct"]
    assert row["gate_crash_pct"] == 25.0 and row["timeout_pct"] == 25.0
    assert row["gates_passed_mean"] == 2.75 and row["gate_completion_pct"] == 68.75
    assert row["lap_time_mean_s"] == pytest.approx(12.0) == row["time_to_gate_mean_s"]
    assert row["lap_time_over_bound_mean"] == pytest.approx(12.0 / bound)
    assert row["return_mean"] == 1.0 and row["episodes"] == 4
    ref = dict(res, outcome=np.array([FINISHED, GATE_CRASH, FINISHED, FINISHED], np.int8),
               steps=np.array([1000, 10, 10, 10]))
    vs = lap_time_vs(res, ref)  # only episode 0 both finish: 10 s vs 20 s
    assert vs["both_finished"] == 1 and vs["lap_time_vs_ref"] == pytest.approx(0.5)
    none = lap_time_vs(dict(res, outcome=np.full(4, GATE_CRASH, np.int8)), ref)
    assert none["both_finished"] == 0 and np.isnan(none["lap_time_vs_ref"])


def test_8_input_pd_and_12_input_actor_get_their_layouts(actor12):
    a = load_controller(actor12)
    res = run_controller(a, 2, parse_course_arg("slalom"), seed=0, stochastic=False)
    assert a.layout == "gate+next" and len(res["outcome"]) == 2
    assert set(res["outcome"].tolist()) <= {1, 2, 3, 4, 5}


def test_16_input_controller_gets_the_passed_gate_and_needs_a_course():
    """A ``gate+next+passed`` controller is evaluated on a course with the env's 16 values; the
    single gate (8 values, no passed gate) is refused, saying why."""
    from gate_policy.controllers import Controller, load_pd
    from gate_sim.core.course_obs import OBS_LAYOUTS
    from gate_td3.rollouts import PAPER

    pd, seen = load_pd(), []

    def policy(obs):
        seen.append(obs.shape)
        return pd.act_batch(obs[:, :8])

    c = Controller("sixteen", "torch", policy, batched=True, layout="gate+next+passed")
    res = run_controller(c, 2, parse_course_arg("slalom"), seed=0, stochastic=False)
    assert len(res["outcome"]) == 2 and set(seen) == {(2, len(OBS_LAYOUTS[c.layout]))}
    with pytest.raises(ValueError, match="8 values; a 16-input controller"):
        run_controller(c, 2, PAPER, seed=0, stochastic=False)


@pytest.mark.parametrize("course, words", [
    ("nope", ["bad --course nope", "nope"]),
    ("random:x", ["random:N"]),
    ("BADFILE", ["gates[0]"]),
])
def test_bad_course_exits_2(tmp_path, capsys, course, words):
    if course == "BADFILE":
        bad = tmp_path / "bad.yaml"
        bad.write_text("name: bad\nflight_volume: {x: [-8, 8], y: [-6, 6], z: [0, 3.5]}\n"
                       "floor_z: 0.0\nstart: [0, 0, 1, 0]\ngates:\n  - [20.0, 0.0, 1.5, 0.0]\n")
        course = str(bad)
    rc, out, err = _main(["--course", course, "--policy", "pd", "--episodes", "2",
                          "--out", tmp_path / "ev"], capsys)
    assert rc == 2, (out, err)
    assert "evaluate: error" in err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "ev").exists()


def test_16_input_actor_pt_on_a_course_and_refused_on_the_single_gate(tmp_path, capsys):
    """A 16-input ``actor.pt`` (read off l1.weight) is evaluated on a course; without --course
    (the single gate) evaluate exits 2 saying it needs a course, before the output folder."""
    torch.manual_seed(0)
    torch.save(Actor(16).state_dict(), tmp_path / "actor.pt")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"train": {"action_repeat": 5}}))
    pt = tmp_path / "actor.pt"
    rc, out, err = _main(["--course", "slalom", "--policy", pt, "--episodes", "2",
                          "--out", tmp_path / "ev16"], capsys)
    assert rc == 0, err
    rc, out, err = _main(["--policy", pt, "--episodes", "2", "--out", tmp_path / "ev"], capsys)
    assert rc == 2 and "takes 16 inputs (gate+next+passed)" in err and "--course" in err, err
    assert not (tmp_path / "ev").exists()


def test_course_with_sweeps_is_refused(tmp_path, capsys):
    rc, _, err = _main(["--course", "slalom", "--sweeps", "--policy", "pd", "--episodes", "2",
                        "--out", tmp_path / "ev"], capsys)
    assert rc == 2 and "--sweeps" in err


def test_benchmark_finds_the_latest_course_run(tmp_path):
    import os

    from benchmarks.course import latest_course_run

    assert latest_course_run(str(tmp_path)) is None
    for i, (name, course) in enumerate((("a", "random:5"), ("b", ""), ("c", "slalom"))):
        d = tmp_path / name
        d.mkdir()
        (d / "config.yaml").write_text(yaml.safe_dump({"train": {"course": course}}))
        (d / "actor.tflite").write_bytes(b"x")
        os.utime(d / "actor.tflite", (1000 + i, 1000 + i))
    (tmp_path / "d").mkdir()  # a course run without an export
    (tmp_path / "d" / "config.yaml").write_text(yaml.safe_dump({"train": {"course": "hairpin"}}))
    assert latest_course_run(str(tmp_path)) == str(tmp_path / "c" / "actor.tflite")
    os.utime(tmp_path / "a" / "actor.tflite", (2000, 2000))
    assert latest_course_run(str(tmp_path)) == str(tmp_path / "a" / "actor.tflite")
