"""The task's fixed numbers, in one place: timing, limits, geometry and action scaling (SI units).

Every package imports these; nothing else may restate them. Values: the paper (Thomas, Schroeder
and Black, "Implementing TD3 to train a Neural Network to fly a Quadcopter through an FPV Gate";
README, "The paper"), section "Gymnasium Environment". State / observation (gate frame):
``[x, y, z, yaw, vx, vy, vz, yaw_rate]`` (m, rad, m/s, rad/s); action: ``[vx, vy, vz, yaw_rate]``
normalised to [-1, 1].
"""
from __future__ import annotations

import math

import numpy as np

#: Simulation / control period Ts in seconds (50 Hz).
TS_S = 1.0 / 50.0

#: Episode length limit in steps (40 s at 50 Hz); reaching it truncates the episode.
MAX_EPISODE_STEPS = 2000

#: Names and units of the 8 state entries, in order.
STATE_NAMES = ("x", "y", "z", "yaw", "vx", "vy", "vz", "yaw_rate")
STATE_UNITS = ("m", "m", "m", "rad", "m/s", "m/s", "m/s", "rad/s")
STATE_DIM = 8
ACTION_DIM = 4
ACTION_NAMES = ("vx", "vy", "vz", "yaw_rate")
ACTION_UNITS = ("m/s", "m/s", "m/s", "rad/s")

#: Full-scale command per action axis: vx, vy, vz in m/s and yaw rate in rad/s.
ACTION_SCALE = np.array([2.0, 2.0, 1.0, math.pi / 2.0])

#: Deterministic first-order response times tau in seconds for vx, vy, vz, yaw rate.
TAU_NOMINAL_S = np.array([0.4, 0.4, 0.1, 0.1])
#: Stochastic model: tau drawn each episode, per axis, from U[low, high] (seconds).
TAU_LOW_S = np.array([0.35, 0.35, 0.08, 0.08])
TAU_HIGH_S = np.array([0.45, 0.45, 0.13, 0.13])

#: Bounds of the drone centre in the gate frame, metres: rows x, y, z; columns min, max.
BOUNDS_M = np.array([[-10.0, 2.0], [-3.0, 3.0], [-1.5, 2.5]])
#: Ground height (z minimum) in metres; below it the drone has crashed into the ground.
Z_GROUND_M = float(BOUNDS_M[2, 0])

#: Drone interference box, full size in metres (x, y, z).
DRONE_BOX_M = np.array([0.6, 0.6, 0.2])
#: Gate outer box, full size in metres (x = depth, y = width, z = height), centred at the origin.
GATE_BOX_M = np.array([0.15, 1.8, 1.22])
#: Thickness of the gate's frame walls in metres.
GATE_WALL_M = 0.12
#: Opening of the gate (y, z) in metres: outer size less both walls = 1.56 x 0.98.
GATE_OPENING_M = GATE_BOX_M[1:] - 2.0 * GATE_WALL_M

#: Half sizes, derived once.
DRONE_HALF_M = DRONE_BOX_M / 2.0
GATE_HALF_M = GATE_BOX_M / 2.0
GATE_OPENING_HALF_M = GATE_OPENING_M / 2.0

#: Gate-frame x beyond which the drone has passed the gate (its far face plus the drone half depth).
GATE_PASSED_X_M = float(GATE_HALF_M[0] + DRONE_HALF_M[0])

#: Default start region (gate frame): rows x, y, z, yaw; columns min, max. Starts are at rest.
START_REGION = np.array(
    [[-9.5, -3.0], [-2.5, 2.5], [-1.0, 2.0], [-math.pi / 4.0, math.pi / 4.0]]
)


def scale_action(action):
    """Map a normalised action in [-1, 1]^4 to SI velocity commands.

    This is the single place where the action scaling lives: the simulator, the trainer, the
    exported model's metadata and the flight node all call it.

    :param action: array of shape (..., 4), normalised actions ``[vx, vy, vz, yaw_rate]``.
    :return: float64 array of the same shape, clipped to [-1, 1] and then scaled by
        :data:`ACTION_SCALE` (m/s, m/s, m/s, rad/s).
    """
    a = np.array(action, dtype=np.float64)
    np.minimum(a, 1.0, out=a)  # np.clip(a, -1, 1), without its per-call overhead
    np.maximum(a, -1.0, out=a)
    return a * ACTION_SCALE


def unscale_command(command):
    """Inverse of :func:`scale_action`: SI commands to normalised [-1, 1]^4 (clipped)."""
    a = np.asarray(command, dtype=np.float64) / ACTION_SCALE
    np.minimum(a, 1.0, out=a)  # np.clip(a, -1, 1), without its per-call overhead
    np.maximum(a, -1.0, out=a)
    return a


def clamp_command(command):
    """Clamp SI velocity commands to the trained limits (+-ACTION_SCALE per axis)."""
    c = np.asarray(command, dtype=np.float64)
    return np.clip(c, -ACTION_SCALE, ACTION_SCALE)


def wrap_float(angle):
    """:func:`wrap_angle` of one Python float, as a float (the same bits)."""
    w = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return w - 2.0 * math.pi if w >= math.pi else w


def wrap_angle(angle):
    """Wrap angles (rad) to [-pi, pi): ``(angle + pi) % 2pi - pi``, +pi mapped to -pi."""
    if type(angle) is np.float64 or type(angle) is float:  # one angle: scalar math, same bits
        return np.asarray(wrap_float(float(angle)))
    a = np.asarray(angle, dtype=np.float64)
    s = a + math.pi
    w = s - math.pi  # == s % 2pi - pi (the same bits) where 0 <= s < 2pi: no remainder needed
    out = s < 0.0
    out |= s >= 2.0 * math.pi
    if np.count_nonzero(out):  # the remainder on the other rows only (NaN stays NaN)
        r = s[out] % (2.0 * math.pi) - math.pi
        # the float remainder can round up to exactly +pi for angles just below -pi
        w[out] = np.where(r >= math.pi, r - 2.0 * math.pi, r)
    return w
