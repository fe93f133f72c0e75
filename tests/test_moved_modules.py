"""The deprecated old module paths of issue 18 (docs/layout.md): each imports, warns once with a
DeprecationWarning naming its replacement, and stands for the new module(s)."""
import importlib
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from test_layering import shim_modules

ROOT = Path(__file__).resolve().parents[1]
SHIMS = sorted(shim_modules())


def test_the_shims_are_known():
    assert {"gate_sim.course", "gate_sim.config", "gate_sim.spec", "gate_sim.vec_env",
            "gate_sim.repeat", "gate_td3.controllers"} <= set(SHIMS)


@pytest.mark.parametrize("old", SHIMS)
def test_shim_warns_and_re_exports(old):
    code = ("import importlib, warnings\n"
            "warnings.simplefilter('always')\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    m = importlib.import_module(%r)\n"
            "    importlib.import_module(%r)\n"
            "dep = [x for x in w if issubclass(x.category, DeprecationWarning)\n"
            "       and %r in str(x.message)]\n"
            "assert len(dep) == 1, [str(x.message) for x in w]\n"
            "print(str(dep[0].message))\n" % (old, old, old))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=str(ROOT / "tests"))
    assert proc.returncode == 0, proc.stderr
    assert "deprecated" in proc.stdout and "docs/layout.md" in proc.stdout


def test_one_module_shim_is_the_new_module():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        old = importlib.import_module("gate_sim.spec")
    from gate_sim.core import spec
    assert old is spec


def test_course_shim_has_every_name_of_the_split():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        course = importlib.import_module("gate_sim.course")
    from gate_sim.core import course_file, course_obs, course_progress, course_rules, course_source
    for m in (course_rules, course_file, course_obs, course_source, course_progress):
        for k, v in vars(m).items():
            if not k.startswith("__"):
                assert getattr(course, k) is v, k
    for k in ("Course", "CourseError", "load_course", "random_course", "Rules", "CourseBatch",
              "observe", "step_reward", "CourseProgress", "reward_outcome", "main",
              "_paper", "_to_frame", "_GHZ", "lap_time_lower_bound_s", "period_tables"):
        assert hasattr(course, k), k


@pytest.mark.parametrize("cmd", [["gate_sim.course", "paper"],
                                 ["gate_sim.core.course_source", "paper"],
                                 ["gate_sim.sim_params", "--yaml"]])
def test_old_and_new_python_m_entry_points_run(cmd):
    proc = subprocess.run([sys.executable, "-m"] + cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip()


def test_docs_table_names_every_shim():
    text = (ROOT / "docs" / "layout.md").read_text()
    for old in SHIMS:
        assert "`%s`" % old in text, old
