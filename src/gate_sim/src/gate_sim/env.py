"""``gate_sim/GateFlight-v0``: the paper's gate task as a gymnasium environment (one drone).

Observation and action layout: :mod:`gate_sim.spec`; one period: :mod:`gate_sim.sim_step`;
reward and outcomes (``info["outcome"]`` on the last step): :mod:`gate_sim.reward`.
``reset(options={"state": [8 values]})`` starts from a given state, else from a draw over the
start region, at rest.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from . import noise, spec
from .config import SimConfig
from .episode import check_action, check_state, episode_init
from .reward import OUTCOMES, step_outcome
from .sim_step import CommandDelay, EpisodeNoise, advance_period


def observation_space(config):
    """Box of the observation: bounds plus 1 m for position, [-pi, pi] for yaw, and twice the
    command limits for velocities (noise and overshoot stay well inside; a terminal step can
    leave the bounds by at most one step)."""
    b = config.bounds
    high_v = 2.0 * spec.ACTION_SCALE
    low = np.concatenate([b[:, 0] - 1.0, [-np.pi], -high_v]).astype(np.float32)
    high = np.concatenate([b[:, 1] + 1.0, [np.pi], high_v]).astype(np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


class GateFlightEnv(gym.Env):
    """Single-drone gate task.

    :param stochastic: the paper's stochastic model (tau drawn per episode, velocity and position
        noise); ignored when ``config`` is given.
    :param config: a :class:`gate_sim.config.SimConfig`; keyword ``overrides`` apply on top.
    :param render_mode: ``"rgb_array"`` (a frame per ``render()``), ``"human"`` (the paper's
        Ursina window, drawn at every reset and step, paced to ``render_fps``; needs the optional
        ursina package and a display) or None.
    :param renderer: rgb_array frames from ``"auto"`` (Ursina offscreen when installed and it
        starts headless, else the light top/side view of :mod:`gate_sim.render`), ``"ursina"``
        or ``"light"``; default ``$GATE_SIM_RENDERER``, else "auto" (:mod:`gate_sim.render_ursina`).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(self, stochastic=False, config=None, render_mode=None, renderer=None, **overrides):
        if config is None:
            config = SimConfig(stochastic=bool(stochastic))
        self.config = SimConfig.from_dict(overrides, base=config) if overrides else config
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                "render_mode must be one of %s, got %r"
                % (self.metadata["render_modes"], render_mode)
            )
        from .render_ursina import human_mode_usable, select_renderer

        self._renderer = select_renderer(render_mode, renderer)
        self.render_mode = render_mode
        # The class lists every mode; an instance lists the ones usable here ("human" needs
        # ursina and a display), so gymnasium's check_env also passes on a headless machine.
        if not human_mode_usable():
            self.metadata = dict(self.metadata, render_modes=["rgb_array"])
        self.observation_space = observation_space(self.config)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (spec.ACTION_DIM,), np.float32)
        self._state = np.zeros(spec.STATE_DIM)
        self._prev_cmd = np.zeros(4)
        self._a = self._b = self._tau = np.zeros(4)
        self._delay = CommandDelay(self.config.latency_steps_max)
        self._steps = 0
        self._over = True  # until the first reset
        self._noise = None
        self._bounds = self.config.bounds.tolist()
        self._trail = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        cfg = self.config
        states = (options or {}).get("state")
        if states is not None:  # refuse before touching np_random, so a bad call changes nothing
            states = check_state(states, 1)
        key = np.array([noise.key_from_generator(self.np_random)], dtype=np.uint64)
        s, a, b, tau, latency = episode_init(cfg, key, states)
        self._state = s[0]
        self._prev_cmd = self._state[4:8].copy()  # steady state at reset
        self._a, self._b, self._tau = a[0], b[0], tau[0]
        self._latency = int(latency[0])
        self._delay.start(self._latency, self._prev_cmd)
        self._steps = 0
        self._over = False
        self._noise = EpisodeNoise(cfg, key[0]) if cfg.stochastic else None
        self._trail = [self._state[:3].copy()]
        if self.render_mode == "human":
            self.render()
        info = {"tau": self._tau.copy(), "latency_steps": self._latency}
        return self._state.astype(np.float32), info

    def step(self, action):
        if self._over:
            raise RuntimeError(
                "the episode has ended (terminated or truncated): call reset() first")
        act = check_action(action)
        cfg = self.config
        k = self._steps = self._steps + 1
        vn, kick = (None, None) if self._noise is None else self._noise.at(k)
        advance_period(self._state, self._prev_cmd, self._a, self._b, spec.scale_action(act),
                       cfg.ts_s, self._delay, vn, kick)
        reward, outcome, terminated, truncated = step_outcome(
            self._state, k, cfg.max_episode_steps, self._bounds)
        info = {}
        if terminated or truncated:
            self._over = True
            info["outcome"] = OUTCOMES[outcome]
            info["tau"] = self._tau.copy()
        if self.render_mode is not None:
            self._trail.append(self._state[:3].copy())
            if self.render_mode == "human":
                self.render()
        obs = self._state.astype(np.float32)
        return obs, float(reward), bool(terminated), bool(truncated), info

    @property
    def state(self):
        """Copy of the current float64 state (gate frame)."""
        return self._state.copy()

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
