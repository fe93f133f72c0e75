"""Rendering: the light renderer, the Ursina scene (offscreen; the human window under Xvfb), and
the RViz view (gate.rviz, rviz.launch, the cmd_vel_marker relay); replay: tests/test_replay.py.

The Ursina parts are skipped where ursina is not installed (it is optional:
requirements-render.txt); the light renderer is always checked. The human-window test needs
``xvfb-run`` (Debian: apt-get install xvfb) and runs in a subprocess, since panda3d allows one
window or buffer per process and this process may already hold the offscreen one.
"""
import math
import os
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml
from workspace import require

from gate_sim.core import spec
from gate_sim.envs import render, render_ursina
from gate_sim.envs.env import GateFlightEnv

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = ROOT / "src" / "gate_bringup"
HAS_URSINA = render_ursina.available()
needs_ursina = pytest.mark.skipif(
    not HAS_URSINA,
    reason="ursina not installed (optional: pip install -r requirements-render.txt)")

#: A drone state well away from the gate (gate frame: x, y, z, yaw, velocities).
STATE = np.array([-6.0, 1.2, 0.6, 0.3, 0.0, 0.0, 0.0, 0.0])
#: A point inside the gate's right-hand post (y < 0), and inside its top bar.
GATE_POST = np.array([0.0, -(spec.GATE_HALF_M[1] - spec.GATE_WALL_M / 2), 0.0])
GATE_TOP_BAR = np.array([0.0, 0.0, spec.GATE_HALF_M[2] - spec.GATE_WALL_M / 2])


def _close(pixel, rgb, tol=2):
    return bool(np.all(np.abs(np.asarray(pixel, int) - np.asarray(rgb, int)) <= tol))


# -- light renderer (always) ------------------------------------------------------------------

def _light_panels(width=800, height=300, bounds=spec.BOUNDS_M):
    """The light renderer's two panels (same construction as render.render_rgb)."""
    return render.panels(np.zeros((height, width, 3), np.uint8), bounds)


def test_light_renderer_gate_and_drone_where_they_are():
    img = render.render_rgb(STATE)
    assert img.shape == (300, 800, 3) and img.dtype == np.uint8
    top, side = _light_panels()
    # top view (x, y): the post; side view (x, z): the top bar; both maroon
    col, row = top.px(GATE_POST[0], GATE_POST[1])
    assert tuple(img[int(row), int(col)]) == render.MAROON
    col, row = side.px(GATE_TOP_BAR[0], GATE_TOP_BAR[2])
    assert tuple(img[int(row), int(col)]) == render.MAROON
    # the opening is not maroon (the gate centre)
    col, row = side.px(0.0, 0.0)
    assert tuple(img[int(row), int(col)]) != render.MAROON
    # the drone, blue, in both views
    col, row = top.px(STATE[0], STATE[1])
    assert tuple(img[int(row), int(col)]) == render.BLUE
    col, row = side.px(STATE[0], STATE[2])
    assert tuple(img[int(row), int(col)]) == render.BLUE


def test_env_light_renderer_and_renderer_choice():
    env = GateFlightEnv(render_mode="rgb_array", renderer="light")
    env.reset(seed=0, options={"state": STATE})
    img = env.render()
    np.testing.assert_array_equal(
        img, render.render_rgb(STATE, env.config.bounds, trail=np.array([STATE[:3]])))
    with pytest.raises(ValueError, match="renderer"):
        GateFlightEnv(render_mode="rgb_array", renderer="opengl")
    with pytest.raises(ValueError, match="human"):
        GateFlightEnv(render_mode="human", renderer="light")
    assert "human" in GateFlightEnv.metadata["render_modes"]


def test_human_mode_errors_are_clear(monkeypatch):
    monkeypatch.setattr(render_ursina, "available", lambda: False)
    with pytest.raises(ImportError, match="pip install"):
        GateFlightEnv(render_mode="human")
    with pytest.raises(ImportError, match="pip install"):
        GateFlightEnv(render_mode="rgb_array", renderer="ursina")
    # without ursina, rgb_array ("auto") is the light renderer, silently
    env = GateFlightEnv(render_mode="rgb_array", renderer="auto")
    monkeypatch.setattr(render_ursina, "_SCENE", None)
    monkeypatch.setattr(render_ursina, "_OFFSCREEN_FAILED", None)
    env.reset(seed=0)
    assert env.render().shape == (300, 800, 3)
    monkeypatch.setattr(render_ursina, "available", lambda: True)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform.startswith("linux"):
        with pytest.raises(RuntimeError, match="display"):
            GateFlightEnv(render_mode="human")
        # a headless instance does not advertise "human" (gymnasium's check_env then passes)
        assert GateFlightEnv().metadata["render_modes"] == ["rgb_array"]


# -- Ursina scene (offscreen, in this process) -------------------------------------------------

def test_scene_coordinates():
    # gate frame (x fwd, y left, z up) -> Ursina (X right, Y up, Z fwd)
    np.testing.assert_array_equal(render_ursina.gate_to_scene([1.0, 2.0, 3.0]), [-2.0, 3.0, 1.0])
    np.testing.assert_array_equal(render_ursina.gate_size_to_scene([0.15, 1.8, 1.22]),
                                  [1.8, 1.22, 0.15])
    assert render_ursina.gate_yaw_to_scene_deg(math.pi / 2) == pytest.approx(-90.0)


@needs_ursina
def test_ursina_frame_gate_and_drone_where_they_are():
    env = GateFlightEnv(render_mode="rgb_array", renderer="ursina")
    env.reset(seed=0, options={"state": STATE})
    img = env.render()
    scene = render_ursina.get_scene(offscreen=True)
    h, w = img.shape[:2]
    assert img.dtype == np.uint8 and img.ndim == 3 and w >= 320 and h >= 240

    def pixel(p):
        px = scene.project(p)
        assert px is not None, "%s is not in view" % (p,)
        col, row = px
        assert 0 <= col < w and 0 <= row < h
        return img[int(row), int(col)]

    assert _close(pixel(STATE[:3]), render.BLUE), pixel(STATE[:3])
    assert _close(pixel(GATE_POST), render.MAROON), pixel(GATE_POST)
    assert _close(pixel(GATE_TOP_BAR), render.MAROON), pixel(GATE_TOP_BAR)
    assert not _close(pixel(np.zeros(3)), render.MAROON)  # the opening
    # the gate is in the central region of the view, the drone to its left (y > 0 is left)
    maroon = np.all(np.abs(img.astype(int) - render.MAROON) <= 2, axis=-1)
    rows, cols = np.nonzero(maroon)
    assert maroon.sum() > 100
    assert w * 0.3 < cols.mean() < w * 0.7 and h * 0.15 < rows.mean() < h * 0.6
    assert scene.project(STATE[:3])[0] < cols.mean()
    # a green floor and grey walls
    assert np.any(np.all(np.abs(img.astype(int) - render.GREEN) <= 2, axis=-1))
    assert np.any(np.all(np.abs(img.astype(int) - render.GREY) <= 2, axis=-1))


@needs_ursina
def test_ursina_drone_follows_state_and_yaw():
    env = GateFlightEnv(render_mode="rgb_array", renderer="ursina")
    state = STATE.copy()
    state[3] = math.pi / 2  # facing +y (left)
    env.reset(seed=0, options={"state": state})
    env.render()
    scene = render_ursina.get_scene(offscreen=True)
    nose = scene.drone.children[0].world_position
    centre = scene.drone.world_position
    d = np.array([nose[0] - centre[0], nose[1] - centre[1], nose[2] - centre[2]])
    # Ursina (X right, Y up, Z fwd) -> gate frame: x = Z, y = -X, z = Y
    d_gate = np.array([d[2], -d[0], d[1]])
    assert d_gate[1] > 0.2 and abs(d_gate[0]) < 1e-6 and abs(d_gate[2]) < 1e-6
    # a later state moves the drone
    env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
    img = env.render()
    assert _close(img[tuple(int(v) for v in scene.project(env.state[:3])[::-1])], render.BLUE)


@needs_ursina
@pytest.mark.skipif(shutil.which("xvfb-run") is None,
                    reason="xvfb-run not installed (apt-get install xvfb): no display for the "
                           "human window")
def test_human_window_under_xvfb():
    code = textwrap.dedent("""
        import numpy as np
        from gate_sim.envs.env import GateFlightEnv
        from gate_sim.envs import render, render_ursina
        env = GateFlightEnv(render_mode="human")
        env.reset(seed=0)
        for _ in range(5):
            env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
        assert env.render() is None
        scene = render_ursina.get_scene(offscreen=False)
        assert not scene.offscreen
        img = scene.grab()
        maroon = np.all(np.abs(img.astype(int) - render.MAROON) <= 2, axis=-1).sum()
        blue = np.all(np.abs(img.astype(int) - render.BLUE) <= 2, axis=-1).sum()
        print("HUMAN_OK", img.shape, maroon, blue)
        assert maroon > 100 and blue > 10
    """)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run(["xvfb-run", "-a", sys.executable, "-c", code], env=env, timeout=120,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.returncode == 0 and "HUMAN_OK" in proc.stdout, proc.stdout[-3000:]


# -- RViz ----------------------------------------------------------------------------------------

def _rviz_topics(doc):
    return {d.get("Topic") or d.get("Marker Topic"): d["Class"]
            for d in doc["Visualization Manager"]["Displays"]
            if d.get("Topic") or d.get("Marker Topic")}


def _launch_default(launch, arg):
    for a in ET.parse(launch).getroot().iter("arg"):
        if a.get("name") == arg:
            return a.get("default")
    raise KeyError(arg)


def test_rviz_config_parses_and_shows_the_topics():
    doc = yaml.safe_load((BRINGUP / "rviz" / "gate.rviz").read_text())
    assert doc["Visualization Manager"]["Global Options"]["Fixed Frame"] == "world"
    topics = _rviz_topics(doc)
    # the markers of the gate_sim node (its name in gate_sim.launch), the mocap pose, the arrow
    sim_node = _launch_default(BRINGUP / "launch" / "gate_sim.launch", "node_name")
    assert topics["/%s/markers" % sim_node] == "rviz/MarkerArray"
    assert topics["/vrpn_client_node/drone/pose"] == "rviz/Pose"
    relay = [n for n in ET.parse(BRINGUP / "launch" / "rviz.launch").getroot().iter("node")
             if n.get("type") == "cmd_vel_marker"][0]
    assert topics["/%s/marker" % relay.get("name")] == "rviz/Marker"


def test_rviz_launch_static_checks():
    require("roslaunch")
    import roslaunch.config
    import roslaunch.rlutil
    import roslaunch.xmlloader

    launch = BRINGUP / "launch" / "rviz.launch"
    cfg = roslaunch.config.ROSLaunchConfig()
    roslaunch.xmlloader.XmlLoader().load(str(launch), cfg, argv=["body:=quad"], verbose=False)
    nodes = {(n.package, n.type): n for n in cfg.nodes}
    rviz = nodes[("rviz", "rviz")]
    config = rviz.args.split("-d", 1)[1].strip()
    assert Path(config).resolve() == (BRINGUP / "rviz" / "gate.rviz").resolve()
    assert ("gate_bringup", "cmd_vel_marker") in nodes
    assert cfg.params["/cmd_vel_marker/body"].value == "quad"
    cfg2 = roslaunch.config.ROSLaunchConfig()
    roslaunch.xmlloader.XmlLoader().load(str(launch), cfg2, argv=["cmd_vel_marker:=false"],
                                         verbose=False)
    assert [n.type for n in cfg2.nodes] == ["rviz"]
    # roslaunch-check: only RViz itself may be reported (not installed on headless machines,
    # and deliberately not a package.xml dependency: the vehicle image stays without it)
    err = roslaunch.rlutil.check_roslaunch(str(launch))
    if err:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        unexpected = [ln for ln in lines if "rviz" not in ln and not ln.startswith("ROS path")]
        assert not unexpected, err


def test_cmd_vel_marker_arrow():
    require("visualization_msgs.msg")
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from visualization_msgs.msg import Marker

    from gate_policy.cmd_vel_marker import make_marker

    assert os.access(BRINGUP / "scripts" / "cmd_vel_marker", os.X_OK)
    assert "scripts/cmd_vel_marker" in (BRINGUP / "CMakeLists.txt").read_text()
    pose, twist = PoseStamped(), TwistStamped()
    pose.header.frame_id = "world"
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = -5.0, 1.0, 1.5
    twist.twist.linear.x, twist.twist.linear.z = 2.0, -0.5
    m = make_marker(pose, twist, scale=0.5)
    assert m.type == Marker.ARROW and m.action == Marker.ADD and m.header.frame_id == "world"
    (a, b) = m.points
    assert (a.x, a.y, a.z) == (-5.0, 1.0, 1.5)
    assert (b.x, b.y, b.z) == pytest.approx((-4.0, 1.0, 1.25))
    twist.twist.linear.x = twist.twist.linear.z = 0.0
    assert make_marker(pose, twist).action == Marker.DELETE
