"""Bookkeeping shared by the vectorised simulators (N drones in one numpy call).

:class:`VecDrones` holds what :class:`gate_sim.vec_env.VecGateFlight` (one gate) and
:class:`gate_sim.course_vec_env.VecGateCourse` (race courses) have in common: the
component-first (8, N) state and lag arrays, the command delay, one generator per drone, per-drone
seeds, the reset / action-repeat / same-step autoreset rules. The subclasses give the episode start
(``_begin``), the observation and one simulated period (``_substep``). Module docs of both
subclasses; docs/course.md.
"""
from __future__ import annotations

import numpy as np

from . import spec
from .config import SimConfig
from .episode import check_action, check_state, episode_init
from .reward import NONE, episode_end
from .sim_step import CommandDelay


class VecDrones:
    """``num_envs`` independent drones; base of :class:`VecGateFlight` and :class:`VecGateCourse`.

    :param num_envs: number of drones N.
    :param stochastic: the paper's stochastic model (ignored if ``config`` is given).
    :param config: a :class:`SimConfig`; ``overrides`` (a dict) are applied on top.
    :param autoreset: reset finished drones in the same step; False freezes them until reset.

    A subclass implements ``_begin(idx, states=None, ...)`` (start episodes of drones ``idx``,
    drawing from their generators, then :meth:`_start_episodes`), ``_observation()`` ((N, D)
    float32) and ``_substep(cmd, live)`` (one period; returns ``(reward (N,), outcome (N,) int8)``
    and leaves drones where ``live`` is False as they were).
    """

    def __init__(self, num_envs, stochastic, config, autoreset, overrides):
        if int(num_envs) < 1:
            raise ValueError("num_envs must be >= 1, got %r" % (num_envs,))
        if config is None:
            config = SimConfig(stochastic=bool(stochastic))
        self.config = SimConfig.from_dict(overrides, base=config) if overrides else config
        self.num_envs = n = int(num_envs)
        self.autoreset = bool(autoreset)
        self._S = np.zeros((spec.STATE_DIM, n))
        self._prev = np.zeros((4, n))
        self._a = np.zeros((4, n))
        self._b = np.zeros((4, n))
        self._tau = np.zeros((4, n))
        self._cmd = np.zeros((4, n))
        self._delay = CommandDelay(self.config.latency_steps_max, n)
        self.keys = np.zeros(n, dtype=np.uint64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.episode_return = np.zeros(n)
        self.active = np.ones(n, dtype=bool)
        self._scale = spec.ACTION_SCALE.reshape(4, 1)
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self._needs_reset = True

    # (N, .) views of the component-first arrays
    tau = property(lambda self: self._tau.T, doc="(N, 4) response times of the episodes, s.")
    prev_cmd = property(lambda self: self._prev.T,
                        doc="(N, 4) previous SI commands, in the frame the physics runs in "
                            "(gate frame for VecGateFlight, world for VecGateCourse).")
    latency = property(lambda self: self._delay.latency.copy(),
                       doc="(N,) command latency, periods.")

    # ------------------------------------------------------------------------------------
    def seed_list(self, seed):
        """Per-drone seeds: an int ``s`` gives ``s, s+1, ...``; a sequence is taken as is."""
        if seed is None:
            return [None] * self.num_envs
        if np.ndim(seed) == 0:
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = [int(s) for s in seed]
        if len(seeds) != self.num_envs:
            raise ValueError("seed must have %d entries, got %d" % (self.num_envs, len(seeds)))
        return seeds

    def _start_states(self, options):
        """``options["state"]`` checked as (N, 8) start states, or None; call it before
        anything touches the generators."""
        states = options.get("state")
        return None if states is None else check_state(states, self.num_envs)

    def _reset_all(self, seed, states, **begin_kw):
        """New generators when ``seed`` is given (or on the first reset), every drone's episode
        started; returns ``obs, {}``."""
        if seed is not None or self._needs_reset:
            self._rngs = [np.random.default_rng(s) for s in self.seed_list(seed)]
        self._begin(np.arange(self.num_envs), states, **begin_kw)
        self.active[:] = True
        self._needs_reset = False
        return self._observation(), {}

    def _start_episodes(self, idx, keys, states):
        """Episode start of drones ``idx`` with episode keys ``keys`` (uint64) and start states
        (or None: :func:`gate_sim.episode.episode_init` draws them): state, lag, delay, counters."""
        s, a, b, tau, latency = episode_init(self.config, keys, states)
        self._S[:, idx] = s.T
        self._prev[:, idx] = s[:, 4:8].T  # steady state: previous command = initial velocity
        self._a[:, idx], self._b[:, idx], self._tau[:, idx] = a.T, b.T, tau.T
        self._delay.start(latency, s[:, 4:8].T, idx)
        self.keys[idx] = keys
        self.steps[idx] = 0
        self.episode_return[idx] = 0.0

    def _reset_observation(self, idx):
        """Observations of drones ``idx`` right after ``_begin(idx)``."""
        return self._observation()[idx]

    def _step_info(self):
        """Extra ``info`` entries of a step (after ``"outcome"``)."""
        return {}

    # ------------------------------------------------------------------------------------
    def _step(self, actions, repeat):
        """The step rules: normalised actions (N, 4) clipped to [-1, 1] and scaled
        (:data:`spec.ACTION_SCALE`), held ``repeat`` periods (rewards add up; a drone whose
        episode ends part-way is frozen for the rest of the call), then same-step autoreset (or
        freeze). Returns ``obs, reward, terminated, truncated, info``."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        act = check_action(actions, self.num_envs)
        if int(repeat) < 1:
            raise ValueError("repeat must be >= 1, got %r" % (repeat,))
        cmd = self._cmd
        np.clip(act.T, -1.0, 1.0, out=cmd)
        cmd *= self._scale  # spec.scale_action, component-first
        live = self.active.copy()
        total = np.zeros(self.num_envs)
        outcome = np.zeros(self.num_envs, dtype=np.int8)
        for _ in range(int(repeat)):
            r, out = self._substep(cmd, live)
            total += r
            ended = out != NONE
            if ended.any():
                outcome[ended] = out[ended]
                live &= ~ended
                if not live.any():
                    break
        terminated, truncated = episode_end(outcome)
        self.episode_return += total
        obs = self._observation()
        done = terminated | truncated
        info = {"outcome": outcome}
        info.update(self._step_info())
        if done.any():
            idx = np.flatnonzero(done)
            info["final_observation"] = obs.copy()
            info["episode_return"] = self.episode_return.copy()
            info["episode_length"] = self.steps.copy()
            info["done_index"] = idx
            if self.autoreset:
                self._begin(idx)
                obs[idx] = self._reset_observation(idx)
            else:
                self.active[idx] = False
        return obs, total, terminated, truncated, info
