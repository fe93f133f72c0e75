"""The workspace a test needs, imported or a failure that says how to get it.

``require("rospy")`` instead of ``pytest.importorskip("rospy")``: ROS, the catkin devel space
(the generated gate_sim.msg / gate_sim.srv, mavros_msgs) and the venv's requirements are part of
the workspace that ``make bootstrap`` builds, so a test that cannot import them fails (the summary
counts it) rather than skipping. Skips stay only for the optional extras (Ursina and
imageio-ffmpeg of requirements-render.txt, xvfb-run, hadolint, a Python 3.8 interpreter).
Kept Python 3.8-compatible.
"""
import importlib
import os

import pytest

#: top-level names of the workspace (ours, ROS's, requirements.txt's): an ImportError of one of
#: them in a test module is a workspace that is not built or not sourced (conftest.py says so).
WORKSPACE_MODULES = (
    "gate_sim", "gate_policy", "gate_td3", "gate_bringup", "mavros_msgs", "rospy", "rosbag",
    "roslaunch", "rostest", "rosgraph", "rosmaster", "genpy", "catkin_pkg", "std_msgs",
    "geometry_msgs", "sensor_msgs", "visualization_msgs", "torch", "gymnasium", "yaml", "ray",
    "ai_edge_litert", "litert_torch", "matplotlib",
)

HOW = ("build the workspace (make bootstrap, i.e. scripts/bootstrap.sh) and run the tests inside "
       "`source scripts/env.sh`")


def message(what, error):
    return "%s is not importable (%s): %s" % (what, error, HOW)


#: set by tests/test_python38.py for its run of tests/core under the bare Python 3.8 venv
#: (numpy, pytest, PyYAML: the vehicle side without ROS), where require() skips instead
BARE_VEHICLE_ENV = "GATE_TESTS_BARE_VEHICLE_PY38"


def require(name):
    """``importlib.import_module(name)``; a test failure naming ``source scripts/env.sh`` when it
    cannot be imported (a skip only in tests/test_python38.py's bare Python 3.8 venv)."""
    try:
        return importlib.import_module(name)
    except ImportError as e:
        if os.environ.get(BARE_VEHICLE_ENV) == "1":
            pytest.skip("%s is not in the bare Python 3.8 venv (%s)" % (name, e),
                        allow_module_level=True)
        pytest.fail(message(name, e), pytrace=False)


def require_executable(name):
    """The path of a workspace executable (``rosmaster``, ``roslaunch``...), or a failure."""
    import shutil

    path = shutil.which(name)
    if path is None:
        pytest.fail(message("the executable %r" % name, "not on PATH"), pytrace=False)
    return path


# -- test venvs built with pip (.venv-tflite, .venv38) -------------------------------------------

#: what pip prints when it cannot reach an index, or the index has no such version
OFFLINE_MARKERS = ("No matching distribution found", "Could not find a version that satisfies",
                   "Failed to establish a new connection", "Temporary failure in name resolution",
                   "Name or service not known", "Network is unreachable", "Read timed out",
                   "ProxyError", "ConnectionError", "Max retries exceeded")

#: lines for the end of the test summary (conftest.py prints them): which Python and packages a
#: test venv was built with
SUMMARY_LINES = []


def venv_build_failed(venv, cmd, output, how):
    """Fail a test whose venv (``venv``, built with pip) could not be built, saying whether pip
    could not download (offline) and how to build it by hand (``how``: shell lines)."""
    offline = any(m in output for m in OFFLINE_MARKERS)
    head = ("%s cannot be built offline: pip could not download its packages (no network, or no "
            "index or wheel folder that has them)" % venv) if offline else \
        "building %s failed" % venv
    pytest.fail("%s, at `%s`.\nBuild it where pip reaches PyPI, or with PIP_INDEX_URL / "
                "PIP_FIND_LINKS naming a mirror or a folder of the wheels, then rerun the tests "
                "(a venv with the right versions is used as it is):\n    %s\npip said:\n%s"
                % (head, " ".join(str(c) for c in cmd), "\n    ".join(how), output[-4000:]),
                pytrace=False)
