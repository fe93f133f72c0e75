"""The numpy-only core tests (tests/core) must pass under Python 3.8, the vehicle's interpreter.

Builds (once, cached in <repo>/.venv38 with a stamp) a Python 3.8 venv with the pinned numpy
and pytest, then runs ``python -m pytest -q tests/core`` there with only src/gate_sim/src on
PYTHONPATH (no ROS, no gymnasium, no torch).
"""
import os
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON38 = Path.home() / ".pyenv" / "versions" / "3.8.18" / "bin" / "python"
VENV38 = ROOT / ".venv38"
PINS = ("numpy==1.24.4", "pytest==8.3.4")
STAMP = VENV38 / ".gate-requirements"


def _clean_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env.update(extra)
    return env


def _run(cmd, timeout, **env):
    return subprocess.run([str(c) for c in cmd], cwd=ROOT, env=_clean_env(**env), timeout=timeout,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _venv38_python():
    if not PYTHON38.is_file():
        pytest.fail(f"Python 3.8 not found at {PYTHON38}; install it with "
                    "`pyenv install 3.8.18` (CI has it). The core must stay Python 3.8-compatible.")
    python = VENV38 / "bin" / "python"
    want = "\n".join((str(PYTHON38),) + PINS) + "\n"
    if python.is_file() and STAMP.is_file() and STAMP.read_text() == want:
        return python
    for cmd in ([PYTHON38, "-m", "venv", "--clear", VENV38],
                [python, "-m", "pip", "install", "--disable-pip-version-check", "-q", *PINS]):
        proc = _run(cmd, timeout=600)
        if proc.returncode != 0:
            pytest.fail(f"building .venv38 failed: {' '.join(map(str, cmd))}\n{proc.stdout}")
    STAMP.write_text(want)
    return python


def test_core_under_python38():
    python = _venv38_python()
    proc = _run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/core"],
                timeout=600, PYTHONPATH=str(ROOT / "src" / "gate_sim" / "src"))
    assert proc.returncode == 0, f"tests/core failed under Python 3.8:\n{proc.stdout}"
    passed = sum(int(n) for n in re.findall(r"(\d+) passed", proc.stdout))
    assert passed >= 1, f"no test ran under Python 3.8:\n{proc.stdout}"
