"""The workspace a test needs, imported or a failure that says how to get it.

``require("rospy")`` instead of ``pytest.importorskip("rospy")``: ROS, the catkin devel space
(the generated gate_sim.msg / gate_sim.srv, mavros_msgs) and the venv's requirements are part of
the workspace that ``make bootstrap`` builds, so a test that cannot import them fails (the summary
counts it) rather than skipping. Skips stay only for the optional extras (Ursina and
imageio-ffmpeg of requirements-render.txt, xvfb-run, hadolint, a Python 3.8 interpreter).
Kept Python 3.8-compatible.
"""
import importlib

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


def require(name):
    """``importlib.import_module(name)``; a test failure naming ``source scripts/env.sh`` when it
    cannot be imported."""
    try:
        return importlib.import_module(name)
    except ImportError as e:
        pytest.fail(message(name, e), pytrace=False)


def require_executable(name):
    """The path of a workspace executable (``rosmaster``, ``roslaunch``...), or a failure."""
    import shutil

    path = shutil.which(name)
    if path is None:
        pytest.fail(message("the executable %r" % name, "not on PATH"), pytrace=False)
    return path
