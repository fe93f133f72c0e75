"""The training entry point ``gate_td3.train`` (with its run folder, checkpoints and logs): a
short smoke run (in process, and the same flags once as ``python -m gate_td3.train``), resume, NaN
handling and bad input.

Runs are tiny (4 drones, 300 simulator steps, 10 evaluation episodes of at most 100 steps) and
the smoke runs are shared by the module: each TFLite export costs about 2 s.
"""
import contextlib
import csv
import glob
import hashlib
import io
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import yaml

from gate_td3 import run_folder, train
from gate_td3.checkpoints import CHECKPOINT_FORMAT, load_checkpoint
from gate_td3.networks import Actor
from gate_td3.td3 import TD3
from gate_td3.trainer import Trainer

REPO = Path(__file__).resolve().parents[1]
STEPS = 300  # 15 decisions of 4 drones x 5 periods; updates start after 13 (learning_starts 50)


def smoke_flags(run_dir, steps=STEPS):
    return ["--backend", "local", "--steps", str(steps), "--seed", "0", "--run-dir", str(run_dir),
            "--set", "num_envs=4", "--set", "demo_decisions=50", "--set", "learning_starts=50",
            "--set", "batch_size=32", "--set", "eval_episodes=10", "--set", "eval_every_s=0",
            "--set", "report_episodes=10",
            "--set", "sim={max_episode_steps: 100}", "--set", "torch_threads=1"]


def run_main(argv):
    """``train.main(argv)`` in process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = train.main(argv)
    return rc, out.getvalue(), err.getvalue()


def subprocess_env():
    env = dict(os.environ)
    srcs = [str(p) for p in sorted((REPO / "src").glob("*/src"))]
    env["PYTHONPATH"] = os.pathsep.join([p for p in [env.get("PYTHONPATH", "")] if p] + srcs)
    return env


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def rows(run_dir):
    with open(os.path.join(run_dir, "progress.csv")) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """One in-process run of main() and, alongside it, the same flags in a subprocess."""
    base = tmp_path_factory.mktemp("train_cli")
    sub_dir = base / "sub" / "run"
    sub_out, sub_err = open(base / "sub.out", "w"), open(base / "sub.err", "w")
    proc = subprocess.Popen([sys.executable, "-m", "gate_td3.train"] + smoke_flags(sub_dir),
                            cwd=str(REPO), env=subprocess_env(), stdout=sub_out, stderr=sub_err)
    try:
        run_dir = base / "inproc" / "run"
        t0 = time.monotonic()
        rc, out, err = run_main(smoke_flags(run_dir))
        wall = time.monotonic() - t0
        yield SimpleNamespace(base=base, run_dir=str(run_dir), rc=rc, out=out, err=err, wall=wall,
                              proc=proc, sub_dir=str(sub_dir), sub_out=base / "sub.out",
                              sub_err=base / "sub.err")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        sub_out.close()
        sub_err.close()


# ------------------------------------------------------------------------------------------------
# Smoke run
# ------------------------------------------------------------------------------------------------
def test_smoke_exit_and_console(smoke):
    assert smoke.rc == 0, smoke.err
    assert ("artifacts: %s" % smoke.run_dir) in smoke.out.splitlines()
    assert "training stopped" not in smoke.err


def test_smoke_artifacts(smoke):
    d = smoke.run_dir
    for name in ("config.yaml", "checkpoint.pt", "progress.csv", "learning_curve.png", "actor.pt",
                 "actor.tflite", "actor.json", "summary.json"):
        path = os.path.join(d, name)
        assert os.path.isfile(path) and os.path.getsize(path) > 0, name
    assert glob.glob(os.path.join(d, "tb", "events.out.tfevents.*"))
    assert Path(d, "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    leftovers = [f for f in os.listdir(d) if "tmp" in f or f.startswith(".")]
    assert not leftovers, leftovers

    doc = yaml.safe_load(Path(d, "config.yaml").read_text())
    assert doc["backend"] == "local"
    assert doc["train"]["num_envs"] == 4 and doc["train"]["batch_size"] == 32
    assert doc["train"]["total_steps"] == STEPS and doc["train"]["seed"] == 0
    assert doc["gate_sim"]["max_episode_steps"] == 100

    r = rows(d)
    # eval_every_s=0: one row per decision once learning has started (updates > 0), i.e. from
    # decision 13 (learning_starts 50 / 4 drones) to 15
    assert len(r) == 3
    assert {"steps", "eval_success_pct", "eval_return_mean", "critic_loss", "actor_loss", "q1",
            "steps_per_s", "train_return_mean"} <= set(r[0])
    assert int(r[-1]["steps"]) == STEPS

    summary = json.loads(Path(d, "summary.json").read_text())
    assert summary["steps"] == STEPS
    # the flags do produce TD3 updates, the actor's included
    assert summary["updates"] >= 2 and int(r[-1]["updates"]) == summary["updates"]
    assert math.isfinite(float(r[-1]["critic_loss"])) and math.isfinite(float(r[-1]["actor_loss"]))
    # the first row follows the first critic-only update
    assert math.isnan(float(r[0]["actor_loss"]))
    assert summary["best_eval_success_pct"] == max(float(x["eval_success_pct"]) for x in r)
    # the exported actor, reported on seeds disjoint from the selection's
    from gate_td3.selection import REPORT_SEED_OFFSET

    rep = summary["exported_report"]
    assert summary["select_by"] == "time" and rep["seed"] == REPORT_SEED_OFFSET
    assert rep["episodes"] == 10 and summary["exported_at_steps"] in [int(x["steps"]) for x in r]
    assert "on 10 fresh episodes" in smoke.out


def test_smoke_exported_actor(smoke):
    from gate_policy.tflite_policy import TFLitePolicy
    from gate_td3.export import sample_observations

    d = smoke.run_dir
    meta = json.loads(Path(d, "actor.json").read_text())
    assert meta["sha256"] == sha256(os.path.join(d, "actor.tflite"))
    assert meta["model_file"] == "actor.tflite"
    # the exported actor is the best evaluation so far (success, then return)
    r = rows(d)
    best = max(r, key=lambda x: (float(x["eval_success_pct"]), float(x["eval_return_mean"])))
    ev = meta["training_config"]["evaluation"]
    assert meta["training_config"]["steps"] == int(best["steps"])
    assert ev["eval_return_mean"] == pytest.approx(float(best["eval_return_mean"]))
    assert meta["training_config"]["backend"] == "local"

    actor = Actor()
    actor.load_state_dict(torch.load(os.path.join(d, "actor.pt"), map_location="cpu"))
    policy = TFLitePolicy(os.path.join(d, "actor.tflite"))
    obs = sample_observations(20, seed=3)
    with torch.no_grad():
        ref = actor(torch.as_tensor(obs)).numpy()
    got = np.stack([policy(o) for o in obs])
    np.testing.assert_allclose(got, ref, atol=1e-5)


def test_smoke_checkpoint(smoke):
    ck = load_checkpoint(smoke.run_dir)
    assert ck["format"] == CHECKPOINT_FORMAT and ck["backend"] == "local"
    t = ck["trainer"]
    assert t["steps"] == STEPS and t["decisions"] == STEPS // 5
    assert len(t["buffer"]["rew"]) == STEPS // 5
    assert t["config"]["num_envs"] == 4 and t["config"]["total_steps"] == STEPS
    assert len(t["history"]) == len(rows(smoke.run_dir))


def test_subprocess_same_flags(smoke):
    rc = smoke.proc.wait(timeout=240)
    out, err = smoke.sub_out.read_text(), smoke.sub_err.read_text()
    assert rc == 0, err[-3000:]
    assert ("artifacts: %s" % smoke.sub_dir) in out.splitlines()
    summary = json.loads(Path(smoke.sub_dir, "summary.json").read_text())
    ours = json.loads(Path(smoke.run_dir, "summary.json").read_text())
    assert summary["steps"] == STEPS and summary["updates"] == ours["updates"]
    for name in ("checkpoint.pt", "actor.tflite", "actor.json", "progress.csv", "config.yaml"):
        assert os.path.isfile(os.path.join(smoke.sub_dir, name)), name
    # same seed, same flags: the same evaluations as the in-process run
    a, b = rows(smoke.run_dir), rows(smoke.sub_dir)
    assert len(a) == len(b)
    np.testing.assert_allclose([float(x["eval_return_mean"]) for x in b],
                               [float(x["eval_return_mean"]) for x in a], rtol=1e-5)


# ------------------------------------------------------------------------------------------------
# Resume
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def resumed(smoke):
    """Resume a copy of the smoke run to 400 steps (one evaluation, at the end). That evaluation's
    mean return is lowered by 1000, so it is worse than every evaluation before the resume."""
    assert smoke.rc == 0
    d = str(smoke.base / "resume" / "run")
    shutil.copytree(smoke.run_dir, d)
    before = {"rows": rows(d), "summary": json.loads(Path(d, "summary.json").read_text()),
              "tflite_sha": sha256(os.path.join(d, "actor.tflite")),
              "json": Path(d, "actor.json").read_text()}
    orig = Trainer.evaluate

    def worse(self, *a, **k):
        ev = orig(self, *a, **k)
        ev["return_mean"] -= 1000.0
        return ev

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Trainer, "evaluate", worse)
        rc, out, err = run_main(["--resume", d, "--steps", "400", "--set", "eval_every_s=1e9"])
    return SimpleNamespace(run_dir=d, rc=rc, out=out, err=err, before=before)


def test_resume_continues(resumed):
    d = resumed.run_dir
    assert resumed.rc == 0, resumed.err
    assert "resumed %s at %d steps" % (d, STEPS) in resumed.out
    assert ("artifacts: %s" % d) in resumed.out.splitlines()
    summary = json.loads(Path(d, "summary.json").read_text())
    assert summary["steps"] == 400 > resumed.before["summary"]["steps"]
    assert summary["updates"] > resumed.before["summary"]["updates"]
    r = rows(d)
    assert len(r) == len(resumed.before["rows"]) + 1
    assert r[:-1] == resumed.before["rows"] and int(r[-1]["steps"]) == 400
    ck = load_checkpoint(d)
    assert ck["trainer"]["steps"] == 400 and ck["trainer"]["decisions"] == 80
    assert len(ck["trainer"]["buffer"]["rew"]) == 80  # the replay buffer came back and grew
    assert ck["trainer"]["config"]["eval_every_s"] == 1e9  # --set applies on resume
    assert len(glob.glob(os.path.join(d, "tb", "events.out.tfevents.*"))) >= 1


def test_resume_keeps_better_export(resumed):
    assert resumed.rc == 0
    d = resumed.run_dir
    assert sha256(os.path.join(d, "actor.tflite")) == resumed.before["tflite_sha"]
    assert Path(d, "actor.json").read_text() == resumed.before["json"]


# ------------------------------------------------------------------------------------------------
# NaN during training
# ------------------------------------------------------------------------------------------------
def test_nan_loss_stops_and_keeps_last_good_files(tmp_path, monkeypatch):
    """The second update (after the first evaluation, export and checkpoint, which follow the
    first update) turns the actor and the loss NaN: exit 3 with a message; the files written
    before stay valid."""
    from gate_policy.tflite_policy import TFLitePolicy

    orig = TD3.update

    def poisoned(self, batch):
        out = orig(self, batch)
        if self.updates < 2:
            return out
        with torch.no_grad():
            for p in self.actor.parameters():
                p.fill_(float("nan"))
        out["critic_loss"] = float("nan")
        return out

    monkeypatch.setattr(TD3, "update", poisoned)
    d = tmp_path / "nan_run"
    argv = smoke_flags(d) + ["--set", "demo_decisions=8", "--set", "learning_starts=8",
                             "--set", "batch_size=8", "--set", "checkpoint_every_s=0"]
    rc, out, err = run_main(argv)
    assert rc == 3, err
    assert "training stopped" in err and "non-finite loss" in err
    assert ("artifacts: %s" % d) in out.splitlines()

    assert len(rows(d)) == 1  # the evaluation after the first (good) update
    ck = load_checkpoint(str(d))
    assert ck["trainer"]["steps"] == 40
    for v in ck["trainer"]["agent"]["actor"].values():
        assert torch.isfinite(v).all()
    saved = torch.load(d / "actor.pt", map_location="cpu")
    for k, v in saved.items():
        assert torch.isfinite(v).all() and torch.equal(v, ck["trainer"]["agent"]["actor"][k])
    meta = json.loads((d / "actor.json").read_text())
    assert meta["sha256"] == sha256(d / "actor.tflite")
    policy = TFLitePolicy(str(d / "actor.tflite"))
    assert np.isfinite(policy(np.array([-5.0, 0.5, 0.2, 0.1, 0, 0, 0, 0], np.float32))).all()
    summary = json.loads((d / "summary.json").read_text())
    assert summary["steps"] == 60 and summary["updates"] == 2


# ------------------------------------------------------------------------------------------------
# Bad input: exit code 2, a message naming the problem, nothing trained
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("extra, needle", [
    (["--preset", "no_such_preset"], "no_such_preset"),
    (["--set", "no_such_key=3"], "no_such_key"),
    (["--set", "batch_size"], "KEY=VALUE"),
    (["--set", "gamma=0"], "gamma"),
    (["--set", "actor_lr=-1"], "actor_lr"),
    (["--set", "actor_hidden=[64]"], "actor_hidden"),
    (["--set", "critic_hidden=[64, 0]"], "critic_hidden"),
    (["--set", "critic_hidden=64"], "critic_hidden"),
    (["--set", "start_curriculum_decisions=-1"], "start_curriculum_decisions"),
    (["--set", "start_curriculum_scale=0"], "start_curriculum_scale"),
    (["--set", "start_curriculum_decisions=100", "--set", "course=hairpin"],
     "start_curriculum_decisions needs the single gate"),
    (["--set", "start_curriculum_decisions=100", "--set", "start_curriculum_scale=0.1"],
     "touching the gate"),
    (["--set", "start_curriculum_decisions=100", "--backend", "ros"],
     "ros backend: the trainer config sets start_curriculum_decisions"),
])
def test_bad_config_exit_2(tmp_path, extra, needle):
    d = tmp_path / "run"
    rc, out, err = run_main(smoke_flags(d) + extra)
    assert rc == 2
    assert err.startswith("train: error:") and needle in err
    assert not d.exists()


def test_sim_config_file(tmp_path):
    f = tmp_path / "identified.yaml"
    f.write_text("gate_sim:\n  max_episode_steps: 123\n  noise_scale: 0.5\n")
    args = train.parse_args(smoke_flags(tmp_path / "run") + ["--sim-config", str(f)])
    cfg = train.resolve_config(args)
    assert cfg.sim == {"max_episode_steps": 123, "noise_scale": 0.5}  # merged over --set sim
    bad = tmp_path / "bad.yaml"
    bad.write_text("tau_typo: 1\n")
    rc, out, err = run_main(smoke_flags(tmp_path / "run") + ["--sim-config", str(bad)])
    assert rc == 2 and "tau_typo" in err
    rc, out, err = run_main(smoke_flags(tmp_path / "run")
                            + ["--sim-config", str(tmp_path / "nope.yaml")])
    assert rc == 2 and "nope.yaml" in err
    assert not (tmp_path / "run").exists()


def test_bad_argparse_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train.main(["--backend", "carrier_pigeon", "--run-dir", str(tmp_path / "run")])
    assert e.value.code == 2
    assert "carrier_pigeon" in capsys.readouterr().err


def test_unwritable_run_dir_fails_fast(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    d = blocker / "run"
    t0 = time.monotonic()
    rc, out, err = run_main(smoke_flags(d))
    assert rc == 2 and "not writable" in err and str(d) in err
    assert time.monotonic() - t0 < 10.0
    assert not list(tmp_path.rglob("checkpoint.pt")) and "[train] steps" not in out


def test_resume_without_checkpoint(tmp_path):
    rc, out, err = run_main(["--resume", str(tmp_path)])
    assert rc == 2 and "checkpoint.pt" in err and str(tmp_path) in err
    rc, out, err = run_main(["--resume", str(tmp_path / "missing")])
    assert rc == 2 and "cannot resume" in err


def test_resume_corrupt_checkpoint(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(os.urandom(4096))
    rc, out, err = run_main(["--resume", str(tmp_path)])
    assert rc == 2 and "not a readable checkpoint" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("content", [{"format": 999, "trainer": {}}, {"something": "else"},
                                     [1, 2, 3]])
def test_resume_incompatible_checkpoint(tmp_path, content):
    torch.save(content, tmp_path / "checkpoint.pt")
    rc, out, err = run_main(["--resume", str(tmp_path)])
    assert rc == 2 and "format %d" % CHECKPOINT_FORMAT in err


def test_resume_checkpoint_without_config(tmp_path):
    torch.save({"format": CHECKPOINT_FORMAT, "trainer": {}}, tmp_path / "checkpoint.pt")
    rc, out, err = run_main(["--resume", str(tmp_path)])
    assert rc == 2 and "cannot resume" in err


def _edited_checkpoint(smoke, dst, edit):
    shutil.copy(os.path.join(smoke.run_dir, "checkpoint.pt"), dst / "checkpoint.pt")
    ck = torch.load(dst / "checkpoint.pt", map_location="cpu", weights_only=False)
    edit(ck)
    torch.save(ck, dst / "checkpoint.pt")


def test_resume_config_from_other_version(smoke, tmp_path):
    _edited_checkpoint(smoke, tmp_path, lambda ck: ck["trainer"]["config"].update(future_knob=1))
    rc, out, err = run_main(["--resume", str(tmp_path), "--steps", "400"])
    assert rc == 2 and "does not fit" in err and "future_knob" in err


def test_resume_mismatched_networks(smoke, tmp_path):
    def edit(ck):
        ck["trainer"]["agent"]["actor"]["l1.weight"] = torch.zeros(64, 8)
    _edited_checkpoint(smoke, tmp_path, edit)
    rc, out, err = run_main(["--resume", str(tmp_path), "--steps", "400"])
    assert rc == 2 and "does not match" in err
    assert not (tmp_path / "summary.json").exists()


# ------------------------------------------------------------------------------------------------
# Default run folder
# ------------------------------------------------------------------------------------------------
def test_default_run_dir_and_latest_link(tmp_path, monkeypatch):
    home = tmp_path / "home"
    root = home / ".ros" / "gate_td3"
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setattr(run_folder, "DEFAULT_ROOT", str(root))
    d = run_folder.prepare_run_dir("")
    assert os.path.isdir(d) and os.path.dirname(d) == str(root)
    assert len(os.path.basename(d)) == len("20260101-120000")
    link = root / "latest"
    assert link.is_symlink() and os.readlink(link) == os.path.basename(d)  # relative link
    assert os.path.realpath(link) == os.path.realpath(d)
    assert os.listdir(d) == []  # the write probe is removed

    other = root / "other"
    other.mkdir()
    run_folder.update_latest(str(other))
    assert os.path.realpath(link) == os.path.realpath(other)
    assert not [f for f in os.listdir(root) if ".tmp" in f]

    real = tmp_path / "elsewhere"
    (real / "latest").mkdir(parents=True)  # a real folder called latest is left alone
    run_folder.update_latest(str(real / "run"))
    assert (real / "latest").is_dir() and not (real / "latest").is_symlink()


def test_from_params_builds_the_command_line_and_needs_every_param(monkeypatch, capsys):
    """``train --from-params`` (sim_train.launch, issue 18 item 5): the command line from the
    node's private params (a stand-in rospy here); a missing one fails loudly, exit 2."""
    from gate_td3 import bridge_env

    params = {"~preset": "robust", "~backend": "local", "~steps": 300, "~seed": "",
              "~stochastic": False, "~course": "slalom", "~run_dir": "/tmp/r", "~sim_config": "",
              "~extra_args": "--set num_envs=4"}
    fake = SimpleNamespace(has_param=params.__contains__, get_param=params.__getitem__)
    monkeypatch.setattr(bridge_env, "ensure_ros_node", lambda name: fake)
    assert train.argv_from_params() == [
        "--preset", "robust", "--backend", "local", "--steps", "300", "--deterministic", "--set",
        "course=slalom", "--run-dir", "/tmp/r", "--set", "num_envs=4"]
    del params["~seed"], params["~course"]
    assert train.main(["--from-params"]) == 2
    assert "~seed, ~course not set" in capsys.readouterr().err
    assert train.main(["--from-params", "--seed", "1"]) == 2
    assert "--from-params takes no other flags" in capsys.readouterr().err


def test_smaller_networks_train_export_resume_and_load(tmp_path):
    """Issue 23's lever: actor_hidden / critic_hidden set the layer widths; the exported actor
    (TFLite and actor.pt) has them, loaders read them off the weights, a resume keeps them."""
    from gate_td3.torch_policy import load_controller

    d = tmp_path / "run"
    small = ["--set", "actor_hidden=[64, 32]", "--set", "critic_hidden=[48, 48]"]
    rc, out, err = run_main(smoke_flags(d) + small)
    assert rc == 0, err
    ck = load_checkpoint(str(d))
    assert tuple(ck["trainer"]["agent"]["actor"]["l1.weight"].shape) == (64, 8)
    assert tuple(ck["trainer"]["agent"]["actor"]["l2.weight"].shape) == (32, 64)
    assert ck["trainer"]["config"]["critic_hidden"] == [48, 48]
    obs = np.zeros((3, 8), np.float32)
    obs[:, 0] = -4.0
    pt = load_controller(str(d / "actor.pt"))
    lite = load_controller(str(d / "actor.tflite"))
    np.testing.assert_allclose(pt.act_batch(obs), lite.act_batch(obs), atol=1e-4)
    rc, out, err = run_main(["--resume", str(d), "--steps", "400"])
    assert rc == 0, err
    assert load_checkpoint(str(d))["trainer"]["config"]["actor_hidden"] == [64, 32]


@pytest.mark.parametrize("argv, printed", [
    ([], "32"), (["--preset", "paper"], "1"), (["--set", "num_envs=8"], "8"),
    (["--preset", "course", "--print-config", "observation"], "gate+next+passed")])
def test_print_config_prints_one_resolved_key(argv, printed):
    """``train --print-config KEY`` (sim_train.launch sizes the gate_sim node with num_envs)."""
    rc, out, err = run_main((["--print-config", "num_envs"] if "--print-config" not in argv
                             else []) + argv)
    assert rc == 0 and out.strip() == printed, (out, err)
    rc, out, err = run_main(["--print-config", "nope"])
    assert rc == 2 and "unknown config key 'nope'" in err


def test_a_failed_export_check_keeps_the_run_going(tmp_path, monkeypatch):
    """An actor that fails the TFLite check during training is not exported: the run goes on
    (exit 0), says so, the exported files stay one consistent set (the next actor that passes)
    and summary.json names that one; a resume's selection skips the failed row."""
    from gate_td3 import export
    from gate_td3.selection import Selector

    real, calls = export.export_actor, []

    def first_fails(actor, path, config, **kw):
        calls.append(config["steps"])
        if len(calls) == 1:
            raise export.ExportError("TFLite export check failed: max |tflite - torch| = 2e-4")
        return real(actor, path, config, **kw)

    monkeypatch.setattr(export, "export_actor", first_fails)
    d = tmp_path / "run"
    rc, out, err = run_main(smoke_flags(d))
    assert rc == 0, err
    assert len(calls) >= 2
    assert ("the actor at %d steps was not exported" % calls[0]) in err
    assert "the exported actor is still none" in err
    summary = json.loads((d / "summary.json").read_text())
    assert summary["exported_at_steps"] == calls[1]
    meta = json.loads((d / "actor.json").read_text())
    assert meta["training_config"]["steps"] == calls[1]
    rows = load_checkpoint(str(d))["trainer"]["history"]
    assert rows[0]["export_failed"] and rows[0]["steps"] == calls[0]
    assert Selector("time").replay(rows)["steps"] == calls[1]
