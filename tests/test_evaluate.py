"""The evaluator CLI (gate_td3.evaluate, ``rosrun gate_td3 evaluate``), its policy loader
(gate_td3.controllers) and the PD baseline.

Small runs (a few episodes) of the CLI on ``pd``, an exported random actor (.tflite) and the same
actor as a trainer-style ``actor.pt``; the sweeps at tiny scale; bad inputs exit 2 with a
message; and one behaviour test: the PD baseline passes the gate in every one of 200 stochastic
episodes from random starts.
"""
import csv
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from gate_policy.pd import PDController, PDGains
from gate_sim.core.reward import SUCCESS
from gate_td3 import evaluate as ev
from gate_td3.networks import Actor
from gate_td3.report import METRICS
from gate_td3.rollouts import SWEEPS, build_sweeps, run_episodes, summarize
from gate_td3.torch_policy import load_controller

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
METRIC_NAMES = [name for _, name, _ in METRICS]


@pytest.fixture(scope="module")
def actors(tmp_path_factory):
    """One random actor as ``tfl/actor.tflite`` (+ json, action_repeat 5) and as
    ``run/actor.pt`` beside a trainer-style ``config.yaml`` (action_repeat 5)."""
    from gate_td3.export import export_actor

    root = tmp_path_factory.mktemp("actors")
    torch.manual_seed(0)
    actor = Actor()
    tfl = root / "tfl" / "actor.tflite"
    export_actor(actor, tfl, {"action_repeat": 5, "source": "test_evaluate"}, n_check=50)
    run = root / "run"
    run.mkdir()
    torch.save(actor.state_dict(), run / "actor.pt")
    (run / "config.yaml").write_text(yaml.safe_dump({"train": {"action_repeat": 5}}))
    return {"tflite": str(tfl), "pt": str(run / "actor.pt"), "root": root}


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def _main(argv, capsys):
    rc = ev.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# -- the CLI on the three kinds of policy -------------------------------------------------------


def test_cli_pd_tflite_and_pt(actors, tmp_path, capsys):
    out_dir = tmp_path / "eval"
    rc, out, err = _main(["--policy", "pd", "--policy", actors["tflite"], actors["pt"],
                          "--episodes", 6, "--seed", 5, "--out", out_dir, "--plot-episodes", 4],
                         capsys)
    assert rc == 0, err
    labels = ["pd", actors["tflite"], actors["pt"]]
    rows = _read_csv(out_dir / "results.csv")
    assert rows[0] == ["metric"] + labels
    assert [r[0] for r in rows[1:]] == METRIC_NAMES
    table = {r[0]: r[1:] for r in rows[1:]}
    for name in ("success %", "gate crash %", "ground crash %", "out of bounds %", "timeout %"):
        assert all(0.0 <= float(v) <= 100.0 for v in table[name])
    shares = np.array([[float(v) for v in table[n]] for n in METRIC_NAMES[:5]])
    np.testing.assert_allclose(shares.sum(axis=0), 100.0)  # every episode has one outcome
    assert table["episodes"] == ["6", "6", "6"]
    assert float(table["success %"][0]) == 100.0  # the PD baseline
    # the same actor through TFLite and torch: the same outcomes and (almost) the same return
    assert [table[n][1] for n in METRIC_NAMES[:5]] == [table[n][2] for n in METRIC_NAMES[:5]]
    assert float(table["return, mean"][1]) == pytest.approx(float(table["return, mean"][2]),
                                                            rel=1e-3)

    md = (out_dir / "results.md").read_text()
    assert md.splitlines()[0] == "| metric | " + " | ".join(labels) + " |"
    assert len(md.strip().splitlines()) == 2 + len(METRIC_NAMES)
    assert "| success % | 100.0 |" in md
    assert md in out + "\n"  # the table is printed too
    png = (out_dir / "trajectories.png").read_bytes()
    assert png[:8] == PNG_MAGIC and len(png) > 20_000
    summary = json.loads((out_dir / "summary.json").read_text())
    assert [p["action_repeat"] for p in summary["policies"]] == [1, 5, 5]
    assert [p["kind"] for p in summary["policies"]] == ["pd", "tflite", "torch"]
    assert not (out_dir / "sweeps.csv").exists()


def test_action_repeat_sources(actors, tmp_path):
    torch.manual_seed(1)
    bare = tmp_path / "bare" / "actor.pt"
    bare.parent.mkdir()
    torch.save(Actor().state_dict(), bare)
    with pytest.warns(UserWarning, match="action_repeat 1"):
        assert load_controller(str(bare)).action_repeat == 1  # nothing beside it
    (bare.parent / "actor.json").write_text(json.dumps({"training_config": {"action_repeat": 3}}))
    assert load_controller(str(bare)).action_repeat == 3  # actor.json
    (bare.parent / "config.yaml").write_text(yaml.safe_dump({"train": {"action_repeat": 4}}))
    assert load_controller(str(bare)).action_repeat == 4  # config.yaml first
    assert load_controller(actors["tflite"]).action_repeat == 5
    assert load_controller("pd").action_repeat == 1
    torch_ctl = load_controller(str(bare))
    assert (torch_ctl.kind, torch_ctl.batched, torch_ctl.label) == ("torch", True, str(bare))


def test_sweeps_tiny(tmp_path, capsys):
    out_dir = tmp_path / "sw"
    gains = tmp_path / "gains.yaml"
    gains.write_text("kp_yaw: 1.5\n")
    rc, out, err = _main(["--policy", "pd", "--policy", "pd", "--pd-gains", gains,
                          "--episodes", 3, "--sweeps", "--sweep-episodes", 4,
                          "--plot-episodes", 0, "--out", out_dir], capsys)
    assert rc == 0, err
    assert not (out_dir / "trajectories.png").exists()
    with open(out_dir / "sweeps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    n_settings = sum(len(s) for _, s in SWEEPS.values())
    assert n_settings == 5 + 6 + 4
    assert len(rows) == 2 * n_settings
    assert {r["policy"] for r in rows} == {"pd", "pd #2"}
    got = {(r["sweep"], float(r["value"])) for r in rows}
    want = {("tau_scale", k) for k in (0.5, 0.75, 1.0, 1.5, 2.0)} \
        | {("latency_ms", ms) for ms in (0, 20, 40, 60, 80, 100)} \
        | {("noise_scale", k) for k in (0.0, 1.0, 2.0, 3.0)}
    assert got == want
    # each point is the controller flown at that setting: the same figures as evaluating PD
    # (with the gains file) on those 4 seeds with the setting's overrides
    from gate_td3.rollouts import evaluate_controller

    pd_ctl = load_controller("pd", pd_gains=str(gains))
    settings = {(sweep, float(x)): o for sweep, (_, ss) in SWEEPS.items() for _, x, o in ss}
    want_rows = {}
    for (sweep, x), overrides in settings.items():
        ref = evaluate_controller(pd_ctl, 4, 10_000, True, dict(overrides))
        want_rows[(sweep, x)] = [ref[k] for k in ("success_pct", "gate_crash_pct",
                                                  "ground_crash_pct", "out_of_bounds_pct",
                                                  "timeout_pct", "time_to_gate_mean_s")]
    for r in rows:
        assert r["episodes"] == "4"
        got_row = [float(r[k]) for k in ("success_pct", "gate_crash_pct", "ground_crash_pct",
                                         "out_of_bounds_pct", "timeout_pct",
                                         "time_to_gate_mean_s")]
        np.testing.assert_allclose(got_row, want_rows[(r["sweep"], float(r["value"]))],
                                   rtol=1e-6, err_msg=str(r))
    # and the settings matter: a 100 ms command latency or 2x time constants fly other episodes
    assert want_rows[("latency_ms", 100.0)] != want_rows[("latency_ms", 0.0)]
    assert want_rows[("tau_scale", 2.0)] != want_rows[("tau_scale", 1.0)]
    md = (out_dir / "sweeps.md").read_text()
    for sweep in SWEEPS:
        assert "### %s" % sweep in md
    assert "| 60 ms |" in md and "Robustness sweeps" in out
    assert (out_dir / "sweeps.png").read_bytes()[:8] == PNG_MAGIC
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["policies"][0]["gains"]["kp_yaw"] == 1.5
    # the latency setting is the number of 20 ms periods, min = max
    lat = dict((x, o) for _, x, o in SWEEPS["latency_ms"][1])
    assert lat[60] == {"latency_steps_min": 3, "latency_steps_max": 3}
    custom = build_sweeps({"latency_ms": (0, 200), "tau_scale": (4.0,)})
    assert [x for _, x, _ in custom["latency_ms"][1]] == [0, 200]
    assert custom["latency_ms"][1][1][2]["latency_steps_max"] == 10
    assert custom["tau_scale"][1] == [("x4", 4.0, {"tau_scale": 4.0})]
    assert len(custom["noise_scale"][1]) == 4  # the default settings


# -- bad inputs ---------------------------------------------------------------------------------


def _expect_error(argv, capsys, *words):
    rc, out, err = _main(argv, capsys)
    assert rc == 2, (out, err)
    for w in words:
        assert w in err, err
    return err


def test_missing_file(tmp_path, capsys):
    out_dir = tmp_path / "never"
    for name in ("nope.tflite", "nope.pt"):
        _expect_error(["--policy", "pd", "--policy", tmp_path / name, "--out", out_dir], capsys,
                      "evaluate: error:", "not found", name)
    assert not out_dir.exists()  # nothing is written before every policy has loaded


def test_garbage_tflite(tmp_path, capsys):
    bad = tmp_path / "actor.tflite"
    bad.write_bytes(os.urandom(2000))
    _expect_error(["--policy", bad], capsys, "metadata file not found")
    meta = {"sha256": hashlib.sha256(bad.read_bytes()).hexdigest(),
            "input": {"shape": [1, 8], "dtype": "float32"},
            "output": {"shape": [1, 4], "dtype": "float32"}, "action_scale": [2, 2, 1, 1.5]}
    (tmp_path / "actor.json").write_text(json.dumps(meta))
    _expect_error(["--policy", bad], capsys, "corrupt")


def test_garbage_pt(tmp_path, capsys):
    bad = tmp_path / "actor.pt"
    bad.write_bytes(b"not a torch file" * 10)
    _expect_error(["--policy", bad], capsys, "not a readable torch file")
    torch.save({"l1.weight": torch.zeros(3, 3)}, bad)
    _expect_error(["--policy", bad], capsys, "not an 8-400-300-4 Actor state_dict")


def test_unknown_spec_and_bad_arguments(tmp_path, capsys):
    _expect_error(["--policy", "ppo"], capsys, "unknown policy 'ppo'")
    _expect_error(["--policy", tmp_path / "actor.onnx"], capsys, "unknown policy")
    gains = tmp_path / "g.yaml"
    gains.write_text("kp_q: 1.0\n")
    _expect_error(["--policy", "pd", "--pd-gains", gains], capsys, "unknown PD gain(s): kp_q")
    _expect_error(["--policy", "pd", "--sim", "tau_scale=-1"], capsys, "tau_scale")
    _expect_error(["--policy", "pd", "--episodes", "0"], capsys, "--episodes")
    _expect_error(["--policy", "pd", "--sweeps", "--sweep-latency-ms", "0,30"], capsys,
                  "multiple of 20 ms")
    _expect_error(["--policy", "pd", "--sweeps", "--sweep-tau", "0,1"], capsys, "tau_scale")
    rc, _, err = _main([], capsys)  # argparse: --policy is required
    assert rc == 2 and "--policy" in err


def test_node_executable_exit_status(tmp_path):
    """``rosrun gate_td3 evaluate`` is nodes/evaluate: a bad path exits 2 with the reason."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(REPO / s) for s in ("src/gate_sim/src", "src/gate_td3/src", "src/gate_policy/src")]
        + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    proc = subprocess.run([sys.executable, str(REPO / "src/gate_td3/nodes/evaluate"), "--policy",
                           str(tmp_path / "missing.tflite")], env=env, timeout=120,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.returncode == 2, proc.stderr
    assert "evaluate: error: policy file not found" in proc.stderr
    assert "Traceback" not in proc.stderr


# -- the PD baseline ----------------------------------------------------------------------------


def test_pd_gains_yaml_holds_the_defaults():
    path = REPO / "src/gate_policy/config/pd_gains.yaml"
    assert PDGains.from_yaml(str(path)) == PDGains()
    assert set(yaml.safe_load(path.read_text())["pd_gains"]) == set(PDGains().to_dict())


def test_pd_gains_from_yaml(tmp_path):
    p = tmp_path / "g.yaml"
    p.write_text("kp_x: 0.5\nkd_y: 0.3\n")  # a bare mapping; the rest keeps the defaults
    g = PDGains.from_yaml(str(p))
    assert (g.kp_x, g.kd_y, g.kp_yaw) == (0.5, 0.3, PDGains().kp_yaw)
    p.write_text("pd_gains: {kp_x: -1}\n")
    with pytest.raises(ValueError, match="kp_x"):
        PDGains.from_yaml(str(p))
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="mapping"):
        PDGains.from_yaml(str(p))


def test_pd_flies_every_stochastic_episode():
    """Behaviour: 200 stochastic episodes from random starts over the whole start region."""
    res = run_episodes(PDController(), 200, seed=777, stochastic=True)
    assert np.all(res["outcome"] == SUCCESS), np.bincount(res["outcome"], minlength=6)
    row = summarize(res)
    assert row["time_to_gate_mean_s"] < 6.0
    assert row["centre_offset_mean_m"] < 0.2 and row["abs_yaw_at_gate_mean_rad"] < 0.1


def test_robust_preset_randomises_tau_latency_and_noise():
    from gate_sim.core import spec
    from gate_sim.core.sim_config import SimConfig
    from gate_td3.config import make_config

    cfg = make_config("robust")
    default = make_config("default").to_dict()
    assert {k: v for k, v in cfg.to_dict().items() if k != "sim"} == \
        {k: v for k, v in default.items() if k != "sim"}
    sim = SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=cfg.stochastic))
    assert sim.stochastic
    np.testing.assert_allclose(sim.tau_low_s, 0.5 * spec.TAU_LOW_S)
    np.testing.assert_allclose(sim.tau_high_s, 2.0 * spec.TAU_HIGH_S)
    assert (sim.latency_steps_min, sim.latency_steps_max) == (0, 3)
    assert sim.noise_scale >= 1.0
    # the randomised range covers the sweep's tau x0.5 ... x2 of the paper's range
    assert np.all(sim.tau_low_s <= 0.5 * spec.TAU_LOW_S + 1e-12)
    assert np.all(sim.tau_high_s >= 2.0 * spec.TAU_HIGH_S - 1e-12)
