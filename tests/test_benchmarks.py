"""The benchmark package (``python -m benchmarks``, ``make bench``) at tiny scale: rows run and
register, optional rows skip cleanly, the full row set, and the node-latency pipeline."""
import pytest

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
    assert any(n.startswith("bridge") for n in names)
    assert "bridge 32 drones repeat 5" in names  # issue 22: 32 drones on the per-drone topics
    assert "bridge 32 drones batched repeat 5" in names  # ... and with the batched option
    assert any(n.startswith("node latency") for n in names)
    assert not any(n.startswith("time to policy") for n in names)
    table.ROWS[:] = []
    suite.register_all(train=True, train_ros=True, seeds=(0, 1))
    names = [r.name for r in table.ROWS]
    assert names.count("time to policy local") == 2 and names.count("time to policy ros") == 2


def test_bench_pipeline_runs():
    pytest.importorskip("geometry_msgs")
    from benchmarks.latency import bench_pipeline

    r = bench_pipeline(n=300, warmup=20)
    assert r["n"] == 300 and 0 < r["p50_ms"] <= r["p99_ms"] <= r["max_ms"]
