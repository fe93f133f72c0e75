"""``gate_sim/GateFlight-v0``: the paper's gate task as a gymnasium environment (one drone), a
configuration of :class:`gate_sim.envs.course_env.GateCourseEnv`: the one-gate course ``"paper"`` in
the gate frame (:func:`gate_sim.course.paper_course`) with :data:`gate_sim.course.PAPER_RULES`.

Observation and action layout: :mod:`gate_sim.core.spec`; one period: :mod:`gate_sim.core.sim_step`;
reward and outcomes (``info["outcome"]`` on the last step): :mod:`gate_sim.course` (Algorithm 1).
``reset(options={"state": [8 values]})`` starts from a given state, else from a draw over the
start region, at rest. The paper's scene renders (:mod:`gate_sim.envs.render`,
:mod:`gate_sim.envs.render_ursina`).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from ..core import spec
from ..core.course_rules import PAPER_RULES
from .course_env import GateCourseEnv


def observation_space(config):
    """Box of the observation: bounds plus 1 m for position, [-pi, pi] for yaw, and twice the
    command limits for velocities (noise and overshoot stay well inside; a terminal step can
    leave the bounds by at most one step)."""
    b = config.bounds
    high_v = 2.0 * spec.ACTION_SCALE
    low = np.concatenate([b[:, 0] - 1.0, [-np.pi], -high_v]).astype(np.float32)
    high = np.concatenate([b[:, 1] + 1.0, [np.pi], high_v]).astype(np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


class GateFlightEnv(GateCourseEnv):
    """Single-drone gate task (the paper's): its spaces, info keys (``tau`` and
    ``latency_steps`` at a reset, ``outcome`` and ``tau`` at the end) and rendering.

    :param stochastic: the paper's stochastic model (tau drawn per episode, velocity and position
        noise); ignored when ``config`` is given.
    :param config: a :class:`gate_sim.config.SimConfig`; keyword ``overrides`` apply on top.
    :param render_mode: ``"rgb_array"`` (a frame per ``render()``), ``"human"`` (the paper's
        Ursina window, drawn at every reset and step, paced to ``render_fps``; needs the optional
        ursina package and a display) or None.
    :param renderer: rgb_array frames from ``"auto"`` (Ursina offscreen when installed and it
        starts headless, else the light top/side view of :mod:`gate_sim.envs.render`), ``"ursina"``
        or ``"light"``; default ``$GATE_SIM_RENDERER``, else "auto" (:mod:`gate_sim.render_ursina`).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(self, stochastic=False, config=None, render_mode=None, renderer=None, **overrides):
        super().__init__(course="paper", observation="gate", stochastic=stochastic, config=config,
                         render_mode=render_mode, rules=PAPER_RULES, **overrides)
        from .render_ursina import human_mode_usable, select_renderer

        self._renderer = select_renderer(render_mode, renderer)
        # The class lists every mode; an instance lists the ones usable here ("human" needs
        # ursina and a display), so gymnasium's check_env also passes on a headless machine.
        if not human_mode_usable():
            self.metadata = dict(self.metadata, render_modes=["rgb_array"])
        self.observation_space = observation_space(self.config)
        self._trail = []

    def _info(self, passed=None):
        return {}

    def _on_reset(self):
        self._trail = [self._state[:3].copy()]
        if self.render_mode == "human":
            self.render()

    def _on_step(self):
        if self.render_mode is not None:
            self._trail.append(self._state[:3].copy())
            if self.render_mode == "human":
                self.render()

    def render(self):
        if self.render_mode is None:
            return None
        trail = np.array(self._trail)
        if self.render_mode == "human":  # draws the window; returns None (gymnasium convention)
            from .render_ursina import get_scene

            scene = get_scene(offscreen=False)
            scene.update(self._state, self.config.bounds, trail)
            scene.draw()
            return None
        if self._renderer != "light":
            from .render_ursina import offscreen_scene

            scene = offscreen_scene(required=self._renderer == "ursina")
            if scene is not None:
                return scene.frame(self._state, self.config.bounds, trail)
        from .render import render_rgb

        return render_rgb(self._state, self.config.bounds, trail=trail)
