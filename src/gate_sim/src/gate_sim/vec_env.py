"""N drones of the gate task stepped in one numpy call (no gymnasium or ROS needed).

Same equations, noise and outcomes as :class:`gate_sim.env.GateFlightEnv`: for the same seeds and
actions, drone ``i`` follows exactly the trajectory of a single env reset with seed ``seeds[i]``.

API (gymnasium's vector conventions, "same-step" autoreset)::

    venv = VecGateFlight(num_envs=64, stochastic=True)
    obs, info = venv.reset(seed=0)            # drone i seeded 0 + i
    obs, rew, terminated, truncated, info = venv.step(actions)   # actions (N, 4) in [-1, 1]

When a drone's episode ends, ``info["final_observation"][i]`` holds its last observation,
``info["outcome"][i]`` its outcome code (:data:`gate_sim.reward.OUTCOMES`), and, with
``autoreset=True`` (default), ``obs[i]`` is already the first observation of its next episode. With
``autoreset=False`` a finished drone stays frozen (reward 0, outcome "none") until the next
``reset``, which suits evaluation over a fixed number of episodes.
"""
from __future__ import annotations

import numpy as np

from . import noise, spec
from .config import SimConfig
from .dynamics import advance
from .episode import check_action, check_state, episode_init, position_noise, velocity_noise
from .reward import NONE, TIMEOUT, reward_outcome_batch


class VecGateFlight:
    """Vectorised gate task: ``num_envs`` independent drones.

    :param num_envs: number of drones N.
    :param stochastic: the paper's stochastic model (ignored if ``config`` is given).
    :param config: a :class:`SimConfig`; ``overrides`` are applied on top.
    :param autoreset: reset finished drones in the same step (see module doc).
    """

    def __init__(self, num_envs, stochastic=False, config=None, autoreset=True, **overrides):
        if int(num_envs) < 1:
            raise ValueError("num_envs must be >= 1, got %r" % (num_envs,))
        if config is None:
            config = SimConfig(stochastic=bool(stochastic))
        self.config = SimConfig.from_dict(overrides, base=config) if overrides else config
        self.num_envs = n = int(num_envs)
        self.autoreset = bool(autoreset)
        self.state = np.zeros((n, spec.STATE_DIM))
        self.prev_cmd = np.zeros((n, 4))
        self.a = np.zeros((n, 4))
        self.b = np.zeros((n, 4))
        self.tau = np.zeros((n, 4))
        self.keys = np.zeros(n, dtype=np.uint64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.episode_return = np.zeros(n)
        self.active = np.ones(n, dtype=bool)
        self._bounds = self.config.bounds
        self._rngs = [np.random.default_rng() for _ in range(n)]
        self._needs_reset = True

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
        return self.state.astype(np.float32), {}

    def _begin(self, idx, states=None):
        keys = np.array([noise.key_from_generator(self._rngs[i]) for i in idx], dtype=np.uint64)
        s, a, b, tau = episode_init(self.config, keys, states)
        self.state[idx] = s
        self.prev_cmd[idx] = s[:, 4:8]  # steady state: previous command = initial velocity
        self.a[idx], self.b[idx], self.tau[idx] = a, b, tau
        self.keys[idx] = keys
        self.steps[idx] = 0
        self.episode_return[idx] = 0.0

    # ------------------------------------------------------------------------------------
    def _substep(self, cmd, live):
        """One period for all drones; drones where ``live`` is False keep their state."""
        cfg = self.config
        frozen = None if live.all() else ~live
        if frozen is not None:
            saved = (self.state[frozen], self.prev_cmd[frozen], self.steps[frozen])
        self.steps += 1
        vn = velocity_noise(cfg, self.keys, self.steps) if cfg.stochastic else None
        advance(self.state, cmd, self.prev_cmd, self.a, self.b, cfg.ts_s, vn)
        if cfg.stochastic:
            kick = np.flatnonzero(self.steps % cfg.pos_noise_period_steps == 0)
            if kick.size:
                self.state[kick, 0:3] += position_noise(cfg, self.keys[kick], self.steps[kick])
        reward, outcome = reward_outcome_batch(self.state, self._bounds)
        outcome[(outcome == NONE) & (self.steps >= cfg.max_episode_steps)] = TIMEOUT
        if frozen is not None:
            self.state[frozen], self.prev_cmd[frozen], self.steps[frozen] = saved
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
        cmd = spec.scale_action(act)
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
        terminated = (outcome != NONE) & (outcome != TIMEOUT)
        truncated = outcome == TIMEOUT
        self.episode_return += total
        obs = self.state.astype(np.float32)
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
                obs[idx] = self.state[idx]
            else:
                self.active[idx] = False
        return obs, total, terminated, truncated, info
