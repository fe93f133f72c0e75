"""``gate_sim/GateCourse-v0``: a race course of gates in order as a gymnasium environment.

``gymnasium.make("gate_sim/GateCourse-v0", course=FILE | NAME | "random:N",
observation="gate" | "gate+next", stochastic=..., config=SimConfig(...))``. One drone of
:class:`gate_sim.course_vec_env.VecGateCourse` (so both apply the same step, rules and reward);
the course contract is :mod:`gate_sim.course`, the reward and rules ``docs/course.md``.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from . import spec
from .course import COURSE_OUTCOMES, PROGRESS_WEIGHT_PER_M, VIRTUAL_GATE_DISTANCE_M
from .course_vec_env import VecGateCourse
from .episode import check_state


def course_observation_space(layout_dim, extent_m):
    """Box of a course observation: positions within the largest volume diagonal plus two
    virtual-gate distances and 1 m, yaw in [-pi, pi], velocities within twice the command
    limits (the gate-frame clamp rotated into another gate's frame stays inside)."""
    p = float(extent_m) + 2.0 * VIRTUAL_GATE_DISTANCE_M + 1.0
    high_v = 2.0 * spec.ACTION_SCALE
    low = [-p, -p, -p, -np.pi] + list(-high_v)
    high = [p, p, p, np.pi] + list(high_v)
    if layout_dim == 12:
        low += [-p, -p, -p, -np.pi]
        high += [p, p, p, np.pi]
    return gym.spaces.Box(np.array(low, np.float32), np.array(high, np.float32),
                          dtype=np.float32)


class GateCourseEnv(gym.Env):
    """One drone on a race course.

    :param course: a :class:`gate_sim.course.Course`, a shipped name, a YAML path or
        ``"random:N"`` (a new random course per reset, drawn from ``np_random``).
    :param observation: ``"gate"`` (8 values) or ``"gate+next"`` (12).
    :param stochastic: the paper's stochastic model; ignored when ``config`` is given.
    :param config: a :class:`gate_sim.config.SimConfig`; keyword ``overrides`` apply on top;
        ``max_episode_steps`` is the limit of steps without passing the target (timeout).
    :param progress_weight: reward progress weight, 1/m.

    ``reset(options={"course": ..., "state": [8 world values]})``: the course source from now
    on, and a start state (else the course's start, at rest). ``info``: ``target``,
    ``gates_passed``, ``n_gates``, ``course`` (name), ``passed`` (a gate passed in this step);
    ``outcome`` (a :data:`COURSE_OUTCOMES` name) on the last step.
    """

    metadata = {"render_modes": []}

    def __init__(self, course="random:5", observation="gate", stochastic=False, config=None,
                 progress_weight=PROGRESS_WEIGHT_PER_M, render_mode=None, **overrides):
        if render_mode is not None:
            raise ValueError("GateCourseEnv has no render modes, got %r" % (render_mode,))
        self.render_mode = None
        self._venv = VecGateCourse(1, course=course, observation=observation,
                                   stochastic=stochastic, config=config, autoreset=False,
                                   progress_weight=progress_weight, **overrides)
        self.config = self._venv.config
        self.obs_names = self._venv.obs_names
        self._extent = self._venv.max_extent_m
        self.observation_space = course_observation_space(self._venv.obs_dim, self._extent)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (spec.ACTION_DIM,), np.float32)
        self._over = True

    def _info(self):
        v = self._venv
        return {"target": int(v.target[0]), "gates_passed": int(v.gates_passed[0]),
                "n_gates": int(v.courses[0].n_gates), "course": v.courses[0].name}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        v = self._venv
        options = dict(options or {})
        state = options.get("state")
        if state is not None:  # refuse before touching np_random, so a bad call changes nothing
            options["state"] = check_state(state, 1)
        if options.get("course") is not None:
            sources = v._parse_sources(options["course"])
            extent = max(src.max_extent_m for src in sources)
            if extent > self._extent + 1e-9:
                raise ValueError(
                    "options['course']: its flight volume (diagonal %.1f m) is larger than the "
                    "one this env's observation space was made for (%.1f m); make a new env"
                    % (extent, self._extent))
            options["course"] = sources
        v._rngs = [self.np_random]
        v._needs_reset = False
        obs, _ = v.reset(options=options)
        self._over = False
        info = self._info()
        info.update(tau=v.tau[0].copy(), latency_steps=int(v.latency[0]))
        return obs[0], info

    def step(self, action):
        if self._over:
            raise RuntimeError(
                "the episode has ended (terminated or truncated): call reset() first")
        act = np.asarray(action, dtype=np.float64)
        if act.shape != (spec.ACTION_DIM,):
            raise ValueError("action must have shape (%d,), got %s" % (spec.ACTION_DIM, act.shape))
        obs, r, term, trunc, vinfo = self._venv.step(act.reshape(1, spec.ACTION_DIM))
        terminated, truncated = bool(term[0]), bool(trunc[0])
        info = self._info()
        info["target"] = int(vinfo["target"][0])
        info["gates_passed"] = int(vinfo["gates_passed"][0])
        info["passed"] = bool(vinfo["passed"][0])
        if terminated or truncated:
            self._over = True
            info["outcome"] = COURSE_OUTCOMES[int(vinfo["outcome"][0])]
        return obs[0], float(r[0]), terminated, truncated, info

    @property
    def world_state(self):
        """Copy of the current float64 world ENU state ``[x, y, z, yaw, vx, vy, vz, yaw_rate]``."""
        return self._venv.world_state[0].copy()

    @property
    def course(self):
        """The current episode's :class:`gate_sim.course.Course`."""
        return self._venv.courses[0]

    @property
    def target(self):
        return int(self._venv.target[0])

    @property
    def gates_passed(self):
        return int(self._venv.gates_passed[0])
