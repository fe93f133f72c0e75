"""The course racer: a hand-built controller on the 16-input ``gate+next+passed`` observation, the
demonstrator of the ``course`` preset and a baseline beside the PD (numpy, Python 3.8).

It flies onto each gate's axis before the plane, slows before a sharp turn, and after a pass
keeps clear of the gate just passed (docs/course.md "The racer"). Same pipeline as
:class:`gate_policy.pd.PDController`: observations in, normalised actions in [-1, 1]^4 out,
vectorised over drones.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from gate_sim.core import spec

#: The observation layout the racer flies on (gate_sim.core.course_obs.OBS_LAYOUTS).
RACER_LAYOUT = "gate+next+passed"


@dataclass
class RacerGains:
    """Settings of :class:`Racer` (SI units; distances in the target / passed gate's frame)."""

    lookahead_m: float = 1.0  #: lateral error decays over this much axial distance (e^-x/L)
    aligned_m: float = 0.15  #: lateral error the approach aims for at the gate plane
    back_m: float = 0.5  #: axial shortfall over which the forward speed turns into a retreat
    v_max: float = 2.0  #: m/s, speed along the path (at most the command limit)
    v_pass_min: float = 0.8  #: m/s, speed at the plane before a turn of 135 degrees or more
    turn_slow_start_rad: float = math.radians(45.0)  #: turns up to this pass at ``v_max``
    decel_per_s: float = 1.5  #: speed may exceed the pass speed by this much per metre to go
    lead: float = 2.0  #: horizontal commands track the wanted velocity this much faster than lag
    kp_z: float = 1.5
    kd_z: float = 0.1
    kp_yaw: float = 2.0
    kd_yaw: float = 0.05
    slab_x_m: float = 0.5  #: past the passed gate's plane up to this: straight on and centred
    exit_x_m: float = 1.0  #: up to this past it, no turning back within ``exit_y_m`` of its axis
    exit_y_m: float = 1.4
    exit_v: float = 0.5  #: m/s, the least speed away from the passed plane while turning back

    def __post_init__(self):
        for f in fields(self):
            v = float(getattr(self, f.name))
            if not math.isfinite(v) or v < 0:
                raise ValueError("racer gain %s must be finite and >= 0, got %r" % (f.name, v))
            setattr(self, f.name, v)
        for name in ("lookahead_m", "aligned_m", "back_m", "v_max"):
            if getattr(self, name) <= 0:
                raise ValueError("racer gain %s must be > 0, got %r" % (name, getattr(self, name)))
        if self.v_pass_min > self.v_max:
            raise ValueError("racer gain v_pass_min must be <= v_max")

    @classmethod
    def from_dict(cls, d):
        """Gains from a mapping; unknown names or bad values raise ValueError (naming them)."""
        if not isinstance(d, dict):
            raise ValueError("racer gains must be a mapping of gain names, got %r" % (d,))
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError("unknown racer gain(s): %s (known: %s)"
                             % (", ".join(unknown), ", ".join(sorted(known))))
        try:
            return cls(**{k: float(v) for k, v in d.items()})
        except (TypeError, ValueError) as e:
            raise ValueError(str(e) if "racer gain" in str(e) else "racer gains: %s" % e)

    def to_dict(self):
        return asdict(self)


class Racer:
    """Callable: ``gate+next+passed`` observations (N, 16) or (16,) -> normalised actions."""

    layout = RACER_LAYOUT

    def __init__(self, gains=None):
        self.gains = gains if gains is not None else RacerGains()

    def command(self, obs):
        """SI target-gate-frame commands ``[vx, vy, vz, yaw_rate]`` for observations (..., 16).

        :raises ValueError: observations of another size.
        """
        g = self.gains
        o = np.asarray(obs, dtype=np.float64)
        if o.shape[-1:] != (16,):
            raise ValueError("the racer flies on the 16-input %r observation, got shape %s"
                             % (RACER_LAYOUT, o.shape))
        x, y, z, yaw, vx, vy, vz, wz = (o[..., i] for i in range(8))
        nx, ny = o[..., 8], o[..., 9]
        qx, qy, qyaw = o[..., 12], o[..., 13], o[..., 15]
        before = x < 0.0
        # onto the axis: the lateral error decays as exp(-x / L); retreat when the plane is nearer
        # than that decay needs to reach ``aligned_m``
        need = g.lookahead_m * np.log(np.maximum(np.abs(y), g.aligned_m) / g.aligned_m)
        fwd = np.where(before, np.tanh((-x - need) / g.back_m), 1.0)
        dx, dy = g.lookahead_m * fwd, -y
        norm = np.hypot(dx, dy) + 1e-9
        # the speed at the plane falls with the turn to the next gate
        turn = np.abs(np.arctan2(ny, nx))
        slow = np.clip((turn - g.turn_slow_start_rad) / (math.radians(135.0)
                                                         - g.turn_slow_start_rad), 0.0, 1.0)
        v_pass = g.v_max - (g.v_max - g.v_pass_min) * slow
        v = np.where(before, np.minimum(g.v_max, v_pass + g.decel_per_s
                                        * np.maximum(-x - 0.3, 0.0)), g.v_max)
        cx, cy = v * dx / norm, v * dy / norm
        # the command in the passed gate's frame (the target frame turned by -passed_yaw)
        c, s = np.cos(qyaw), np.sin(qyaw)
        px, py = c * cx + s * cy, -s * cx + c * cy
        # turning back across the passed plane too near its frame: sideways first
        guard = (qx > -0.5) & (qx < g.exit_x_m) & (np.abs(qy) < g.exit_y_m) & (px < g.exit_v)
        side = np.where(np.abs(qy) > 0.2, np.sign(qy), np.sign(py + 1e-9))
        px2 = np.where(guard, g.exit_v, px)
        py2 = np.where(guard, side * g.v_max, py)
        # still within the passed gate's depth: straight on and centred, clear of its walls
        slab = (qx > -0.45) & (qx < g.slab_x_m) & (np.abs(qy) < 0.9)
        px2 = np.where(slab, np.maximum(px, 1.0), px2)
        py2 = np.where(slab, -1.5 * qy, py2)
        guard |= slab
        cx = np.where(guard, c * px2 - s * py2, cx)
        cy = np.where(guard, s * px2 + c * py2, cy)
        if g.lead > 1.0:  # track the wanted velocity faster than the first-order lag alone
            cx = vx + g.lead * (cx - vx)
            cy = vy + g.lead * (cy - vy)
        cmd = np.stack([cx, cy, -g.kp_z * z - g.kd_z * vz, -g.kp_yaw * yaw - g.kd_yaw * wz],
                       axis=-1)
        return spec.clamp_command(cmd)

    def __call__(self, obs):
        return spec.unscale_command(self.command(obs))
