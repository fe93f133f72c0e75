"""Simulator configuration: one validated dataclass, loadable from a dict / YAML overlay.

Defaults reproduce the paper's task. The noise magnitudes are not given in the paper; the defaults
below are ours and documented per field.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Dict, Optional, Tuple

import numpy as np

from . import spec


def _tuple(a):
    return tuple(float(v) for v in np.asarray(a, dtype=np.float64).ravel())


def _floats(cfg, name):
    """Field ``name`` as a float64 array; ValueError naming it if it is not numbers."""
    value = getattr(cfg, name)
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("%s must be numbers, got %r" % (name, value))


#: The plant's kinds: the paper's first-order lag, and the second plant
#: (:mod:`gate_sim.core.plant`).
PLANT_KINDS = ("first_order", "second_order")
#: Per-axis plant fields (4 values: vx, vy, vz, yaw rate) that also take one value for all axes,
#: and per-axis [low, high] range fields (4 rows) that also take one [low, high] pair.
_PLANT_AXIS_FIELDS = ("plant_zeta", "plant_omega_n_rad_s", "plant_accel_limit")
_PLANT_RANGE_FIELDS = ("plant_zeta_range", "plant_omega_n_range_rad_s",
                       "plant_accel_limit_range")


@dataclass
class SimConfig:
    """Parameters of the gate task (gate frame, SI units).

    :param stochastic: draw tau per episode and add velocity / position noise (the paper's
        stochastic model); if False, tau is ``tau_nominal_s`` and there is no noise.
    :param ts_s: simulation period Ts in s (50 Hz).
    :param tau_nominal_s: deterministic response times (vx, vy, vz, yaw rate), s.
    :param tau_low_s: stochastic tau lower bounds per axis, s.
    :param tau_high_s: stochastic tau upper bounds per axis, s.
    :param vel_noise_std: sigma_v of the per-step velocity noise per axis (m/s, m/s, m/s, rad/s).
    :param vel_noise_clip: c_v, the noise is clipped to [-c_v, c_v] (same units).
    :param pos_noise_std: sigma_p of the position noise added every ``pos_noise_period_steps``, m.
    :param pos_noise_clip: c_p, clip of the position noise, m.
    :param pos_noise_period_steps: steps between position-noise kicks (25 steps = 2 Hz).
    :param noise_scale: multiplies every sigma and clip (robustness sweeps; 1 = as configured).
    :param tau_scale: multiplies every response time, nominal and sampled (robustness sweeps and
        domain randomisation: with ``tau_low_s``/``tau_high_s`` it sets the per-axis tau range).
    :param latency_steps_min: command latency in periods (20 ms each): the command issued at step
        k acts at step k + d. Stochastic model: d is drawn per episode, uniformly from
        [min, max]; deterministic model: d = min. 0 = none (the paper's model).
    :param latency_steps_max: upper end of the latency range, periods.
    :param bounds_m: bounds of the drone centre, rows x, y, z and columns min, max, m.
    :param start_region: rows x, y, z (m) and yaw (rad), columns min, max; starts are at rest.
    :param max_episode_steps: truncation limit (2000 steps = 40 s).

    The plant (:mod:`gate_sim.core.plant`; the defaults are the paper's, and with them the step
    is the paper's to the bit). Per-axis values are (vx, vy, vz, yaw rate); one number stands for
    all four axes, one ``[low, high]`` pair for all four ranges.

    :param plant: ``"first_order"`` (the paper's Tustin lag, tau as above) or
        ``"second_order"``: the velocity response ``omega_n^2 / (s^2 + 2 zeta omega_n s +
        omega_n^2)`` per axis, discretised exactly for a command held over the period (ZOH).
    :param plant_zeta: damping ratio zeta of the second-order response per axis (> 0; < 1
        overshoots).
    :param plant_omega_n_rad_s: natural frequency omega_n per axis, rad/s (> 0). The defaults
        rise to 63 % in the paper's nominal tau (omega_n = 1.745 / tau at zeta 0.7).
    :param plant_accel_limit: acceleration limit per axis (m/s^2, m/s^2, m/s^2, rad/s^2; >= 0,
        0 or ``.inf``: none on that axis): the response changes a velocity by at most limit x Ts
        per period (either plant; the noise comes on top).
    :param velocity_estimate_delay_steps: 0 (the state's velocity) or 1: the observation's
        velocities are the estimate of one period before (the reward and the rules use the
        true state).
    :param plant_randomize: draw the plant per episode: with probability
        ``plant_first_order_prob`` the paper's plant (tau as configured, no acceleration limit,
        a fresh velocity estimate), else the second plant with zeta, omega_n and the
        acceleration limits drawn per axis uniformly from the ranges below and the velocity
        estimate ``velocity_estimate_delay_steps`` old. ``plant``, ``plant_zeta``,
        ``plant_omega_n_rad_s`` and ``plant_accel_limit`` are then unused. Independent of
        ``stochastic``; the command latency keeps its own range (``latency_steps_*``).
    :param plant_first_order_prob: the share of first-order episodes in a randomised mix, [0, 1].
    :param plant_zeta_range: per-axis [low, high] of the drawn zeta.
    :param plant_omega_n_range_rad_s: per-axis [low, high] of the drawn omega_n, rad/s.
    :param plant_accel_limit_range: per-axis [low, high] of the drawn acceleration limit
        (``[0, 0]``: none on that axis).

    Gates off their survey (a course; :mod:`gate_sim.core.survey`, docs/course.md). Default: off.

    :param gate_offsets: move each real gate off its course-file (surveyed) pose, drawn per
        episode after the episode key; the rules judge the real gates.
    :param gate_offset_m: bounds (x, y, z; one number for all) of each gate's offset, m:
        U(-b, b) (default 0.15 m, lsy_drone_racing's harder levels).
    :param gate_offset_yaw_rad: the same for the yaw error, rad, in [0, pi] (default 0.2).
    :param gate_reveal_m: the observation has the surveyed pose of the target gate until the
        drone comes within this of the real one (m; then the real pose until the target changes).
    """

    stochastic: bool = False
    ts_s: float = spec.TS_S
    tau_nominal_s: Tuple[float, ...] = _tuple(spec.TAU_NOMINAL_S)
    tau_low_s: Tuple[float, ...] = _tuple(spec.TAU_LOW_S)
    tau_high_s: Tuple[float, ...] = _tuple(spec.TAU_HIGH_S)
    vel_noise_std: Tuple[float, ...] = (0.02, 0.02, 0.02, 0.02)
    vel_noise_clip: Tuple[float, ...] = (0.05, 0.05, 0.05, 0.05)
    pos_noise_std: Tuple[float, ...] = (0.05, 0.05, 0.05)
    pos_noise_clip: Tuple[float, ...] = (0.1, 0.1, 0.1)
    pos_noise_period_steps: int = 25
    noise_scale: float = 1.0
    tau_scale: float = 1.0
    latency_steps_min: int = 0
    latency_steps_max: int = 0
    bounds_m: Tuple[Tuple[float, float], ...] = tuple(tuple(r) for r in spec.BOUNDS_M.tolist())
    start_region: Tuple[Tuple[float, float], ...] = tuple(
        tuple(r) for r in spec.START_REGION.tolist()
    )
    max_episode_steps: int = spec.MAX_EPISODE_STEPS
    plant: str = "first_order"
    plant_zeta: Tuple[float, ...] = (0.7, 0.7, 0.7, 0.7)
    plant_omega_n_rad_s: Tuple[float, ...] = (4.4, 4.4, 17.5, 17.5)
    plant_accel_limit: Tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    velocity_estimate_delay_steps: int = 0
    plant_randomize: bool = False
    plant_first_order_prob: float = 0.5
    plant_zeta_range: Tuple[Tuple[float, float], ...] = ((0.5, 1.0),) * 4
    plant_omega_n_range_rad_s: Tuple[Tuple[float, float], ...] = (
        (3.0, 6.0), (3.0, 6.0), (12.0, 24.0), (12.0, 24.0))
    plant_accel_limit_range: Tuple[Tuple[float, float], ...] = ((0.0, 0.0),) * 4
    gate_offsets: bool = False
    gate_offset_m: Tuple[float, ...] = (0.15, 0.15, 0.15)
    gate_offset_yaw_rad: float = 0.2
    gate_reveal_m: float = 1.5

    def __post_init__(self):
        if np.ndim(self.gate_offset_m) == 0 and not isinstance(self.gate_offset_m, (bool, str)):
            self.gate_offset_m = (float(self.gate_offset_m),) * 3  # one bound for all axes
        for name in _PLANT_AXIS_FIELDS:  # one number for all four axes
            v = getattr(self, name)
            if np.ndim(v) == 0 and isinstance(v, (int, float, np.number)) \
                    and not isinstance(v, bool):
                setattr(self, name, (float(v),) * 4)
        for name in _PLANT_RANGE_FIELDS:  # one [low, high] pair for all four axes
            v = getattr(self, name)
            if np.shape(v) == (2,):
                setattr(self, name, (tuple(float(x) for x in v),) * 4)
        self.validate()

    @property
    def gate_survey(self):
        """The :class:`gate_sim.core.survey.GateOffsets` of ``gate_offset_m``,
        ``gate_offset_yaw_rad`` and ``gate_reveal_m`` when ``gate_offsets`` is on (and a bound is
        not zero), else None: the real gates are the surveyed ones, the envs unchanged."""
        from .survey import GateOffsets

        g = GateOffsets(self.gate_offset_m, self.gate_offset_yaw_rad, self.gate_reveal_m)
        return g if self.gate_offsets and g.active else None

    @property
    def plant_active(self):
        """Whether the plant differs from the paper's (then the step runs
        :class:`gate_sim.core.plant.Plant`; else the paper's step, unchanged)."""
        return (self.plant != "first_order" or bool(self.plant_randomize)
                or bool(self.velocity_estimate_delay_steps)
                or any(0.0 < v < math.inf for v in self.plant_accel_limit))

    # -- validation ---------------------------------------------------------------------------
    def validate(self):
        """Raise ValueError naming the first bad parameter."""

        def vec(name, n, positive=False, nonneg=False):
            v = _floats(self, name)
            if v.shape != (n,):
                raise ValueError("%s must have %d values, got shape %s" % (name, n, v.shape))
            if not np.all(np.isfinite(v)):
                raise ValueError("%s must be finite, got %s" % (name, v.tolist()))
            if positive and np.any(v <= 0):
                raise ValueError("%s must be > 0, got %s" % (name, v.tolist()))
            if nonneg and np.any(v < 0):
                raise ValueError("%s must be >= 0, got %s" % (name, v.tolist()))
            return v

        if not (math.isfinite(self.ts_s) and self.ts_s > 0):
            raise ValueError("ts_s (Ts) must be > 0, got %r" % (self.ts_s,))
        vec("tau_nominal_s", 4, positive=True)
        lo = vec("tau_low_s", 4, positive=True)
        hi = vec("tau_high_s", 4, positive=True)
        if np.any(lo > hi):
            raise ValueError("tau_low_s must be <= tau_high_s, got %s > %s" % (lo, hi))
        vec("vel_noise_std", 4, nonneg=True)
        vec("vel_noise_clip", 4, nonneg=True)
        vec("pos_noise_std", 3, nonneg=True)
        vec("pos_noise_clip", 3, nonneg=True)
        if not (math.isfinite(self.noise_scale) and self.noise_scale >= 0):
            raise ValueError("noise_scale must be >= 0, got %r" % (self.noise_scale,))
        if not (math.isfinite(self.tau_scale) and self.tau_scale > 0):
            raise ValueError("tau_scale must be > 0, got %r" % (self.tau_scale,))
        lmin, lmax = self.latency_steps_min, self.latency_steps_max
        if int(lmin) != lmin or int(lmax) != lmax or not 0 <= lmin <= lmax <= 50:
            raise ValueError(
                "latency_steps_min/max must be integers with 0 <= min <= max <= 50, got %r, %r"
                % (lmin, lmax))
        self._validate_plant(vec)
        if not isinstance(self.gate_offsets, (bool, np.bool_)):
            raise ValueError("gate_offsets must be true or false, got %r" % (self.gate_offsets,))
        try:
            self.gate_survey  # noqa: B018 (validates the three bounds, also when off)
        except ValueError as e:
            text = str(e)
            for a, b in (("offset_m", "gate_offset_m"), ("yaw_rad", "gate_offset_yaw_rad"),
                         ("reveal_m", "gate_reveal_m")):
                text = text.replace("gate offsets: %s" % a, b)
            raise ValueError(text)
        if int(self.pos_noise_period_steps) < 1:
            raise ValueError(
                "pos_noise_period_steps must be >= 1, got %r" % (self.pos_noise_period_steps,)
            )
        if int(self.max_episode_steps) < 1:
            raise ValueError("max_episode_steps must be >= 1, got %r" % (self.max_episode_steps,))
        b = np.asarray(self.bounds_m, dtype=np.float64)
        if b.shape != (3, 2) or not np.all(np.isfinite(b)):
            raise ValueError("bounds_m must be 3 finite [min, max] rows, got %r" % (self.bounds_m,))
        if np.any(b[:, 0] > -spec.GATE_HALF_M) or np.any(b[:, 1] < spec.GATE_HALF_M):
            raise ValueError(
                "bounds_m %s must contain the gate box (half sizes %s m about the origin)"
                % (b.tolist(), spec.GATE_HALF_M.tolist())
            )
        s = np.asarray(self.start_region, dtype=np.float64)
        if s.shape != (4, 2) or not np.all(np.isfinite(s)):
            raise ValueError(
                "start_region must be 4 finite [min, max] rows, got %r" % (self.start_region,)
            )
        if np.any(s[:, 0] > s[:, 1]):
            raise ValueError("start_region rows must be [min, max], got %s" % s.tolist())
        if np.any(s[:3, 0] < b[:, 0]) or np.any(s[:3, 1] > b[:, 1]):
            raise ValueError(
                "start_region %s must lie inside bounds_m %s" % (s[:3].tolist(), b.tolist())
            )

    def _validate_plant(self, vec):
        if self.plant not in PLANT_KINDS:
            raise ValueError("plant must be one of %s, got %r" % (", ".join(PLANT_KINDS),
                                                                  self.plant))
        vec("plant_zeta", 4, positive=True)
        vec("plant_omega_n_rad_s", 4, positive=True)
        lim = _floats(self, "plant_accel_limit")
        if lim.shape != (4,) or np.any(np.isnan(lim)) or np.any(lim < 0):
            raise ValueError("plant_accel_limit must be 4 values >= 0 (m/s^2, rad/s^2; 0: "
                             "none), got %r" % (self.plant_accel_limit,))
        d = self.velocity_estimate_delay_steps
        if isinstance(d, bool) or d not in (0, 1):
            raise ValueError("velocity_estimate_delay_steps must be 0 or 1 (periods), got %r"
                             % (d,))
        if not isinstance(self.plant_randomize, (bool, np.bool_)):
            raise ValueError("plant_randomize must be true or false, got %r"
                             % (self.plant_randomize,))
        p = self.plant_first_order_prob
        if isinstance(p, bool) or not (isinstance(p, (int, float, np.number))
                                       and 0.0 <= p <= 1.0):
            raise ValueError("plant_first_order_prob must be a probability in [0, 1], got %r"
                             % (p,))
        for name, none_ok in (("plant_zeta_range", False), ("plant_omega_n_range_rad_s", False),
                              ("plant_accel_limit_range", True)):
            r = _floats(self, name)
            if r.shape != (4, 2) or np.any(np.isnan(r)):
                raise ValueError("%s must be 4 [low, high] rows (or one pair), got %r"
                                 % (name, getattr(self, name)))
            none = np.all((r == 0) | np.isinf(r), axis=1) & (r[:, 0] == r[:, 1]) if none_ok \
                else np.zeros(4, dtype=bool)
            rows = r[~none]
            if np.any(rows[:, 0] <= 0) or np.any(rows[:, 0] > rows[:, 1]) \
                    or not np.all(np.isfinite(rows)):
                raise ValueError("%s rows must be finite [low, high] with 0 < low <= high%s, "
                                 "got %s" % (name, " ([0, 0]: no limit on that axis)"
                                             if none_ok else "", r.tolist()))

    # -- derived arrays -------------------------------------------------------------------
    @property
    def bounds(self):
        return np.asarray(self.bounds_m, dtype=np.float64)

    @property
    def start(self):
        return np.asarray(self.start_region, dtype=np.float64)

    def vel_noise(self):
        """(std, clip) arrays of the velocity noise after ``noise_scale``."""
        k = self.noise_scale
        return np.asarray(self.vel_noise_std) * k, np.asarray(self.vel_noise_clip) * k

    def pos_noise(self):
        """(std, clip) arrays of the position noise after ``noise_scale``."""
        k = self.noise_scale
        return np.asarray(self.pos_noise_std) * k, np.asarray(self.pos_noise_clip) * k

    # -- dict / YAML -------------------------------------------------------------------------
    def to_dict(self) -> Dict[str, Any]:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = [list(r) if isinstance(r, tuple) else r for r in v]
        return d

    @classmethod
    def from_dict(cls, overrides: Optional[Dict[str, Any]] = None,
                  base: "Optional[SimConfig]" = None):
        """A config from ``base`` (default: defaults) with ``overrides`` applied.

        Unknown keys raise ValueError naming them.
        """
        d = (base or cls()).to_dict()
        overrides = dict(overrides or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError("unknown gate_sim config key(s): %s" % ", ".join(unknown))
        d.update(overrides)
        for k, v in list(d.items()):
            if isinstance(v, (list, np.ndarray)):
                d[k] = tuple(tuple(float(x) for x in r)
                             if isinstance(r, (list, tuple, np.ndarray)) else float(r) for r in v)
        return cls(**d)

    @classmethod
    def from_yaml(cls, path: str, base: "Optional[SimConfig]" = None):
        """Load overrides from a YAML file (a mapping, optionally under a ``gate_sim`` key)."""
        return cls.from_dict(read_overrides(path), base=base)


def read_overrides(path, what="gate_sim config file"):
    """The gate_sim config keys of a YAML file: a mapping, optionally under ``gate_sim:``
    (not yet validated: :meth:`SimConfig.from_dict` does that). ValueError naming ``what`` and
    the file when it cannot be read or holds no mapping."""
    import yaml  # local: only needed for files

    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except (OSError, yaml.YAMLError) as e:
        raise ValueError("%s %s cannot be read: %s" % (what, path, e))
    if isinstance(data, dict) and isinstance(data.get("gate_sim"), dict):
        data = data["gate_sim"]
    if not isinstance(data, dict):
        raise ValueError("%s %s: expected a mapping of gate_sim config keys" % (what, path))
    return dict(data)

