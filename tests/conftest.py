"""Make src/*/src importable without sourcing devel/setup.bash.

Appended, not prepended: when the devel space is sourced its ``gate_sim`` (which adds the
generated ``gate_sim.msg``/``gate_sim.srv``) wins. Kept Python 3.8-compatible.
"""
import sys
from pathlib import Path

for _src in sorted((Path(__file__).resolve().parents[1] / "src").glob("*/src")):
    if str(_src) not in sys.path:
        sys.path.append(str(_src))


#: test modules that could not import the workspace: [(nodeid, missing module)]
_WORKSPACE_MISSING = []


def pytest_collectreport(report):
    """A test module whose import fails on a workspace module (not built, not sourced) is a
    collection error, which fails the run; note it, so the summary says what to do."""
    import re

    from workspace import WORKSPACE_MODULES

    if not report.failed:
        return
    m = re.search(r"No module named '([\w.]+)'", str(report.longrepr))
    if m and m.group(1).split(".")[0] in WORKSPACE_MODULES:
        _WORKSPACE_MISSING.append((report.nodeid, m.group(1)))


def pytest_terminal_summary(terminalreporter):
    """Say which Python 3.8 check of the vehicle-side code ran (tests/test_python38.py), and
    which test modules failed for want of the workspace."""
    import importlib.util

    from workspace import HOW, SUMMARY_LINES

    for line in SUMMARY_LINES:
        terminalreporter.write_line(line)
    for nodeid, name in _WORKSPACE_MISSING:
        terminalreporter.write_line("FAILED (workspace): %s cannot import %s: %s"
                                    % (nodeid, name, HOW), red=True)

    spec = importlib.util.spec_from_file_location(
        "_py38", str(Path(__file__).parent / "test_python38.py"))
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except Exception as e:  # pytest missing pieces etc.: say so rather than hide it
        terminalreporter.write_line("python3.8 check: unknown (%s)" % e)
        return
    if mod.PYTHON38:
        line = "static (vermin) + runtime with %s" % mod.PYTHON38
    else:
        line = "static only (vermin); no Python 3.8 interpreter found"
    terminalreporter.write_line("python3.8 check of gate_sim / gate_policy: " + line)


# The repository root, for the top-level ``benchmarks`` package (tests/test_benchmarks.py).
_root = str(Path(__file__).resolve().parents[1])
if _root not in sys.path:
    sys.path.append(_root)
