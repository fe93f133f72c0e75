"""PD baseline controller: gate-frame velocity commands from position / yaw errors (Python 3.8).

Same pipeline as the actor (observation in, normalised action in [-1, 1]^4 out), vectorised over
drones. Target: the gate centre; forward speed drops while the lateral / vertical error is large
compared with the remaining distance, so the drone lines up before the gate plane.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from gate_sim.core import spec


@dataclass
class PDGains:
    """Gains of :class:`PDController` (SI units: (m/s)/m, (m/s)/(m/s), (rad/s)/rad ...)."""

    kp_x: float = 0.8  #: forward speed per metre of distance to the gate plane
    kp_y: float = 1.5
    kd_y: float = 0.25
    kp_z: float = 1.5
    kd_z: float = 0.1
    kp_yaw: float = 2.0
    kd_yaw: float = 0.05
    v_forward_max: float = 2.0  #: m/s, at most the trained limit
    v_forward_min: float = 0.4  #: m/s, keeps moving through the gate
    align_m: float = 0.25  #: lateral error (m) at which forward speed is halved near the gate

    def __post_init__(self):
        for f in fields(self):
            v = float(getattr(self, f.name))
            if not np.isfinite(v) or v < 0:
                raise ValueError("PD gain %s must be finite and >= 0, got %r" % (f.name, v))
        if self.v_forward_min > self.v_forward_max:
            raise ValueError("v_forward_min must be <= v_forward_max")

    @classmethod
    def from_dict(cls, d):
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError("unknown PD gain(s): %s" % ", ".join(unknown))
        return cls(**{k: float(v) for k, v in d.items()})

    def to_dict(self):
        return asdict(self)

    @classmethod
    def from_yaml(cls, path):
        """Gains from a YAML file: a mapping of gain names (optionally under a ``pd_gains`` key);
        missing gains keep their defaults, unknown names or bad values raise ValueError.

        The defaults, documented, are in ``gate_policy/config/pd_gains.yaml``.
        """
        import yaml  # local: only needed for files

        with open(path) as f:
            data = yaml.safe_load(f) or {}
        if isinstance(data, dict) and isinstance(data.get("pd_gains"), dict):
            data = data["pd_gains"]
        if not isinstance(data, dict):
            raise ValueError("%s: expected a mapping of PD gain names to numbers" % path)
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as e:
            raise ValueError("%s: %s" % (path, e))


class PDController:
    """Callable: observations (N, 8) or (8,) -> normalised actions of the same leading shape."""

    def __init__(self, gains=None):
        self.gains = gains if gains is not None else PDGains()

    def command(self, obs):
        """SI gate-frame commands ``[vx, vy, vz, yaw_rate]`` for observations (..., 8)."""
        g = self.gains
        o = np.asarray(obs, dtype=np.float64)
        x, y, z, yaw = o[..., 0], o[..., 1], o[..., 2], o[..., 3]
        vy, vz, wz = o[..., 5], o[..., 6], o[..., 7]
        dist = np.maximum(-x, 0.0)
        lateral = np.hypot(y, z)
        # slow down when the lateral error is large relative to the remaining distance
        align = 1.0 / (1.0 + (lateral / (g.align_m + 0.25 * dist)) ** 2)
        vx = np.clip(g.kp_x * dist * align, g.v_forward_min, g.v_forward_max)
        cmd = np.stack([
            vx,
            -g.kp_y * y - g.kd_y * vy,
            -g.kp_z * z - g.kd_z * vz,
            -g.kp_yaw * yaw - g.kd_yaw * wz,
        ], axis=-1)
        return spec.clamp_command(cmd)

    def __call__(self, obs):
        return spec.unscale_command(self.command(obs))
