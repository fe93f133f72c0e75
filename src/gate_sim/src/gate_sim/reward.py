"""The paper's reward and episode outcomes (Algorithm 1), for one drone and for N drones, and the
episode time limit (:func:`apply_timeout`).

:func:`reward_outcome` (Python floats) and :func:`reward_outcome_columns` (numpy) evaluate the
gate-frame state after a step in the same operation order; a test checks that they agree.
Outcome precedence: success / gate_crash, then ground_crash, then out_of_bounds; penalties add up.
"""
from __future__ import annotations

import math

import numpy as np

from . import spec

#: Outcome codes; index into :data:`OUTCOMES` for the name.
NONE, SUCCESS, GATE_CRASH, GROUND_CRASH, OUT_OF_BOUNDS, TIMEOUT = range(6)
OUTCOMES = ("none", "success", "gate_crash", "ground_crash", "out_of_bounds", "timeout")

#: Reward constants of Algorithm 1.
YAW_WEIGHT = 3e-4
PROXIMITY_WEIGHT = 4e-2
PROXIMITY_NORM_M2 = 15.0
PASSED_PENALTY = 5e-2
IDLE_PENALTY = 1e-2
SUCCESS_BONUS = 100.0
CENTRE_BONUS = 200.0
CENTRE_BASE = 100.0
YAW_BONUS = 100.0
YAW_BONUS_LIMIT_RAD = math.pi / 6.0
CRASH_PENALTY = 20.0
OUT_OF_BOUNDS_PENALTY = 5.0

#: Box overlap distances (x, y, z): the drone's and the gate's half sizes added, m.
OVERLAP_M = spec.DRONE_HALF_M + spec.GATE_HALF_M
_OX, _OY, _OZ = (float(v) for v in OVERLAP_M)
#: Success region: the drone inside the opening, |y| <= SUCCESS_Y_M and |z| <= SUCCESS_Z_M.
SUCCESS_Y_M = float(spec.GATE_OPENING_HALF_M[0] - spec.DRONE_HALF_M[1])  # |y| + 0.3 <= 0.78
SUCCESS_Z_M = float(spec.GATE_OPENING_HALF_M[1] - spec.DRONE_HALF_M[2])  # |z| + 0.1 <= 0.49
_SY, _SZ = SUCCESS_Y_M, SUCCESS_Z_M
_QUARTER_PI = math.pi / 4.0


def reward_outcome(x, y, z, yaw, vx, bounds=spec.BOUNDS_M):
    """Reward and outcome code of one step for one drone (Algorithm 1).

    :param x, y, z: gate-frame position after the step, m.
    :param yaw: gate-frame yaw, rad. :param vx: gate-frame x velocity, m/s.
    :param bounds: (3, 2) array of the drone-centre bounds, m.
    :return: ``(reward, outcome)``; outcome is one of the codes above (``NONE``: the episode goes
        on).
    """
    ayaw = abs(yaw)
    r = YAW_WEIGHT * (_QUARTER_PI - ayaw)
    if x < 0.0 and vx > 0.0:
        r += PROXIMITY_WEIGHT * (1.0 - (x * x + y * y + z * z) / PROXIMITY_NORM_M2)
    elif x > 0.0:
        r -= PASSED_PENALTY
    else:
        r -= IDLE_PENALTY
    outcome = NONE
    ay, az = abs(y), abs(z)
    if abs(x) < _OX and ay < _OY and az < _OZ:
        if ay <= _SY and az <= _SZ:
            r += SUCCESS_BONUS + CENTRE_BONUS * CENTRE_BASE ** (-(y * y + z * z))
            if ayaw < YAW_BONUS_LIMIT_RAD:
                r += YAW_BONUS * (1.0 - 3.0 * ayaw / math.pi)
            outcome = SUCCESS
        else:
            r -= CRASH_PENALTY
            outcome = GATE_CRASH
    if z < bounds[2][0]:
        r -= CRASH_PENALTY
        if outcome == NONE:
            outcome = GROUND_CRASH
    if (
        x < bounds[0][0] or x > bounds[0][1]
        or y < bounds[1][0] or y > bounds[1][1]
        or z < bounds[2][0] or z > bounds[2][1]
    ):
        r -= OUT_OF_BOUNDS_PENALTY
        if outcome == NONE:
            outcome = OUT_OF_BOUNDS
    return r, outcome


def reward_outcome_batch(state, bounds=spec.BOUNDS_M):
    """Vectorised :func:`reward_outcome` for states of shape (N, 8).

    :return: ``(reward (N,) float64, outcome (N,) int8)``.
    """
    return reward_outcome_columns(state[:, 0], state[:, 1], state[:, 2], state[:, 3], state[:, 4],
                                  bounds)


def reward_outcome_columns(x, y, z, yaw, vx, bounds=spec.BOUNDS_M):
    """:func:`reward_outcome_batch` on separate (N,) arrays of x, y, z, yaw and vx."""
    ayaw = np.abs(yaw)
    r = YAW_WEIGHT * (_QUARTER_PI - ayaw)
    approach = (x < 0.0) & (vx > 0.0)
    prox = PROXIMITY_WEIGHT * (1.0 - (x * x + y * y + z * z) / PROXIMITY_NORM_M2)
    r = np.where(approach, r + prox, np.where(x > 0.0, r - PASSED_PENALTY, r - IDLE_PENALTY))
    ay, az = np.abs(y), np.abs(z)
    overlap = (np.abs(x) < _OX) & (ay < _OY) & (az < _OZ)
    inside = (ay <= _SY) & (az <= _SZ)
    success = overlap & inside
    crash = overlap & ~inside
    outcome = np.zeros(x.shape, dtype=np.int8)
    if success.any():
        # Python float power on the (rare) success rows, so the batch equals the scalar bit for bit
        ys, zs = y[success].tolist(), z[success].tolist()
        bonus = np.zeros(x.shape)
        bonus[success] = [SUCCESS_BONUS + CENTRE_BONUS * CENTRE_BASE ** (-(a * a + b * b))
                          for a, b in zip(ys, zs)]
        r = np.where(success, r + bonus, r)
        yb = success & (ayaw < YAW_BONUS_LIMIT_RAD)
        r = np.where(yb, r + YAW_BONUS * (1.0 - 3.0 * ayaw / math.pi), r)
    r = np.where(crash, r - CRASH_PENALTY, r)
    ground = z < bounds[2][0]
    r = np.where(ground, r - CRASH_PENALTY, r)
    oob = (
        (x < bounds[0][0]) | (x > bounds[0][1])
        | (y < bounds[1][0]) | (y > bounds[1][1])
        | (z < bounds[2][0]) | (z > bounds[2][1])
    )
    r = np.where(oob, r - OUT_OF_BOUNDS_PENALTY, r)
    outcome[oob] = OUT_OF_BOUNDS
    outcome[ground] = GROUND_CRASH
    outcome[crash] = GATE_CRASH
    outcome[success] = SUCCESS
    return r, outcome


def apply_timeout(outcome, steps, max_steps):
    """The time limit: an episode still going (``NONE``) after ``max_steps`` steps times out.

    ``outcome`` is a code, or an (N,) array of codes with ``steps`` (N,) (changed in place);
    returns the outcome(s).
    """
    if isinstance(outcome, np.ndarray):
        outcome[(outcome == NONE) & (steps >= max_steps)] = TIMEOUT
        return outcome
    return TIMEOUT if outcome == NONE and steps >= max_steps else outcome


def episode_end(outcome):
    """``(terminated, truncated)`` of outcome code(s): a timeout truncates, any other outcome
    terminates."""
    if isinstance(outcome, np.ndarray):
        return (outcome != NONE) & (outcome != TIMEOUT), outcome == TIMEOUT
    return outcome != NONE and outcome != TIMEOUT, outcome == TIMEOUT


def step_outcome(state, steps, max_steps, bounds=spec.BOUNDS_M):
    """Reward and episode end of one step for one drone: Algorithm 1 on ``state`` (the gate-frame
    state after the step, 8 values) and the time limit (:func:`apply_timeout`).

    :param steps: steps taken in the episode, this one included.
    :return: ``(reward, outcome, terminated, truncated)``.
    """
    x, y, z, yaw, vx = (float(v) for v in state[:5])
    reward, outcome = reward_outcome(x, y, z, yaw, vx, bounds)
    outcome = apply_timeout(outcome, steps, max_steps)
    terminated, truncated = episode_end(outcome)
    return reward, outcome, terminated, truncated
