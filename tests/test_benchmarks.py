"""The benchmark package (``python -m benchmarks``, ``make bench``) at tiny scale: rows run and
register, optional rows skip cleanly, the full row set, and the node-latency pipeline."""
import pytest
from workspace import require

from benchmarks import sim, suite, table


@pytest.fixture
def rows(monkeypatch):
    """An empty registry for the test (the module-level ROWS is left as it was)."""
    monkeypatch.setattr(table, "ROWS", [])
    return table


def test_bench_rows_run_and_register(rows):
    sim.register_rows()
    res = table.run(0.03, only="N=64 stochastic steer") + \
        table.run(0.03, only="single make deterministic") + \
        table.run(0.03, only="course vec N=1024")
    assert [r.unit for r in res] == ["drone-steps/s", "steps/s", "drone-steps/s"]
    assert "random 5-gate courses" in res[2].name
    assert all(r.value > 0 and r.skipped is None for r in res)

    def extra(seconds):
        return "extra row", 1.5, "things/s"

    def missing(seconds):
        raise table.SkipRow("no such thing")

    out = table.run(0.01, rows=[table.Row(extra, "extra"), table.Row(missing, "missing")])
    text = table.format_table(out)
    assert "| extra row | 1.5 | things/s |" in text
    assert "skipped: no such thing" in text
    n = len(table.ROWS)
    table.register(extra, name="registered extra", group="test")
    assert table.ROWS[-1].name == "registered extra" and len(table.ROWS) == n + 1


def test_bench_optional_rows_skip_cleanly(rows):
    """make bench: a missing optional module or an unreachable service is a skipped row."""
    table.register_module_rows("benchmarks.no_such_bench_module", "missing", "x")

    def needs_ros(seconds):
        raise ImportError("No module named 'rosgraph'")

    def offline(seconds):
        raise ConnectionRefusedError("no master")

    table.register(table.guarded(needs_ros), name="needs ros")
    table.register(table.guarded(offline), name="offline")
    table.register(lambda s: ("fine", 1.0, "x/s"), name="fine")
    res = table.run(0.01)
    assert [r.skipped is not None for r in res] == [True, True, True, False]
    assert "no_such_bench_module" in res[0].skipped and "rosgraph" in res[1].skipped
    assert "ConnectionRefusedError" in res[2].skipped
    text = table.format_table(res)
    assert text.count("skipped:") == 3 and "| fine | 1 | x/s |" in text


def test_registered_row_set(rows):
    """The real table: sim, td3, tflite, bridge and node latency rows (time to policy on ask)."""
    suite.register_all()
    names = [r.name for r in table.ROWS]
    for want in ("single raw deterministic steer", "vec N=4096 stochastic steer",
                 "course vec N=1024 stochastic steer", "td3 updates fused",
                 "tflite inference"):
        assert want in names
    assert "td3 updates plain" not in names  # the plain reference is a test oracle (issue 18)
    assert {"td3 updates fused 400-300 batch 128", "td3 updates fused 64-64 batch 128"} <= set(
        names)  # issue 23's smaller-network lever
    assert any(n.startswith("bridge") for n in names)
    assert "bridge 32 drones repeat 5" in names  # issue 22: 32 drones on the per-drone topics
    assert "bridge 32 drones batched repeat 5" in names  # ... and with the batched option
    assert any(n.startswith("node latency") for n in names)
    assert {"e2e latency p50 no stall", "e2e latency p99 stalled viewer",
            "td3 update / matmul floor", "td3 update / matmul floor bf16"} <= set(names)
    assert not any(n.startswith("time to policy") for n in names)
    table.ROWS[:] = []
    suite.register_all(train=True, train_ros=True, seeds=(0, 1))
    names = [r.name for r in table.ROWS]
    assert names.count("time to policy local") == 2 and names.count("time to policy ros") == 2
    assert names.count("time to policy ros batched") == 2  # issue 22: both ROS data paths


def test_bench_pipeline_runs():
    require("geometry_msgs")
    from benchmarks.latency import bench_pipeline

    r = bench_pipeline(n=300, warmup=20)
    assert r["n"] == 300 and 0 < r["p50_ms"] <= r["p99_ms"] <= r["max_ms"]


def test_course_table_rows_columns_and_cells():
    """python -m benchmarks --course: a row per condition (both generators, shipped, held-out,
    gates off their survey, the second plant), a column per controller, the same seeds."""
    from benchmarks import course

    labels = [c[0] for c in course.conditions()]
    for want in ("random 5-gate (wide)", "random 10-gate (v1)", "shipped hairpin",
                 "held-out heldout_loop10", "random 5-gate (wide), gates off survey, surveyed only",
                 "random 5-gate (v1), gates off survey, revealed within 1.5 m",
                 "random 5-gate (wide), second plant", "random 5-gate (v1), second plant",
                 "random 5-gate (wide), both plants randomised (mix)"):
        assert want in labels
    assert [n for n, _ in course.CourseTable(episodes=4, verbose=False).controllers()
            if n in ("racer", "pd (chained)")] == ["racer", "pd (chained)"]
    t = course.CourseTable(episodes=4, verbose=False)
    t.controllers = lambda: [(n, c) for n, c in course.CourseTable.controllers(t) if "pd" in n]
    names, rows = t.measure()
    assert names == ["pd (chained)"] and [r[0] for r in rows] == labels
    by = dict(rows)
    assert by["shipped hairpin"][0]["completion_pct"] == 100.0  # the PD flies the shipped course
    assert by["random 10-gate (wide)"][0]["completion_pct"] < 100.0
    text = course.format_table(names, rows, 4)
    assert text.splitlines()[0].endswith("| pd (chained) |")
    assert "| shipped hairpin | **100.0 %**; no failures; lap x" in text


def test_course_table_bad_arguments_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        suite.main(["--course", "--course-episodes", "0"])
    assert e.value.code == 2
    assert suite.main(["--course", "--course-policy", "/nonexistent/actor.tflite",
                       "--course-episodes", "2"]) == 2
    assert "/nonexistent/actor.tflite: no such file" in capsys.readouterr().err


def test_crash_sites_name_the_gate_hit():
    """crash_sites: a gate crash is put on the target, the gate just passed, the next one or an
    unseen one, by where the drone ended; other outcomes count nowhere."""
    import numpy as np

    from benchmarks import course
    from gate_sim.core.course_file import load_course
    from gate_sim.core.reward import GATE_CRASH, OUT_OF_BOUNDS

    c = load_course("hairpin")
    g = c.gates

    def at(j, side=0.8):  # on gate j's frame, beside its opening
        s = np.zeros(8)
        s[0] = g[j].x - np.sin(g[j].yaw) * side
        s[1] = g[j].y + np.cos(g[j].yaw) * side
        s[2] = g[j].z
        return s

    res = {"outcome": np.array([GATE_CRASH] * 4 + [OUT_OF_BOUNDS]),
           "final_state": np.stack([at(2), at(1), at(3), at(5), at(2)]),
           "gates_passed": np.array([2, 2, 2, 2, 2]), "courses": [c] * 5}
    got = course.crash_sites(res)
    assert got == {"target": 20.0, "passed": 20.0, "next": 20.0, "unseen": 20.0}
    text = course._fmt_cell({"completion_pct": 0.0, "outcomes_pct": {"gate_crash": 80.0,
                             "out_of_bounds": 20.0}, "lap_over_bound": float("nan"),
                             "gates_passed": 2.0, "crash_sites_pct": got})
    assert "gate crash 80.0 (target 20.0, passed 20.0, next 20.0, unseen 20.0)" in text
