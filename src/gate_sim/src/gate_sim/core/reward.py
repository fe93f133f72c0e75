"""The paper's reward constants and outcome codes (Algorithm 1) and the episode time limit
(:func:`apply_timeout`, :func:`episode_end`). The rules and the reward themselves are
:mod:`gate_sim.course`'s (one implementation for the paper's gate and race courses;
``course.reward_outcome`` is Algorithm 1 of one gate-frame state).

Outcome precedence: gate_crash, then ground_crash, then out_of_bounds, then success; the paper's
penalties add up.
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
#: Success region: the drone inside the opening, |y| <= SUCCESS_Y_M and |z| <= SUCCESS_Z_M.
SUCCESS_Y_M = float(spec.GATE_OPENING_HALF_M[0] - spec.DRONE_HALF_M[1])  # |y| + 0.3 <= 0.78
SUCCESS_Z_M = float(spec.GATE_OPENING_HALF_M[1] - spec.DRONE_HALF_M[2])  # |z| + 0.1 <= 0.49


def apply_timeout(outcome, steps, max_steps):
    """The time limit: an episode still going (``NONE``) after ``max_steps`` steps times out.

    ``outcome`` is a code, or an (N,) array of codes with ``steps`` (N,) (changed in place);
    returns the outcome(s).
    """
    if isinstance(outcome, np.ndarray):
        late = steps >= max_steps
        if np.count_nonzero(late):
            outcome[late & (outcome == NONE)] = TIMEOUT
        return outcome
    return TIMEOUT if outcome == NONE and steps >= max_steps else outcome


def episode_end(outcome):
    """``(terminated, truncated)`` of outcome code(s): a timeout truncates, any other outcome
    terminates."""
    if isinstance(outcome, np.ndarray):
        return (outcome != NONE) & (outcome != TIMEOUT), outcome == TIMEOUT
    return outcome != NONE and outcome != TIMEOUT, outcome == TIMEOUT
