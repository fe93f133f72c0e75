"""N drones of the gate task stepped in one numpy call (no gymnasium or ROS needed).

For the same seeds and actions drone ``i`` follows exactly the trajectory of a
:class:`gate_sim.env.GateFlightEnv` reset with seed ``seeds[i]``. gymnasium's vector conventions
with "same-step" autoreset: a finished drone's ``info["final_observation"][i]`` and
``info["outcome"][i]``; ``autoreset=False`` freezes it (reward 0, outcome "none") until ``reset``.
"""
from __future__ import annotations

import numpy as np

from . import noise, spec
from .config import SimConfig
from .episode import check_action, check_state, episode_init
from .reward import NONE, apply_timeout, episode_end, reward_outcome_columns
from .sim_step import CommandDelay, advance_period, batch_noise


class VecGateFlight:
    """Vectorised gate task: ``num_envs`` independent drones.

    :param num_envs: number of drones N.
    :param stochastic: the paper's stochastic model (ignored if ``config`` is given).
    :param config: a :class:`SimConfig`; ``overrides`` are applied on top.
    :param autoreset: reset finished drones in the same step (see module doc).

    Internally the state is stored component-first, (8, N), so that every per-axis operation runs
    on contiguous rows; :attr:`state`, :attr:`tau`, :attr:`a`, :attr:`b` and :attr:`prev_cmd` are
    (N, .) views of those arrays.
    """

    def __init__(self, num_envs, stochastic=False, config=None, autoreset=True, **overrides):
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
        self._bounds = self.config.bounds
        self._scale = spec.ACTION_SCALE.reshape(4, 1)
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self._needs_reset = True

    # (N, .) views of the component-first arrays
    state = property(lambda self: self._S.T, doc="(N, 8) gate-frame states (a view).")
    tau = property(lambda self: self._tau.T, doc="(N, 4) response times of the episodes, s.")
    a = property(lambda self: self._a.T, doc="(N, 4) Tustin a coefficients.")
    b = property(lambda self: self._b.T, doc="(N, 4) Tustin b coefficients.")
    prev_cmd = property(lambda self: self._prev.T, doc="(N, 4) previous SI commands.")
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

    def reset(self, seed=None, options=None):
        """Reset all drones. ``options["state"]`` may give (N, 8) start states."""
        states = (options or {}).get("state")
        if states is not None:  # refuse before touching the generators
            states = check_state(states, self.num_envs)
        if seed is not None or self._needs_reset:
            self._rngs = [np.random.default_rng(s) for s in self.seed_list(seed)]
        self._begin(np.arange(self.num_envs), states)
        self.active[:] = True
        self._needs_reset = False
        return self._observation(), {}

    def _begin(self, idx, states=None):
        keys = np.array([noise.key_from_generator(self._rngs[i]) for i in idx], dtype=np.uint64)
        s, a, b, tau, latency = episode_init(self.config, keys, states)
        self._S[:, idx] = s.T
        self._prev[:, idx] = s[:, 4:8].T  # steady state: previous command = initial velocity
        self._a[:, idx], self._b[:, idx], self._tau[:, idx] = a.T, b.T, tau.T
        self._delay.start(latency, s[:, 4:8].T, idx)
        self.keys[idx] = keys
        self.steps[idx] = 0
        self.episode_return[idx] = 0.0

    def _observation(self):
        return self._S.T.astype(np.float32, order="C")

    # ------------------------------------------------------------------------------------
    def _substep(self, cmd, live):
        """One period for all drones; drones where ``live`` is False keep their state."""
        cfg = self.config
        S = self._S
        frozen = None if live.all() else ~live
        if frozen is not None:
            saved = (S[:, frozen], self._prev[:, frozen], self.steps[frozen])
        self.steps += 1
        vn, kick, kick_cols = batch_noise(cfg, self.keys, self.steps)
        advance_period(S, self._prev, self._a, self._b, cmd, cfg.ts_s, self._delay, vn, kick,
                       kick_cols)
        reward, outcome = reward_outcome_columns(S[0], S[1], S[2], S[3], S[4], self._bounds)
        apply_timeout(outcome, self.steps, cfg.max_episode_steps)
        if frozen is not None:
            S[:, frozen], self._prev[:, frozen], self.steps[frozen] = saved
            reward[frozen] = 0.0
            outcome[frozen] = NONE
        return reward, outcome

    def step(self, actions, repeat=1):
        """Step all drones with normalised actions of shape (N, 4).

        :param repeat: hold each action for this many periods (action repeat). Rewards add up over
            the held periods; a drone whose episode ends part-way is frozen for the rest of the
            call, so each returned transition belongs to one episode.
        :return: ``obs, reward, terminated, truncated, info`` as described in the module doc.
        """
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
        if done.any():
            idx = np.flatnonzero(done)
            info["final_observation"] = obs.copy()
            info["episode_return"] = self.episode_return.copy()
            info["episode_length"] = self.steps.copy()
            info["done_index"] = idx
            if self.autoreset:
                self._begin(idx)
                obs[idx] = self._S[:, idx].T
            else:
                self.active[idx] = False
        return obs, total, terminated, truncated, info
