"""The vehicle-side code (gate_sim, gate_policy) must run on the Pi's Python 3.8.

Always: a static check with vermin (pinned) over both packages' sources and nodes. Where a
Python 3.8 interpreter is on this machine (see :func:`find_python38`): also the numpy-only tests
(tests/core, tests/test_flight_core.py) and an import of every pure module under 3.8, in a cached
venv (``.venv38``). The pytest header says which checks run; nothing is skipped silently.
"""
import glob
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VENV38 = ROOT / ".venv38"
PINS = ("numpy==1.24.4", "pytest==8.3.4", "PyYAML==6.0.2")
STAMP = VENV38 / ".gate-requirements"
VEHICLE_PACKAGES = ("gate_sim", "gate_policy")
#: Tests that need only numpy / PyYAML and the vehicle-side packages.
TESTS_38 = ("tests/core", "tests/test_flight_core.py")
VERMIN = [str(Path(sys.executable).parent / "vermin"), "-t=3.8-", "--violations", "--no-tips"]
#: Imports each module; a missing optional third-party package (gymnasium, rospy, a TFLite
#: runtime: not in the bare 3.8 venv) is reported, any other error fails.
IMPORT_ALL = """
import importlib, sys
ok, optional, bad = [], [], []
for m in sys.argv[1:]:
    try:
        importlib.import_module(m)
        ok.append(m)
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] in ("gate_sim", "gate_policy", "gate_td3"):
            bad.append("%s: %r" % (m, e))
        else:
            optional.append("%s (needs %s)" % (m, e.name))
    except Exception as e:
        bad.append("%s: %s: %s" % (m, type(e).__name__, e))
print("imported:", " ".join(ok))
print("needs optional packages:", ", ".join(optional))
print("FAILED:", "; ".join(bad))
sys.exit(1 if bad or not ok else 0)
"""


def python38_candidates(env=None, home=None):
    """Interpreters that may be Python 3.8, in order: ``$GATE_PYTHON38``, ``python3.8`` on
    PATH, pyenv's and uv's installed 3.8 versions (newest first)."""
    env = os.environ if env is None else env
    home = Path.home() if home is None else Path(home)
    out = []
    if env.get("GATE_PYTHON38"):
        out.append(env["GATE_PYTHON38"])
    on_path = shutil.which("python3.8", path=env.get("PATH"))
    if on_path:
        out.append(on_path)
    pyenv_root = Path(env.get("PYENV_ROOT") or home / ".pyenv")
    out += sorted(glob.glob(str(pyenv_root / "versions" / "3.8*" / "bin" / "python3.8")),
                  reverse=True)
    uv_root = Path(env.get("UV_PYTHON_INSTALL_DIR") or home / ".local" / "share" / "uv" / "python")
    out += sorted(glob.glob(str(uv_root / "cpython-3.8*" / "bin" / "python3.8")), reverse=True)
    return out


def find_python38(candidates=None):
    """The first candidate that runs and reports version 3.8, or None."""
    for c in python38_candidates() if candidates is None else candidates:
        try:
            proc = subprocess.run([c, "-c", "import sys; print(sys.version_info[:2])"],
                                  stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                  timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if proc.returncode == 0 and proc.stdout.strip() == "(3, 8)":
            return c
    return None


def vehicle_sources():
    """Python files of the vehicle-side packages: src/*/src modules and the nodes/ scripts."""
    files = []
    for pkg in VEHICLE_PACKAGES:
        files += sorted(glob.glob(str(ROOT / "src" / pkg / "src" / pkg / "**" / "*.py"),
                                  recursive=True))
        for f in sorted(glob.glob(str(ROOT / "src" / pkg / "nodes" / "*"))):
            with open(f, "rb") as fh:
                if b"python" in fh.readline():
                    files.append(f)
    return files


def _clean_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env.update(extra)
    return env


def _run(cmd, timeout, **env):
    return subprocess.run([str(c) for c in cmd], cwd=ROOT, env=_clean_env(**env), timeout=timeout,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _venv38(python38):
    """``.venv38`` (Python 3.8 with PINS), built with pip once; stamp-checked, and a hand-built
    one with the pinned versions is used as it is. Offline, the failure says so and how to
    build it (workspace.venv_build_failed)."""
    from workspace import venv_build_failed

    python = VENV38 / "bin" / "python"
    want = "\n".join((str(python38),) + PINS) + "\n"
    if python.is_file() and STAMP.is_file() and STAMP.read_text() == want:
        return python
    check = [python, "-c", "import sys, numpy, pytest, yaml; assert sys.version_info[:2] == "
             "(3, 8); assert [numpy.__version__, pytest.__version__, yaml.__version__] == %r"
             % [p.split("==")[1] for p in PINS]]
    if python.is_file() and _run(check, timeout=120).returncode == 0:  # built by hand
        STAMP.write_text(want)
        return python
    how = ["%s -m venv --clear %s" % (python38, VENV38),
           "%s -m pip install %s" % (python, " ".join(PINS))]
    for cmd in ([python38, "-m", "venv", "--clear", VENV38],
                [python, "-m", "pip", "install", "--disable-pip-version-check", "-q", *PINS]):
        proc = _run(cmd, timeout=600)
        if proc.returncode != 0:
            venv_build_failed(VENV38, cmd, proc.stdout, how)
    STAMP.write_text(want)
    return python


PYTHON38 = find_python38()


def test_candidates_cover_path_pyenv_and_uv(tmp_path):
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "python3.8").write_text("#!/bin/sh\n")
    (fake / "python3.8").chmod(0o755)
    for d in (".pyenv/versions/3.8.18/bin", ".local/share/uv/python/cpython-3.8.20-linux/bin"):
        (tmp_path / d).mkdir(parents=True)
        (tmp_path / d / "python3.8").write_text("")
    found = python38_candidates({"PATH": str(fake)}, home=tmp_path)
    assert found[0] == str(fake / "python3.8")
    assert any(".pyenv" in f for f in found) and any("uv" in f for f in found)
    # a candidate that is not 3.8 (this interpreter) is refused
    assert find_python38([sys.executable]) is None or sys.version_info[:2] == (3, 8)


def test_vermin_finds_a_python39_construct(tmp_path):
    """The static check fails on code that needs a newer Python (so it can fail)."""
    bad = tmp_path / "bad.py"
    bad.write_text("d = {'a': 1} | {'b': 2}\nprint(f'{d=}')\n")
    proc = _run(VERMIN + [bad], timeout=120)
    assert proc.returncode != 0 and "3.9" in proc.stdout, proc.stdout


def test_vehicle_code_is_python38_static():
    """vermin: no construct or stdlib use that needs more than Python 3.8."""
    files = vehicle_sources()
    assert len(files) > 10, files
    proc = _run(VERMIN + ["--eval-annotations", *files], timeout=300)
    assert proc.returncode == 0, f"vermin: code that needs more than Python 3.8:\n{proc.stdout}"


@pytest.mark.skipif(PYTHON38 is None, reason="no Python 3.8 interpreter on this machine (PATH "
                    "python3.8, pyenv, uv, $GATE_PYTHON38): only the static vermin check ran")
def test_vehicle_code_under_python38():
    python = _venv38(PYTHON38)
    path = os.pathsep.join(str(ROOT / "src" / p / "src") for p in VEHICLE_PACKAGES)
    pure = [".".join(Path(f).relative_to(ROOT / "src" / pkg / "src").with_suffix("").parts)
            for pkg in VEHICLE_PACKAGES
            for f in sorted(glob.glob(str(ROOT / "src" / pkg / "src" / pkg / "**" / "*.py"),
                                      recursive=True))
            if Path(f).stem != "__init__"]
    proc = _run([python, "-c", IMPORT_ALL, *pure], timeout=300, PYTHONPATH=path)
    assert proc.returncode == 0, f"importing pure modules under Python 3.8 failed:\n{proc.stdout}"
    # the bare 3.8 venv has numpy, pytest and PyYAML only, no ROS: a test that requires ROS
    # skips there (workspace.BARE_VEHICLE_ENV), where in the workspace it would fail
    proc = _run([python, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", *TESTS_38],
                timeout=600, PYTHONPATH=path, GATE_TESTS_BARE_VEHICLE_PY38="1")
    assert proc.returncode == 0, f"{' '.join(TESTS_38)} failed under Python 3.8:\n{proc.stdout}"
    passed = sum(int(n) for n in re.findall(r"(\d+) passed", proc.stdout))
    assert passed >= 1, f"no test ran under Python 3.8:\n{proc.stdout}"
