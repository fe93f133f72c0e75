"""World ENU <-> gate frame conversions (REP-103), shared by the simulator, trainer and flight node.

A gate at world ``(gx, gy, gz)`` with yaw ``gyaw`` (about z, from east) has its frame at the gate
centre, x along the direction of passage, y left, z up: a world point maps as
``R(-gyaw) (p - g)``, a vector as ``R(-gyaw) v``; yaw is relative to the gate normal, yaw rate
unchanged. Only the yaw of a body orientation is used.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .spec import wrap_angle


@dataclass(frozen=True)
class GatePose:
    """Pose of the gate in the world ENU frame: position in m, yaw in rad."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0

    def __post_init__(self):
        for name in ("x", "y", "z", "yaw"):
            value = getattr(self, name)
            if not math.isfinite(float(value)):
                raise ValueError("gate pose %s must be finite, got %r" % (name, value))

    @property
    def position(self):
        return np.array([self.x, self.y, self.z], dtype=np.float64)

    def rotation(self):
        """3x3 rotation matrix gate -> world (about z by ``yaw``)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotate_xy(vec, angle):
    """Rotate the x, y components of ``vec`` (..., >=2) by ``angle`` rad about z."""
    v = np.array(vec, dtype=np.float64, copy=True)
    c, s = math.cos(angle), math.sin(angle)
    if v.ndim == 1:  # one vector (the nodes and the bridge, every period): Python floats, same bits
        x, y = float(v[0]), float(v[1])
        v[0], v[1] = c * x - s * y, s * x + c * y
        return v
    x, y = v[..., 0].copy(), v[..., 1].copy()
    v[..., 0] = c * x - s * y
    v[..., 1] = s * x + c * y
    return v


def world_to_gate_position(p_world, gate):
    """World ENU position(s) (..., 3) in m to gate-frame position(s)."""
    return _rotate_xy(np.asarray(p_world, dtype=np.float64) - gate.position, -gate.yaw)


def gate_to_world_position(p_gate, gate):
    """Gate-frame position(s) (..., 3) in m to world ENU."""
    return _rotate_xy(p_gate, gate.yaw) + gate.position


def world_to_gate_vector(v_world, gate):
    """World ENU vector(s) (..., 3) (velocity, command) to the gate frame."""
    return _rotate_xy(v_world, -gate.yaw)


def gate_to_world_vector(v_gate, gate):
    """Gate-frame vector(s) (..., 3) to world ENU."""
    return _rotate_xy(v_gate, gate.yaw)


def world_to_gate_yaw(yaw_world, gate):
    """World yaw (rad) to yaw relative to the gate normal, wrapped to [-pi, pi)."""
    return wrap_angle(np.asarray(yaw_world, dtype=np.float64) - gate.yaw)


def gate_to_world_yaw(yaw_gate, gate):
    """Gate-frame yaw (rad) to world yaw, wrapped to [-pi, pi)."""
    return wrap_angle(np.asarray(yaw_gate, dtype=np.float64) + gate.yaw)


def world_to_gate_state(position, yaw, velocity, yaw_rate, gate):
    """Assemble the 8-vector gate-frame state from world ENU quantities.

    :param position: (3,) world position, m.
    :param yaw: world yaw, rad.
    :param velocity: (3,) world linear velocity, m/s.
    :param yaw_rate: rad/s.
    :return: float64 array ``[x, y, z, yaw, vx, vy, vz, yaw_rate]`` in the gate frame.
    """
    s = np.empty(8, dtype=np.float64)
    s[0:3] = world_to_gate_position(position, gate)
    s[3] = world_to_gate_yaw(yaw, gate)
    s[4:7] = world_to_gate_vector(velocity, gate)
    s[7] = float(yaw_rate)
    return s


def gate_to_world_state(state, gate):
    """Inverse of :func:`world_to_gate_state`: returns (position, yaw, velocity, yaw_rate)."""
    s = np.asarray(state, dtype=np.float64)
    return (
        gate_to_world_position(s[0:3], gate),
        float(gate_to_world_yaw(s[3], gate)),
        gate_to_world_vector(s[4:7], gate),
        float(s[7]),
    )


def gate_command_to_world(command_gate, gate):
    """A gate-frame SI command ``[vx, vy, vz, yaw_rate]`` to world ENU (same layout)."""
    c = np.asarray(command_gate, dtype=np.float64)
    out = np.empty(4, dtype=np.float64)
    out[0:3] = gate_to_world_vector(c[0:3], gate)
    out[3] = c[3]
    return out


def world_command_to_gate(command_world, gate):
    """A world ENU command ``[vx, vy, vz, yaw_rate]`` to the gate frame (same layout)."""
    c = np.asarray(command_world, dtype=np.float64)
    out = np.empty(4, dtype=np.float64)
    out[0:3] = world_to_gate_vector(c[0:3], gate)
    out[3] = c[3]
    return out


def action_to_world_command(action, gate):
    """The one gate-frame command function: a normalised actor action ``[vx, vy, vz, yaw_rate]``
    to a world ENU SI command.

    It **clamps**: the action is clipped to [-1, 1] per axis before scaling
    (:func:`gate_sim.core.spec.scale_action`), so the gate-frame command never exceeds
    ``+-spec.ACTION_SCALE``, the trained limits. Used by the flight node and the training bridge.
    """
    from .spec import scale_action

    return gate_command_to_world(scale_action(action), gate)


def yaw_to_quaternion(yaw):
    """Yaw (rad) about z to a quaternion ``(x, y, z, w)`` with zero roll and pitch."""
    half = 0.5 * float(yaw)
    return (0.0, 0.0, math.sin(half), math.cos(half))


def quaternion_to_yaw(x, y, z, w):
    """Yaw (rad, ZYX convention) from a quaternion ``(x, y, z, w)``; need not be normalised."""
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
