"""Ursina (panda3d) scene of the gate task, as in the paper's figure: the ``human`` render mode and
offscreen ``rgb_array`` frames (optional dependency, ``requirements-render.txt``).

Built in the gate frame; a point ``(x, y, z)`` is Ursina ``(-y, z, x)`` (:func:`gate_to_scene`).
One panda3d ``ShowBase`` per process, so one scene (:func:`get_scene`) shared by every env;
offscreen uses the software renderer ``p3tinydisplay``, the window needs a display (or xvfb-run).
"""
from __future__ import annotations

import contextlib
import importlib.util
import io
import math
import os
import sys
import time

import numpy as np

from ..core import spec
from .render import BLUE, GREEN, GREY, MAROON, TRAIL

#: How to install the optional dependency (quoted in error messages).
INSTALL_HINT = "pip install -r requirements-render.txt (or: pip install ursina)"

#: Default frame sizes (width, height) in pixels.
OFFSCREEN_SIZE = (640, 480)
WINDOW_SIZE = (960, 720)

#: Extra colours of the scene (RGB 0-255).
SKY = (215, 230, 245)
SIDE_WALL = (175, 175, 175)  # a lighter grey than the far wall (GREY), so the corners read
FLOOR_LINES = (45, 130, 45)
NOSE = (20, 20, 60)  # front marker of the drone (heading)

#: Camera (gate frame, metres): behind the start region, above, looking down the arena.
CAMERA_POSITION = (-15.0, 0.0, 4.5)
CAMERA_TARGET = (-3.5, 0.0, -0.5)
CAMERA_FOV_DEG = 60.0  # horizontal


def available():
    """True when ursina can be imported (it is not imported here)."""
    return importlib.util.find_spec("ursina") is not None


def require():
    """Raise a clear ImportError when ursina is not installed."""
    if not available():
        raise ImportError("the Ursina render mode needs the optional package ursina: "
                          + INSTALL_HINT)


def display_available():
    """Whether an onscreen window can be opened (Linux: ``DISPLAY`` or ``WAYLAND_DISPLAY`` set)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def human_mode_usable():
    """Whether ``render_mode="human"`` can work here: ursina installed and a display present."""
    return available() and display_available()


def gate_to_scene(p):
    """Gate-frame point(s) ``(..., 3)`` (x fwd, y left, z up) to Ursina ``(X right, Y up,
    Z fwd)``."""
    p = np.asarray(p, dtype=np.float64)
    return np.stack([-p[..., 1], p[..., 2], p[..., 0]], axis=-1)


def gate_size_to_scene(size):
    """Box size (dx, dy, dz) in the gate frame to an Ursina scale (sx, sy, sz)."""
    s = np.asarray(size, dtype=np.float64)
    return np.array([s[1], s[2], s[0]])


def gate_yaw_to_scene_deg(yaw):
    """Gate-frame yaw (rad, counter-clockwise from above) to Ursina ``rotation_y`` (degrees)."""
    return -math.degrees(float(yaw))


def _colour(rgb):
    """An Ursina colour whose pixels come out as exactly ``rgb`` (0-255): panda3d's software
    renderer truncates ``c / 255 * 255`` (30 -> 29), so a quarter level is added, which rounding
    (GPU) and truncating (software) renderers both map back to ``c``."""
    from ursina import color

    r, g, b = ((c + 0.25) / 255.0 for c in rgb)
    return color.rgba(r, g, b, 1.0)


class UrsinaScene:
    """The gate-task scene in one Ursina app. Use :func:`get_scene`, not this constructor.

    :param offscreen: render into an offscreen buffer (software renderer, no display needed)
        instead of opening a window.
    :param size: frame size (width, height) in pixels.
    :param fps: human mode: frames per second the window is paced to (0: no pacing).
    """

    def __init__(self, offscreen=True, size=None, fps=1.0 / spec.TS_S):
        require()
        self.offscreen = bool(offscreen)
        self.size = tuple(int(v) for v in (size or (OFFSCREEN_SIZE if offscreen else WINDOW_SIZE)))
        self.fps = float(fps)
        self._last_show = 0.0
        from panda3d.core import loadPrcFileData

        prc = ["audio-library-name null", "notify-level error", "sync-video false",
               "win-size %d %d" % self.size]
        if self.offscreen:
            # panda3d's software renderer: works without a GPU or an X display
            prc.append("load-display p3tinydisplay")
        loadPrcFileData("gate_sim.envs.render_ursina", "\n".join(prc))
        # ursina prints monitor / asset-folder notes on import and start-up: keep them quiet
        with contextlib.redirect_stdout(io.StringIO()):
            import ursina
            from ursina import Entity, Ursina, camera, window

            try:
                self.app = Ursina(
                    title="gate_sim", size=self.size, vsync=False, borderless=False,
                    window_type="offscreen" if self.offscreen else "onscreen",
                    development_mode=False, editor_ui_enabled=False)
            except Exception as e:  # panda3d raises a bare Exception when no window opens
                raise RuntimeError(
                    "Ursina could not open %s (%s): %s"
                    % ("an offscreen buffer" if self.offscreen else "a window",
                       "software renderer p3tinydisplay" if self.offscreen else
                       "is DISPLAY set? try xvfb-run", e)) from e
        self._ursina = ursina
        self._Entity = Entity
        window.color = _colour(SKY)
        camera.fov = CAMERA_FOV_DEG
        camera.position = tuple(gate_to_scene(CAMERA_POSITION))
        camera.look_at(tuple(gate_to_scene(CAMERA_TARGET)))
        self._bounds = None
        self._static = []
        self._trail_entity = None
        self._trail_len = -1
        E = Entity
        self.drone = E(model="cube", color=_colour(BLUE),
                       scale=tuple(gate_size_to_scene(spec.DRONE_BOX_M)))
        # heading marker on the drone's front face (child: moves and yaws with it)
        E(parent=self.drone, model="cube", color=_colour(NOSE), position=(0.0, 0.0, 0.55),
          scale=(0.3, 0.6, 0.1))
        self._build_gate()

    # -- static geometry --------------------------------------------------------------------
    def _box(self, centre_gate, size_gate, rgb):
        e = self._Entity(model="cube", color=_colour(rgb),
                         position=tuple(gate_to_scene(centre_gate)),
                         scale=tuple(gate_size_to_scene(size_gate)))
        return e

    def _build_gate(self):
        """The gate frame: four bars (posts, top and bottom bars) around the opening, at the
        origin."""
        gh, wall = spec.GATE_HALF_M, spec.GATE_WALL_M
        depth, width, height = spec.GATE_BOX_M
        self.gate = []
        for sgn in (-1.0, 1.0):
            # side posts (full height) and top / bottom bars (between the posts)
            self.gate.append(self._box((0.0, sgn * (gh[1] - wall / 2), 0.0),
                                       (depth, wall, height), MAROON))
            self.gate.append(self._box((0.0, 0.0, sgn * (gh[2] - wall / 2)),
                                       (depth, width - 2 * wall, wall), MAROON))

    def _build_bounds(self, bounds):
        from ursina import Grid, destroy

        for e in self._static:
            destroy(e)
        b = np.asarray(bounds, dtype=np.float64)
        (x0, x1), (y0, y1), (z0, z1) = b
        lx, ly, lz = x1 - x0, y1 - y0, z1 - z0
        cx, cy, cz = (x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2
        t = 0.05  # wall thickness, outside the bounds
        self._static = [
            # green floor at the ground height (its top face at z0)
            self._box((cx, cy, z0 - t / 2), (lx, ly, t), GREEN),
            # grey walls: both sides and the far end (the near end stays open for the camera)
            self._box((cx, y0 - t / 2, cz), (lx, t, lz), SIDE_WALL),
            self._box((cx, y1 + t / 2, cz), (lx, t, lz), SIDE_WALL),
            self._box((x1 + t / 2, cy, cz), (t, ly, lz), GREY),
        ]
        # 1 m grid on the floor
        grid = self._Entity(model=Grid(int(round(ly)), int(round(lx))), color=_colour(FLOOR_LINES),
                            position=tuple(gate_to_scene((cx, cy, z0 + 0.005))),
                            rotation_x=90, scale=(ly, lx, 1.0))
        self._static.append(grid)
        self._bounds = b.copy()

    # -- per frame ----------------------------------------------------------------------------
    def update(self, state, bounds=spec.BOUNDS_M, trail=None):
        """Move the drone to ``state`` (gate frame); rebuild walls/floor if ``bounds`` changed."""
        b = np.asarray(bounds, dtype=np.float64)
        if (self._bounds is None or self._bounds.shape != b.shape
                or not np.array_equal(self._bounds, b)):
            self._build_bounds(b)
        s = np.asarray(state, dtype=np.float64)
        self.drone.position = tuple(gate_to_scene(s[:3]))
        self.drone.rotation_y = gate_yaw_to_scene_deg(s[3])
        self._update_trail(trail)

    def _update_trail(self, trail):
        from ursina import Mesh, destroy

        n = 0 if trail is None else len(trail)
        if n == self._trail_len:
            return
        if self._trail_entity is not None:
            destroy(self._trail_entity)
            self._trail_entity = None
        self._trail_len = n
        if n > 1:
            pts = [tuple(p) for p in gate_to_scene(np.asarray(trail, dtype=np.float64)[:, :3])]
            self._trail_entity = self._Entity(
                model=Mesh(vertices=pts, mode="line", thickness=2), color=_colour(TRAIL))

    def draw(self):
        """Render one frame (offscreen: into the buffer; human: to the window, paced to fps)."""
        if not self.offscreen and self.fps > 0:
            wait = self._last_show + 1.0 / self.fps - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            self._last_show = time.perf_counter()
        self.app.step()

    def grab(self):
        """The last drawn frame as an (height, width, 3) uint8 RGB array."""
        tex = self.app.win.getScreenshot()
        if tex is None:
            raise RuntimeError("Ursina: no frame to grab (draw() first)")
        w, h = tex.getXSize(), tex.getYSize()
        data = tex.getRamImageAs("RGB")
        # panda3d images start at the bottom row
        return np.frombuffer(bytes(data), dtype=np.uint8).reshape(h, w, 3)[::-1].copy()

    def frame(self, state, bounds=spec.BOUNDS_M, trail=None):
        """update + draw + grab: the rgb_array frame of ``state``."""
        self.update(state, bounds, trail)
        self.draw()
        return self.grab()

    def project(self, p_gate):
        """Pixel ``(col, row)`` of a gate-frame point in the current frame; None if behind the
        camera or outside the image."""
        from panda3d.core import Point2, Point3

        X, Y, Z = (float(v) for v in gate_to_scene(p_gate))
        base = self.app
        p_cam = base.cam.getRelativePoint(self._ursina.scene, Point3(X, Y, Z))
        film = Point2()
        if not base.camLens.project(p_cam, film):
            return None
        w, h = base.win.getXSize(), base.win.getYSize()
        return (film.x + 1.0) / 2.0 * w, (1.0 - film.y) / 2.0 * h


#: Renderer choices for ``GateFlightEnv(renderer=...)`` (default: ``$GATE_SIM_RENDERER``, else
#: "auto"): "auto" = Ursina offscreen for rgb_array when it is installed and starts headless, else
#: the light numpy renderer; "ursina" = Ursina or an error; "light" = the numpy renderer only.
RENDERERS = ("auto", "ursina", "light")
RENDERER_ENV = "GATE_SIM_RENDERER"


def select_renderer(render_mode, renderer=None):
    """Check an env's ``render_mode`` / ``renderer`` pair; return the renderer choice.

    :raises ValueError: unknown renderer, or human mode with the light renderer.
    :raises ImportError: human mode (or renderer "ursina") without ursina installed.
    :raises RuntimeError: human mode on Linux without a display.
    """
    if render_mode is None:
        return None
    choice = renderer if renderer is not None else (os.environ.get(RENDERER_ENV) or "auto")
    if choice not in RENDERERS:
        raise ValueError("renderer must be one of %s, got %r" % (RENDERERS, choice))
    if render_mode == "human":
        if choice == "light":
            raise ValueError(
                "render_mode='human' draws with Ursina; renderer='light' has no window")
        try:
            require()
        except ImportError as e:
            raise ImportError("render_mode='human' needs the optional package ursina: "
                              + INSTALL_HINT) from e
        if not display_available():
            raise RuntimeError("render_mode='human' needs a display: DISPLAY is not set (run "
                               "under xvfb-run, or use render_mode='rgb_array')")
        return "ursina"
    if choice == "ursina":
        require()
    return choice


_SCENE = None
_OFFSCREEN_FAILED = None  # why the "auto" offscreen scene could not start (then: light renderer)


def get_scene(offscreen=True, size=None):
    """The process's scene, made on first use.

    An onscreen (human) scene also serves offscreen requests (frames are grabbed from its
    window); an offscreen scene cannot become a window: asking for one then raises RuntimeError.
    ``size`` is used only when the scene is made.
    """
    global _SCENE
    if _SCENE is None:
        _SCENE = UrsinaScene(offscreen=offscreen, size=size)
    elif not offscreen and _SCENE.offscreen:
        raise RuntimeError(
            "this process already renders with an offscreen Ursina scene (rgb_array); panda3d "
            "allows one per process, so render_mode='human' needs its own process")
    return _SCENE


def offscreen_scene(required=False):
    """The scene for rgb_array frames, or None when Ursina is missing or cannot start headless
    (then the caller uses the light renderer; if Ursina is installed but fails, a warning says
    why, once per process).

    :param required: raise instead of returning None.
    """
    global _OFFSCREEN_FAILED
    if _SCENE is not None:
        return _SCENE
    if _OFFSCREEN_FAILED is None:
        if not available():
            _OFFSCREEN_FAILED = "ursina is not installed (%s)" % INSTALL_HINT
        else:
            try:
                return get_scene(offscreen=True)
            except Exception as e:  # a broken panda3d install, no software renderer, ...
                _OFFSCREEN_FAILED = ("Ursina could not start offscreen: %s: %s"
                                     % (type(e).__name__, e))
        if not required and available():  # not installed: the light renderer, silently
            import warnings

            warnings.warn("gate_sim rgb_array: %s; using the light renderer (gate_sim.envs.render)"
                          % _OFFSCREEN_FAILED, RuntimeWarning, stacklevel=3)
    if required:
        raise RuntimeError("renderer='ursina': " + _OFFSCREEN_FAILED)
    return None


def render_rgb_ursina(state, bounds=spec.BOUNDS_M, trail=None):
    """An rgb_array frame of ``state`` (gate frame) from the process's Ursina scene."""
    return offscreen_scene(required=True).frame(state, bounds, trail)
