"""The second plant, an option of the one simulation step: a second-order velocity response
(damping zeta, natural frequency omega_n), per-axis acceleration limits, a velocity estimate one
period old, and a per-episode randomised mix of it and the paper's first-order plant.

``SimConfig.plant*`` and ``velocity_estimate_delay_steps`` configure it (docs/plant.md); with
their defaults ``SimConfig.plant_active`` is False, the envs hold no :class:`Plant` and the step
is the paper's (:func:`gate_sim.core.dynamics.advance`) to the bit. Otherwise
:func:`gate_sim.core.sim_step.advance_period` hands the period's response to
:meth:`Plant.advance`, one update for every drone with per-drone coefficients (component-first
(4,) or (4, N) arrays, so N drones and one drone give the same bits). Per axis, with the state
``v`` (velocity), ``q`` (its rate) and ``u`` the command acting now (after the latency line)::

    first order:   v' = b v + a (u + u_prev)                        (the paper's Tustin lag)
    second order:  v' = Phi11 v + (1 - Phi11) u + Phi12 q,  q' = Phi21 (v - u) + Phi22 q
    limit:         v' = clip(v', v - amax Ts, v + amax Ts),  q' = clip(q', -amax, amax)

then the velocity noise, ``p' = p + v' Ts`` and the yaw wrap, as the paper's step. ``Phi``: the
exact (ZOH) discretisation, :func:`gate_sim.core.dynamics.second_order_zoh`. The command
latency is the step's own line (:class:`gate_sim.core.sim_step.CommandDelay`,
``latency_steps_min/max``), for both plants.
"""
from __future__ import annotations

import collections
import math
import os

import numpy as np

from . import noise
from .dynamics import second_order_zoh
from .spec import wrap_angle

FIRST_ORDER = "first_order"
SECOND_ORDER = "second_order"

#: Named plants for ``evaluate --plant NAME`` (gate_sim config keys on top of the run's):
#: ``first_order`` the paper's; ``second_order`` the second plant at moderate settings (zeta 0.7,
#: omega_n rising to 63 % in the paper's tau, PX4-like acceleration limits 3 m/s^2 horizontal,
#: 4 m/s^2 vertical, 6 rad/s^2 yaw, the velocity estimate one period old, one period of command
#: latency); ``mix`` the randomised mix of both plants the ``course_plants`` preset trains on.
NAMED_PLANTS = {
    "first_order": {},
    "second_order": {
        "plant": SECOND_ORDER,
        "plant_zeta": [0.7, 0.7, 0.7, 0.7],
        "plant_omega_n_rad_s": [4.4, 4.4, 17.5, 17.5],
        "plant_accel_limit": [3.0, 3.0, 4.0, 6.0],
        "velocity_estimate_delay_steps": 1,
        "latency_steps_min": 1,
        "latency_steps_max": 1,
    },
    "mix": {
        "plant_randomize": True,
        "plant_first_order_prob": 0.5,
        "plant_zeta_range": [[0.5, 1.0], [0.5, 1.0], [0.5, 1.0], [0.5, 1.0]],
        "plant_omega_n_range_rad_s": [[3.0, 6.0], [3.0, 6.0], [12.0, 24.0], [12.0, 24.0]],
        "plant_accel_limit_range": [[2.5, 6.0], [2.5, 6.0], [3.0, 8.0], [4.0, 12.0]],
        "velocity_estimate_delay_steps": 1,
        "latency_steps_min": 0,
        "latency_steps_max": 2,
    },
}

#: One drawn plant per episode (rows: episodes): ``second`` (n,) bool (else first order),
#: ``zeta``, ``omega_n``, ``accel_limit`` (n, 4) (inf: none), ``vel_delay`` (n,) bool.
PlantDraw = collections.namedtuple("PlantDraw", "second zeta omega_n accel_limit vel_delay")

_LANES = np.arange(13, dtype=np.uint64)  # kind, zeta x4, omega_n x4, acceleration limit x4


def plant_draws(cfg, keys):
    """The plants of episodes with the given keys (:class:`PlantDraw`): the configured one, or
    with ``cfg.plant_randomize`` a draw from the key (stream :data:`noise.STREAM_PLANT`): the
    paper's plant with probability ``plant_first_order_prob``, else the second plant with zeta,
    omega_n and the acceleration limit uniform per axis over their ranges."""
    keys = np.asarray(keys, dtype=np.uint64)
    n = keys.shape[0]
    vel_delay = bool(cfg.velocity_estimate_delay_steps)
    if not cfg.plant_randomize:
        rows = lambda v: np.tile(np.asarray(v, dtype=np.float64), (n, 1))  # noqa: E731
        return PlantDraw(np.full(n, cfg.plant == SECOND_ORDER), rows(cfg.plant_zeta),
                         rows(cfg.plant_omega_n_rad_s), rows(_limits(cfg.plant_accel_limit)),
                         np.full(n, vel_delay))
    u = noise.uniforms(keys[:, None], noise.STREAM_PLANT, _LANES[None, :])
    second = u[:, 0] >= float(cfg.plant_first_order_prob)

    def draw(rng, lanes):
        r = np.asarray(rng, dtype=np.float64)
        lo, hi = r[:, 0], r[:, 1]
        with np.errstate(invalid="ignore"):  # inf - inf on an axis without a limit
            return lo + lanes * (hi - lo)

    limit = _limits(draw(cfg.plant_accel_limit_range, u[:, 9:13]))
    limit[~second] = np.inf  # a first-order draw is the paper's plant
    return PlantDraw(second, draw(cfg.plant_zeta_range, u[:, 1:5]),
                     draw(cfg.plant_omega_n_range_rad_s, u[:, 5:9]), limit,
                     second & vel_delay)


def _limits(values):
    """Acceleration limits with "none" (0, inf, or NaN from an [inf, inf] range) as inf."""
    v = np.asarray(values, dtype=np.float64)
    return np.where((v > 0.0) & np.isfinite(v), v, np.inf)


class Plant(object):
    """The plant state and coefficients of one drone (``n`` None: (4,) arrays) or N drones
    ((4, N)), stepped by :func:`gate_sim.core.sim_step.advance_period` (module docstring).

    :ivar q: the velocity's rate per axis (the second-order state; 0 for first-order drones).
    :ivar v_est: the velocity estimate the observation gets: the velocity before the last
        period (drones with ``vel_delay``; meaningless for the others).
    :ivar second: (N,) (or a 0-d) bool: second-order drones. :ivar vel_delay: likewise, the
        drones whose observation gets :attr:`v_est`.
    """

    def __init__(self, ts_s, n=None):
        self.ts_s = float(ts_s)
        self.n = n
        shape = (4,) if n is None else (4, n)
        self.p11, self.g1 = np.zeros(shape), np.zeros(shape)  # v' = p11 v + g1 (u + m u_prev)
        self.m = np.ones(shape)  # 1: first order (Tustin), 0: second order (ZOH)
        self.p12, self.p21, self.p22 = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.accel_limit = np.full(shape, np.inf)
        self.dv_limit = np.full(shape, np.inf)  # accel_limit * Ts
        self.q = np.zeros(shape)
        self.v_est = np.zeros(shape)
        cols = () if n is None else (n,)
        self.second = np.zeros(cols, dtype=bool)
        self.vel_delay = np.zeros(cols, dtype=bool)
        self.zeta = np.zeros(shape)
        self.omega_n = np.zeros(shape)
        self._any_second = self._limited = self.any_vel_delay = False
        self._delay_cols = None

    def start(self, draw, a, b, v0, idx=None):
        """Begin episodes with plants ``draw`` (:func:`plant_draws`, k rows), the episodes'
        Tustin coefficients ``a``, ``b`` (k, 4) and start velocities ``v0`` (k, 4): one drone
        (k = 1, ``idx`` None) or the columns ``idx`` of N drones. At rest or in steady state:
        ``q`` = 0 and the velocity estimate is the start velocity."""
        k = len(draw.second)
        ts = self.ts_s
        p11, g1 = np.array(b, dtype=np.float64), np.array(a, dtype=np.float64)
        m = np.ones((k, 4))
        p12, p21, p22 = np.zeros((k, 4)), np.zeros((k, 4)), np.zeros((k, 4))
        for i in np.flatnonzero(draw.second):
            for j in range(4):
                f11, f12, f21, f22 = second_order_zoh(float(draw.zeta[i, j]),
                                                      float(draw.omega_n[i, j]), ts)
                p11[i, j], g1[i, j] = f11, 1.0 - f11
                p12[i, j], p21[i, j], p22[i, j] = f12, f21, f22
                m[i, j] = 0.0
        lim = np.asarray(draw.accel_limit, dtype=np.float64)
        rows = (p11, g1, m, p12, p21, p22, lim, lim * ts, np.zeros((k, 4)),
                np.asarray(v0, dtype=np.float64), draw.zeta, draw.omega_n)
        dest = (self.p11, self.g1, self.m, self.p12, self.p21, self.p22, self.accel_limit,
                self.dv_limit, self.q, self.v_est, self.zeta, self.omega_n)
        if idx is None:
            for d, r in zip(dest, rows):
                d[:] = r[0]
            self.second = np.asarray(bool(draw.second[0]))
            self.vel_delay = np.asarray(bool(draw.vel_delay[0]))
        else:
            for d, r in zip(dest, rows):
                d[:, idx] = np.asarray(r).T
            self.second[idx] = draw.second
            self.vel_delay[idx] = draw.vel_delay
        self._any_second = bool(np.any(self.second))
        self._limited = bool(np.any(np.isfinite(self.accel_limit)))
        self.any_vel_delay = bool(np.any(self.vel_delay))
        self._delay_cols = None

    @property
    def delay_cols(self):
        """(k,) columns of the drones whose observation gets :attr:`v_est` (N drones)."""
        if self._delay_cols is None:
            self._delay_cols = np.flatnonzero(self.vel_delay)
        return self._delay_cols

    def clear(self):
        """At rest with motors off (a disarmed vehicle): no rate, a zero velocity estimate."""
        self.q[...] = 0.0
        self.v_est[...] = 0.0

    def save(self, cols):
        """The per-drone state of columns ``cols`` (:meth:`restore` puts it back)."""
        return self.q[:, cols], self.v_est[:, cols]

    def restore(self, cols, saved):
        self.q[:, cols], self.v_est[:, cols] = saved

    def advance(self, pose, vel, command, prev_command, ts_s, vel_noise=None):
        """One period in place (the arguments of :func:`gate_sim.core.dynamics.advance`; the
        Tustin coefficients are the plant's own copies): response, acceleration limit, noise,
        pose integration, yaw wrap; ``prev_command`` becomes ``command``."""
        if self.any_vel_delay:
            self.v_est[...] = vel
        t = self.p11 * vel
        if self._any_second:
            q = self.q
            t += self.g1 * (command + self.m * prev_command)
            t += self.p12 * q
            qn = vel - command
            qn *= self.p21
            qn += self.p22 * q
        else:  # first order only: b v + a (u + u_prev), the paper's bits
            t += self.g1 * (command + prev_command)
        if self._limited:
            np.maximum(t, vel - self.dv_limit, out=t)
            np.minimum(t, vel + self.dv_limit, out=t)
            if self._any_second:
                np.maximum(qn, -self.accel_limit, out=qn)
                np.minimum(qn, self.accel_limit, out=qn)
        if self._any_second:
            q[...] = qn
        vel[...] = t
        if vel_noise is not None:
            vel += vel_noise
        pose += vel * ts_s
        pose[3] = wrap_angle(pose[3])
        prev_command[...] = command

    def observed_velocity(self, vel):
        """The velocity the observation gets for one drone: :attr:`v_est` or ``vel``."""
        return self.v_est if self.vel_delay else vel


def describe(cfg):
    """One line naming the configured plant (logs and reports)."""
    if not cfg.plant_active:
        return "first_order (the paper's)"
    parts = []
    if cfg.plant_randomize:
        parts.append("mix: first_order p=%g, second_order zeta %s, omega_n %s rad/s, accel "
                     "limit %s" % (cfg.plant_first_order_prob, _ranges(cfg.plant_zeta_range),
                                   _ranges(cfg.plant_omega_n_range_rad_s),
                                   _ranges(cfg.plant_accel_limit_range)))
    elif cfg.plant == SECOND_ORDER:
        parts.append("second_order zeta %s, omega_n %s rad/s" % (
            _axes(cfg.plant_zeta), _axes(cfg.plant_omega_n_rad_s)))
    else:
        parts.append("first_order")
    if not cfg.plant_randomize and any(0.0 < v < math.inf for v in cfg.plant_accel_limit):
        parts.append("accel limit %s" % _axes(cfg.plant_accel_limit))
    if cfg.velocity_estimate_delay_steps:
        parts.append("velocity estimate %d period old" % cfg.velocity_estimate_delay_steps)
    return ", ".join(parts)


def _axes(v):
    return "/".join("%g" % x for x in v)


def _ranges(r):
    return "/".join("%g-%g" % tuple(row) for row in r)


def plant_overrides(arg):
    """The gate_sim config keys of a plant argument: a name of :data:`NAMED_PLANTS` or a YAML
    file of gate_sim config keys (a mapping, optionally under ``gate_sim:``; usually the
    ``plant*`` keys, ``velocity_estimate_delay_steps`` and ``latency_steps_*``). ValueError
    naming the problem: an unknown name, an unreadable file, or keys
    :class:`gate_sim.core.sim_config.SimConfig` refuses."""
    from .sim_config import SimConfig

    text = str(arg).strip()
    if text in NAMED_PLANTS:
        out = dict(NAMED_PLANTS[text])
    elif text.endswith((".yaml", ".yml")) or os.sep in text or os.path.isfile(text):
        from .sim_config import read_overrides

        out = read_overrides(text, "plant file")
    else:
        raise ValueError("plant %r is neither a named plant (%s) nor a YAML file"
                         % (text, ", ".join(sorted(NAMED_PLANTS))))
    try:
        SimConfig.from_dict(out)
    except (TypeError, ValueError) as e:
        raise ValueError("plant %s: %s" % (text, e))
    return out
