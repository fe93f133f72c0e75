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

    def __post_init__(self):
        self.validate()

    # -- validation ---------------------------------------------------------------------------
    def validate(self):
        """Raise ValueError naming the first bad parameter."""

        def vec(name, n, positive=False, nonneg=False):
            v = np.asarray(getattr(self, name), dtype=np.float64)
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
        import yaml  # local: only needed for files

        with open(path) as f:
            data = yaml.safe_load(f) or {}
        if not isinstance(data, dict):
            raise ValueError("%s: expected a mapping of gate_sim config keys" % path)
        if "gate_sim" in data and isinstance(data["gate_sim"], dict):
            data = data["gate_sim"]
        return cls.from_dict(data, base=base)

