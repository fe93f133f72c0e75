"""The one simulation period of the gate task, for one drone or N (the paper's equations (1)-(6)).

A period: command latency (:class:`CommandDelay`) -> Tustin velocity response plus velocity noise
and pose integration (:func:`gate_sim.core.dynamics.advance`) -> position-noise kick every
``pos_noise_period_steps``. :mod:`gate_sim.envs.env`, :mod:`gate_sim.envs.course_vec_env` and
:mod:`gate_sim.ros.realtime_sim` all step through :func:`advance_period`. The second plant
(:class:`gate_sim.core.plant.Plant`: a second-order response, acceleration limits, an old velocity
estimate, a randomised mix; docs/plant.md) is an option of this step, ``plant=``: the response
is then its :meth:`~gate_sim.core.plant.Plant.advance`.
"""
from __future__ import annotations

import numpy as np

from .dynamics import advance
from .episode import position_noise, velocity_noise


class CommandDelay(object):
    """Commands in flight: the command issued at period k acts at period k + d (d = latency in
    periods, ``SimConfig.latency_steps_min/max``). At an episode start the line holds the steady
    state, the initial velocity.

    :param max_latency: the largest latency the line must hold.
    :param n: None for one drone (commands (4,), an int latency), else N drones (commands
        (4, N), latencies (N,)).
    """

    def __init__(self, max_latency, n=None):
        self.size = int(max_latency) + 1
        self.n = n
        shape = (4,) if n is None else (4, n)
        self._ring = np.zeros((self.size,) + shape) if self.size > 1 else None
        self._w = 0
        self._cols = None if n is None else np.arange(n)
        self.latency = 0 if n is None else np.zeros(n, dtype=np.int64)

    def start(self, latency, initial, idx=None):
        """Begin episodes with ``latency`` and the line full of ``initial`` (the start velocity):
        one drone: an int and (4,); N drones: columns ``idx`` with (k,) latencies and (4, k)."""
        if idx is None:
            self.latency = int(latency)
            if self._ring is not None:
                self._ring[:] = initial
        else:
            self.latency[idx] = latency
            if self._ring is not None:
                self._ring[:, :, idx] = initial[None]

    def clear(self):
        """Zero every command in flight (a disarmed vehicle)."""
        if self._ring is not None:
            self._ring[:] = 0.0

    def push(self, command):
        """Issue ``command``; return the one that acts in this period."""
        ring = self._ring
        if ring is None:
            return command
        if self._cols is None:
            if not self.latency:
                return command
            w = self._w = (self._w + 1) % self.size
            ring[w] = command
            return ring[(w - self.latency) % self.size]
        w = self._w = (self._w + 1) % self.size
        ring[w] = command
        return ring[(w - self.latency) % self.size, :, self._cols].T


def advance_period(state, prev_cmd, a, b, command, ts_s, delay=None, vel_noise=None, kick=None,
                   kick_cols=None, plant=None):
    """One period in place. Component-first arrays: ``state`` (8,) and the others (4,) for one
    drone, (8, N) and (4, N) for N drones.

    :param command: the SI gate-frame command issued now (goes through ``delay`` if given).
    :param vel_noise: velocity noise of this period (already clipped), or None.
    :param kick: position noise (3,) or (3, k) added after the step, or None.
    :param kick_cols: the columns ``kick`` goes to (N drones); None: all.
    :param plant: a :class:`gate_sim.core.plant.Plant` (its coefficients replace ``a``, ``b``),
        or None: the paper's plant.
    """
    if delay is not None:
        command = delay.push(command)
    if plant is None:
        advance(state[0:4], state[4:8], command, prev_cmd, a, b, ts_s, vel_noise)
    else:
        plant.advance(state[0:4], state[4:8], command, prev_cmd, ts_s, vel_noise)
    if kick is not None:
        if kick_cols is None:
            state[0:3] += kick
        else:
            state[0:3, kick_cols] += kick


def batch_noise(cfg, keys, steps):
    """Noise of the period that ends at step ``steps`` (N,) for N drones:
    ``(vel_noise (4, N), kick (3, k) or None, kick_cols (k,) or None)``; all None when the model
    is deterministic."""
    if not cfg.stochastic:
        return None, None, None
    vn = velocity_noise(cfg, keys, steps, component_first=True)
    cols = np.flatnonzero(steps % cfg.pos_noise_period_steps == 0)
    if not cols.size:
        return vn, None, None
    return vn, position_noise(cfg, keys[cols], steps[cols]).T, cols


class EpisodeNoise(object):
    """The noise of one drone's episode by period, the values :func:`batch_noise` gives: drawn
    in blocks of ``block`` periods (default ``max_episode_steps``: one draw per env episode)."""

    def __init__(self, cfg, key, block=None):
        self.cfg = cfg
        self.key = np.array([key], dtype=np.uint64)
        self.block = int(cfg.max_episode_steps if block is None else block)
        self._period = int(cfg.pos_noise_period_steps)
        self._draw(1)

    def _draw(self, first):
        """Tables for steps ``first .. first + block - 1`` and the kicks among them."""
        cfg, period = self.cfg, self._period
        stop = first + self.block
        self._first = first
        self._kick0 = -(-first // period) * period  # the first kick step >= first
        self._vel = velocity_noise(cfg, self.key, np.arange(first, stop, dtype=np.uint64))
        self._pos = position_noise(cfg, self.key,
                                   np.arange(self._kick0, stop, period, dtype=np.uint64))

    def at(self, k):
        """``(velocity noise (4,), position kick (3,) or None)`` of the period ending at step k
        (1, 2, ...)."""
        i = k - self._first
        if not 0 <= i < self.block:
            self._draw(k)
            i = 0
        if k % self._period:
            return self._vel[i], None
        return self._vel[i], self._pos[(k - self._kick0) // self._period]
