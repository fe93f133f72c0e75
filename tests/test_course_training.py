"""Training on race courses (issues 11, 21): tiny ``course`` and ``course_v1`` preset runs through
``train.main`` (course metrics in progress.csv and the final report, 16- and 12-input exports
that gate_policy's loader flies, the 5-minute snapshot), bad course input (exit 2 before anything
trains), the demonstrators (the racer on all 16 inputs, the PD on the first 8), and a 12-input
actor trained on the single gate. Runs are tiny: 4 drones, 300 steps, 10 evaluation episodes of
at most 100 periods per gate.
"""
import contextlib
import csv
import io
import json

import numpy as np
import pytest

from gate_td3 import train
from gate_td3.backends import make_backend
from gate_td3.config import make_config
from gate_td3.trainer import Trainer

TINY = {"num_envs": 4, "demo_decisions": 50, "learning_starts": 50, "batch_size": 32,
        "bc_pretrain_updates": 20, "bc_anchor_decisions": 100,
        "eval_episodes": 10, "eval_every_s": 0, "report_episodes": 10, "torch_threads": 1,
        "sim": {"max_episode_steps": 100}}


def flags(run_dir, *extra, preset="course"):
    out = ["--preset", preset, "--backend", "local", "--steps", "300", "--seed", "0",
           "--run-dir", str(run_dir)]
    for k, v in TINY.items():
        out += ["--set", "%s=%s" % (k, "{max_episode_steps: 100}" if k == "sim" else v)]
    return out + list(extra)


def run_main(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = train.main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def course_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("course") / "run"
    rc, out, err = run_main(flags(run_dir))
    return run_dir, rc, out, err


@pytest.fixture(scope="module")
def course_v1_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("course_v1") / "run"
    rc, out, err = run_main(flags(run_dir, preset="course_v1"))
    return run_dir, rc, out, err


def test_course_preset_trains_and_reports_course_metrics(course_run):
    run_dir, rc, out, err = course_run
    assert rc == 0, err
    with open(run_dir / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows
    for key in ("eval_completion_pct", "eval_gates_passed_mean", "eval_lap_time_mean_s",
                "eval_lap_time_over_bound_mean", "eval_gate_crash_pct", "eval_success_pct",
                "eval_time_to_gate_mean_s", "train_gates_passed_mean", "train_finished_pct"):
        assert key in rows[-1], key
    last = rows[-1]
    # selection reads success = completion and time = lap time
    assert float(last["eval_success_pct"]) == float(last["eval_completion_pct"])
    # the evaluation's own figures agree: 10 episodes on 5-gate courses, each one ends one way,
    # a finished course passed its 5 gates, gates passed / gates % is the mean over 5
    ev = {k[len("eval_"):]: float(v) for k, v in last.items() if k.startswith("eval_")}
    assert ev["episodes"] == 10
    assert sum(ev[o + "_pct"] for o in ("finished", "gate_crash", "ground_crash",
                                        "out_of_bounds", "timeout")) == pytest.approx(100.0)
    assert ev["completion_pct"] == ev["finished_pct"]
    assert 5 * ev["completion_pct"] / 100 <= ev["gates_passed_mean"] <= 5
    assert ev["gates_passed_mean"] == pytest.approx(5 * ev["gate_completion_pct"] / 100)
    assert ev["gates_passed_mean"] * 10 == pytest.approx(round(ev["gates_passed_mean"] * 10))
    summary = json.loads((run_dir / "summary.json").read_text())
    rep = summary["exported_report"]
    assert rep["episodes"] == 10 and "completion_pct" in rep and "gates_passed_mean" in rep
    assert "eval_completion_pct" in summary["exported_selection_eval"]
    assert "completion" in out and "course random:5)" in out
    # the run is far inside 5 minutes: the 5- and 20-minute snapshots are the exported actor
    for m in ("at_5min", "at_20min"):
        assert (run_dir / m / "actor.tflite").read_bytes() == \
            (run_dir / "actor.tflite").read_bytes()


def test_course_export_names_16_inputs_and_loads_in_gate_policy(course_run):
    from gate_policy.controllers import load_controller
    from gate_sim.core.course_obs import OBS_LAYOUTS

    run_dir, rc, _, err = course_run
    assert rc == 0, err
    meta = json.loads((run_dir / "actor.json").read_text())
    assert meta["input"]["shape"] == [1, 16] and meta["input"]["layout"] == "gate+next+passed"
    assert meta["input"]["names"] == list(OBS_LAYOUTS["gate+next+passed"])
    tc = meta["training_config"]
    assert tc["course"] == "random:5" and tc["demonstrator"] == "racer"
    c = load_controller(str(run_dir / "actor.tflite"))
    assert c.obs_dim == 16 and c.action_repeat == 5
    o = np.array([-3.0, 0.2, 0.1, 0.1, 1.0, 0.0, 0.0, 0.0, 4.0, 1.0, 0.3, 0.4,
                  1.0, 0.2, 0.0, 0.3])
    a = c(o)
    assert a.shape == (4,) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
    with pytest.raises(ValueError, match="gate\\+next\\+passed"):
        c(o[:12])  # a 12-value observation cannot feed it


def test_course_v1_export_names_12_inputs_and_loads_in_gate_policy(course_v1_run):
    from gate_policy.controllers import load_controller
    from gate_sim.core.course_obs import OBS_LAYOUTS

    run_dir, rc, out, err = course_v1_run
    assert "course random:5:v1" in out
    assert rc == 0, err
    meta = json.loads((run_dir / "actor.json").read_text())
    assert meta["input"]["shape"] == [1, 12] and meta["input"]["layout"] == "gate+next"
    assert meta["input"]["names"] == list(OBS_LAYOUTS["gate+next"])
    assert meta["training_config"]["course"] == "random:5:v1"
    c = load_controller(str(run_dir / "actor.tflite"))
    assert c.obs_dim == 12 and c.action_repeat == 5
    a = c(np.array([-3.0, 0.2, 0.1, 0.1, 1.0, 0.0, 0.0, 0.0, 4.0, 1.0, 0.3, 0.4]))
    assert a.shape == (4,) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
    from gate_td3.torch_policy import load_controller as load_any

    torch_ctl = load_any(str(run_dir / "actor.pt"))
    assert torch_ctl.obs_dim == 12 and torch_ctl.layout == "gate+next"
    obs = np.array([[-3.0, 0.2, 0.1, 0.1, 1.0, 0.0, 0.0, 0.0, 4.0, 1.0, 0.3, 0.4]])
    np.testing.assert_allclose(torch_ctl.act_batch(obs)[0], a, atol=1e-5)  # the same actor


@pytest.mark.parametrize("course, words", [
    ("nope_course", ["nope_course"]),
    ("random:0", ["random:N", "random:0"]),
    ("BADFILE", ["start"]),
])
def test_bad_course_exits_2_before_training(tmp_path, course, words):
    if course == "BADFILE":
        bad = tmp_path / "bad.yaml"
        bad.write_text("name: bad\nflight_volume: {x: [-8, 8], y: [-6, 6], z: [0, 3.5]}\n"
                       "floor_z: 0.0\ngates:\n  - [0.0, 0.0, 1.5, 0.0]\n")  # no start
        course = str(bad)
    run_dir = tmp_path / "run"
    rc, out, err = run_main(flags(run_dir, "--set", "course=%s" % course))
    assert rc == 2, (out, err)
    assert "train: error" in err
    for w in words:
        assert w in err, err
    assert not run_dir.exists()  # stopped before the run folder (and so before training)
    rc, _, err = run_main(flags(run_dir, "--set", "observation=gate+nope"))
    assert rc == 2 and "observation" in err and "gate+nope" in err


def test_course_preset_is_issue_21s_recipe():
    cfg = make_config("course")
    assert (cfg.course, cfg.observation, cfg.demonstrator) == ("random:5", "gate+next+passed",
                                                               "racer")
    assert (cfg.demo_decisions, cfg.bc_pretrain_updates, cfg.bc_anchor_weight,
            cfg.bc_anchor_decisions) == (40_000, 5000, 2.0, 200_000)
    assert cfg.snapshot_minutes == [5.0, 20.0]
    old = make_config("course_v1")
    assert (old.course, old.observation, old.demonstrator) == ("random:5:v1", "gate+next", "pd")


def test_course_demonstrator_is_the_racer_on_all_16_inputs():
    from gate_policy.racer import Racer

    cfg = make_config("course", overrides=dict(TINY, num_envs=3))
    tr = Trainer(cfg, make_backend("local", cfg))
    obs, _ = tr.env.reset(seed=0)
    assert obs.shape == (3, 16)
    _, expert = tr.explore(obs)
    np.testing.assert_allclose(expert, Racer()(obs))


def test_demonstrator_flies_on_the_first_8_inputs():
    from gate_policy.pd import PDController, PDGains

    cfg = make_config("course_v1", overrides=dict(TINY, num_envs=3))
    tr = Trainer(cfg, make_backend("local", cfg))
    assert tr.buffer.obs.shape[1] == 12 and tr.agent.obs_dim == 12
    obs, _ = tr.env.reset(seed=0)
    assert obs.shape == (3, 12)
    _, expert = tr.explore(obs)
    demonstrator = PDController(PDGains.from_dict(cfg.pd_gains))  # the preset's fast PD
    np.testing.assert_allclose(expert, demonstrator(obs[:, :8]))
    tr.train(total_steps=150)
    assert tr.buffer.size > 0 and np.any(tr.buffer.obs[:tr.buffer.size, 8:] != 0.0)


def test_8_input_actor_on_courses_and_12_input_actor_on_the_single_gate():
    # an 8-input actor trained on courses (gate by gate)
    cfg = make_config("course_v1", overrides=dict(TINY, observation="gate"))
    tr = Trainer(cfg, make_backend("local", cfg))
    assert tr.agent.obs_dim == 8 and tr.env.obs_dim == 8
    ev = tr.evaluate(episodes=4)
    assert ev["episodes"] == 4 and "completion_pct" in ev
    # a 12-input actor on the single gate: the virtual next gate is appended
    cfg = make_config("default", overrides=dict(TINY, observation="gate+next"))
    env = make_backend("local", cfg)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 12) and np.all(obs[:, 8:] == [4.0, 0.0, 0.0, 0.0])
    tr = Trainer(cfg, env)
    tr.train(total_steps=200)
    ev = tr.evaluate(episodes=4)
    assert "success_pct" in ev and "completion_pct" not in ev


def test_backend_observation_mismatch_is_refused():
    cfg = make_config("course_v1", overrides=dict(TINY))

    class EightObs:
        num_envs = 4

        def reset(self, seed=None, options=None):
            return np.zeros((4, 8), np.float32), {}

    with pytest.raises(ValueError, match="8 observation values.*needs 12"):
        Trainer(cfg, EightObs()).train(total_steps=10)


def test_16_input_actor_trains_on_courses_and_not_on_the_single_gate(tmp_path):
    """``observation: gate+next+passed``: a 16-input buffer and actor on courses (the env's
    passed gate in the buffer, the demonstrator on the first 8); on the single gate ``train``
    exits 2 naming it, before the run folder."""
    cfg = make_config("course", overrides=dict(TINY, num_envs=3, observation="gate+next+passed"))
    tr = Trainer(cfg, make_backend("local", cfg))
    assert tr.buffer.obs.shape[1] == 16 and tr.agent.obs_dim == 16 and tr.env.obs_dim == 16
    obs, _ = tr.env.reset(seed=0)
    np.testing.assert_allclose(obs[:, 12], 4.0, atol=1e-5)  # 4 m past the start gate
    tr.train(total_steps=150)
    assert tr.buffer.size > 0 and np.any(tr.buffer.obs[:tr.buffer.size, 12:] != 0.0)
    ev = tr.evaluate(episodes=3)
    assert ev["episodes"] == 3 and "completion_pct" in ev
    run_dir = tmp_path / "run"
    rc, _, err = run_main(["--preset", "default", "--backend", "local", "--steps", "10",
                           "--run-dir", str(run_dir), "--set", "observation=gate+next+passed"])
    assert rc == 2 and "gate+next+passed" in err and "needs a course" in err, err
    assert not run_dir.exists()
