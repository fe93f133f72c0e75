"""scripts/bootstrap.sh's torch step (scripts/install_torch.sh) and its Python check (issue 24).

install_torch.sh runs in a fresh throwaway venv with pip's configuration hidden
(``PIP_CONFIG_FILE=/dev/null``, no find-links), on a stub ``torch 2.13.0+cpu`` wheel (a few
bytes, no download): from a local wheel folder, from a ``TORCH_INDEX_URL`` (a file:// stub
index), and failing with what to do when the index has nothing. Each says where torch comes
from before pip runs.
"""
import base64
import hashlib
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "install_torch.sh"
VERSION = re.search(r"^torch==(\S+)", (ROOT / "requirements.txt").read_text(), re.M).group(1)


def stub_wheel(path):
    """A pure-Python stand-in for torch VERSION+cpu (``torch.version.cuda`` None) at ``path``."""
    files = {
        "torch/__init__.py": "from . import version\n__version__ = version.__version__\n",
        "torch/version.py": "__version__ = %r\ncuda = None\n" % (VERSION + "+cpu"),
        "torch-%s+cpu.dist-info/METADATA" % VERSION:
            "Metadata-Version: 2.1\nName: torch\nVersion: %s+cpu\n" % VERSION,
        "torch-%s+cpu.dist-info/WHEEL" % VERSION:
            "Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
    }
    record = "torch-%s+cpu.dist-info/RECORD" % VERSION
    lines = []
    for name, text in files.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(text.encode()).digest()).rstrip(b"=")
        lines.append("%s,sha256=%s,%d" % (name, digest.decode(), len(text.encode())))
    files[record] = "\n".join(lines + [record + ",,"]) + "\n"
    with zipfile.ZipFile(path, "w") as z:
        for name, text in files.items():
            z.writestr(name, text)
    return path


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    """A fresh venv of /usr/bin/python3 (bootstrap's), without the system site-packages."""
    d = tmp_path_factory.mktemp("torch_venv") / "venv"
    subprocess.run(["/usr/bin/python3", "-m", "venv", str(d)], check=True, timeout=120)
    return d / "bin" / "python"


def install(python, tmp_path, **env):
    """Run install_torch.sh with pip's configuration and find-links hidden."""
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "TORCH_"))}
    clean.update(PIP_CONFIG_FILE=os.devnull, PIP_FIND_LINKS="", PIP_RETRIES="0",
                 TORCH_INSTALL_LOG=str(tmp_path / "pip-torch.log"), **env)
    p = subprocess.run(["bash", str(SCRIPT), str(python)], capture_output=True, text=True,
                       env=clean, timeout=300)
    subprocess.run([str(python), "-m", "pip", "uninstall", "-qy", "torch"], capture_output=True)
    return p.returncode, p.stdout + p.stderr


def test_local_cpu_wheel_first(venv, tmp_path):
    pytag = "cp%d%d" % tuple(int(x) for x in subprocess.check_output(
        [str(venv), "-c", "import sys; print(*sys.version_info[:2])"], text=True).split())
    import platform

    wheels = tmp_path / "wheels"
    wheels.mkdir()
    name = "torch-%s+cpu-%s-%s-manylinux_2_28_%s.whl" % (VERSION, pytag, pytag, platform.machine())
    stub_wheel(wheels / name)
    rc, out = install(venv, tmp_path, TORCH_WHEEL_DIR=str(wheels),
                      TORCH_INDEX_URL="file:///nonexistent")
    assert rc == 0, out
    lines = out.splitlines()
    assert lines[0] == "[bootstrap] pip: torch==%s, the local CPU wheel %s" % (VERSION,
                                                                              wheels / name)
    assert lines[-1] == "[bootstrap] pip: torch %s+cpu installed (CPU build)" % VERSION


def test_torch_index_url_without_a_local_wheel(venv, tmp_path):
    index = tmp_path / "simple" / "torch"
    index.mkdir(parents=True)
    wheel = stub_wheel(index / ("torch-%s+cpu-py3-none-any.whl" % VERSION))
    (index / "index.html").write_text('<a href="%s">%s</a>\n'
                                      % (wheel.name.replace("+", "%2B"), wheel.name))
    url = (tmp_path / "simple").as_uri()
    rc, out = install(venv, tmp_path, TORCH_INDEX_URL=url)
    assert rc == 0, out
    first = out.splitlines()[0]
    assert first.startswith("[bootstrap] pip: torch==%s, CPU build downloaded from "
                            "TORCH_INDEX_URL=%s (no local " % (VERSION, url)), out
    assert "in PIP_FIND_LINKS: none" in first
    assert "Looking in indexes: %s" % url in (tmp_path / "pip-torch.log").read_text()
    assert out.splitlines()[-1].endswith("torch %s+cpu installed (CPU build)" % VERSION)


def test_default_is_pytorchs_cpu_index_and_a_failure_says_what_to_do(venv, tmp_path):
    text = SCRIPT.read_text()
    assert 'CPU_INDEX_URL="https://download.pytorch.org/whl/cpu"' in text
    # an index without torch stands in for an unreachable one (no network needed)
    (tmp_path / "empty").mkdir()
    rc, out = install(venv, tmp_path, TORCH_INDEX_URL=(tmp_path / "empty").as_uri())
    assert rc != 0
    assert out.index("CPU build downloaded from TORCH_INDEX_URL") < out.index("ERROR")
    assert "put the CPU wheel torch-%s+cpu-" % VERSION in out
    assert "TORCH_WHEEL_DIR" in out and "as TORCH_INDEX_URL" in out
    # with neither, it names PyTorch's CPU index before pip runs, and pip is sent there (a
    # stand-in python whose pip records its arguments: nothing is downloaded)
    fake = tmp_path / "python"
    fake.write_text('#!/bin/bash\nif [[ "$1 $2 $3" == "-m pip install" ]]; then echo "pip args: '
                    '$*"; exit 1; fi\nexec %s "$@"\n' % venv)
    fake.chmod(0o755)
    rc, out = install(fake, tmp_path)
    assert rc != 0
    assert out.startswith("[bootstrap] pip: torch==%s, CPU build downloaded from PyTorch's CPU "
                          "index https://download.pytorch.org/whl/cpu" % VERSION), out
    assert ("pip args: -m pip install --disable-pip-version-check --index-url "
            "https://download.pytorch.org/whl/cpu torch==%s" % VERSION) in out


def test_bootstrap_checks_python_311(tmp_path):
    """bootstrap.sh's check_python, run on a stand-in /usr/bin/python3 that reports 3.8 (as
    Ubuntu 20.04's), then on this one."""
    text = (ROOT / "scripts" / "bootstrap.sh").read_text()
    func = re.search(r"^check_python\(\) \{.*?^\}\n", text, re.M | re.S).group(0)
    py38 = tmp_path / "python3"
    py38.write_text("#!/bin/bash\nexec %s -c 'import sys; sys.version_info = (3, 8, 18, "
                    "\"final\", 0); exec(sys.argv[2])' \"$@\"\n" % sys.executable)
    py38.chmod(0o755)
    prelude = ('say() { printf "[bootstrap] %s\\n" "$*"; }\n'
               'die() { printf "[bootstrap] ERROR: %s\\n" "$*" >&2; exit 1; }\n')

    def check(python):
        return subprocess.run(["bash", "-c", prelude + func.replace("/usr/bin/python3 -c",
                                                                    "%s -c" % python)
                               + "check_python"], capture_output=True, text=True)

    p = check(py38)
    assert p.returncode == 1, p
    assert "/usr/bin/python3 is Python 3.8; bootstrap needs >= 3.11" in p.stderr, p.stderr
    assert "docker/workstation.Dockerfile" in p.stderr
    p = check(sys.executable)
    assert p.returncode == 0 and "python: /usr/bin/python3 is Python 3.1" in p.stdout, p
