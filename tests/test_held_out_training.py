"""The held-out courses (issue 20) stay out of training: no preset, training default, launch file
or gate_td3 code path names one, the trainer refuses one (exit 2, whatever its name or path), and
evaluation flies them: the chained PD, the reference, finishes them (tests/core/
test_held_out_courses.py checks the set itself)."""
import contextlib
import glob
import io
import os
import shutil

import numpy as np
import pytest

from gate_sim.core import course_file
from gate_sim.core.course_file import CourseError, load_course

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HELD_OUT = course_file.held_out_courses()


def test_there_are_held_out_courses():
    assert len(HELD_OUT) >= 3


def _scanned_files():
    """What training, its presets, demonstrations and evaluations during training read: the
    gate_td3 presets and code, the launch files, gate_sim's envs and course sources, the ROS
    params and the benchmarks (which train the course preset)."""
    pats = ["src/gate_td3/presets/*.yaml", "src/gate_td3/src/gate_td3/*.py",
            "src/gate_td3/nodes/*", "src/gate_td3/config/*", "src/gate_bringup/launch/*",
            "src/gate_sim/src/gate_sim/envs/*.py", "src/gate_sim/src/gate_sim/core/*.py",
            "src/gate_sim/config/*", "src/gate_sim/src/gate_sim/ros/*.py", "benchmarks/*.py"]
    files = sorted({f for p in pats for f in glob.glob(os.path.join(ROOT, p))
                    if os.path.isfile(f)})
    assert any(f.endswith("course.yaml") for f in files) and any(
        f.endswith("trainer.py") for f in files)
    return files


def test_no_preset_curriculum_or_demonstration_names_a_held_out_course():
    from gate_td3 import rollouts
    from gate_td3.config import TrainConfig, make_config, preset_names

    names = set(HELD_OUT) | {os.path.basename(p) for p in HELD_OUT.values()}
    for f in _scanned_files():
        with open(f, errors="replace") as fh:
            text = fh.read()
        for n in names:
            assert n not in text, "%s names the held-out course %s" % (f, n)
    # every preset's course (the one the trainer, its demonstrations and its evaluations fly)
    for preset in preset_names():
        cfg = make_config(preset)
        if cfg.course and not cfg.course.startswith("random:"):
            assert not load_course(cfg.course).held_out, preset
        cfg.task()  # the trainer's check passes
    assert TrainConfig().course == ""
    assert rollouts.COURSE.course == "random:5"


def test_the_trainer_refuses_a_held_out_course(tmp_path):
    from gate_td3 import train
    from gate_td3.config import TrainConfig

    name = sorted(HELD_OUT)[0]
    copy = tmp_path / "renamed.yaml"
    shutil.copy(HELD_OUT[name], str(copy))
    for arg in (name, HELD_OUT[name], str(copy)):
        cfg = TrainConfig(course=arg)
        with pytest.raises(CourseError, match="is held out: it is for evaluation only"):
            cfg.task()
        with pytest.raises(CourseError, match="held out"):
            cfg.course_source()
    run_dir = tmp_path / "run"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = train.main(["--preset", "course", "--backend", "local", "--steps", "10",
                         "--run-dir", str(run_dir), "--set", "course=%s" % name])
    assert rc == 2 and "held out" in err.getvalue() and name in err.getvalue()
    assert not run_dir.exists()


def test_evaluation_flies_them_and_the_chained_pd_finishes_them():
    from gate_td3.rollouts import run_controller, summarize
    from gate_td3.torch_policy import load_controller

    pd = load_controller("pd", label="pd (chained)")
    for name in sorted(HELD_OUT):
        r = summarize(run_controller(pd, 16, name, 7000, stochastic=True))
        assert r["completion_pct"] >= 90.0, (name, r)
        assert np.isfinite(r["lap_time_mean_s"])
