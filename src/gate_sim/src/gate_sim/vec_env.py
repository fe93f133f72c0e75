"""N drones of the gate task stepped in one numpy call (no gymnasium or ROS needed).

For the same seeds and actions drone ``i`` follows exactly the trajectory of a
:class:`gate_sim.env.GateFlightEnv` reset with seed ``seeds[i]``. gymnasium's vector conventions
with "same-step" autoreset: a finished drone's ``info["final_observation"][i]`` and
``info["outcome"][i]``; ``autoreset=False`` freezes it (reward 0, outcome "none") until ``reset``.
"""
from __future__ import annotations

import numpy as np

from . import noise
from .reward import NONE, apply_timeout, reward_outcome_columns
from .sim_step import advance_period, batch_noise
from .vec_base import VecDrones


class VecGateFlight(VecDrones):
    """Vectorised gate task: ``num_envs`` independent drones.

    :param num_envs: number of drones N.
    :param stochastic: the paper's stochastic model (ignored if ``config`` is given).
    :param config: a :class:`SimConfig`; ``overrides`` are applied on top.
    :param autoreset: reset finished drones in the same step (see module doc).

    Internally the state is stored component-first, (8, N), so that every per-axis operation runs
    on contiguous rows; :attr:`state`, :attr:`tau`, :attr:`a`, :attr:`b` and :attr:`prev_cmd` are
    (N, .) views of those arrays. The shared bookkeeping is :class:`gate_sim.vec_base.VecDrones`.
    """

    def __init__(self, num_envs, stochastic=False, config=None, autoreset=True, **overrides):
        super().__init__(num_envs, stochastic, config, autoreset, overrides)
        self._bounds = self.config.bounds

    # (N, .) views of the component-first arrays (tau, prev_cmd, latency: VecDrones)
    state = property(lambda self: self._S.T, doc="(N, 8) gate-frame states (a view).")
    a = property(lambda self: self._a.T, doc="(N, 4) Tustin a coefficients.")
    b = property(lambda self: self._b.T, doc="(N, 4) Tustin b coefficients.")

    # ------------------------------------------------------------------------------------
    def reset(self, seed=None, options=None):
        """Reset all drones. ``options["state"]`` may give (N, 8) start states."""
        return self._reset_all(seed, self._start_states(options or {}))

    def _begin(self, idx, states=None):
        keys = np.array([noise.key_from_generator(self._rngs[i]) for i in idx], dtype=np.uint64)
        self._start_episodes(idx, keys, states)

    def _observation(self):
        return self._S.T.astype(np.float32, order="C")

    def _reset_observation(self, idx):
        return self._S[:, idx].T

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
        return self._step(actions, repeat)
