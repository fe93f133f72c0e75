"""The paper's reward constants and outcome codes (Algorithm 1), Algorithm 1 of a gate-frame
state (:func:`reward_outcome`, through :mod:`gate_sim.course`'s one implementation of the rules)
and the episode time limit (:func:`apply_timeout`).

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


def _paper(bounds):
    """The paper's course with drone-centre bounds ``bounds`` (cached per bounds)."""
    from .course import Course, GatePose

    key = tuple(float(v) for v in np.asarray(bounds, dtype=np.float64).ravel())
    c = _PAPER_COURSES.get(key)
    if c is None:
        b = np.array(key).reshape(3, 2)
        start = [0.5 * b[0, 0], 0.5 * (b[1, 0] + b[1, 1]), 0.5 * (b[2, 0] + b[2, 1]), 0.0]
        c = _PAPER_COURSES[key] = Course("paper", b, float(b[2, 0]), start,
                                         (GatePose(0.0, 0.0, 0.0, 0.0),), "paper",
                                         virtual_gate_m=0.0)
    return c


_PAPER_COURSES = {}


def reward_outcome(x, y, z, yaw, vx, bounds=spec.BOUNDS_M):
    """Reward and outcome code of one step for one drone (Algorithm 1): the gate task's period
    (:func:`gate_sim.course.period_one`) on the paper's course with its rules.

    :param x, y, z: gate-frame position after the step, m.
    :param yaw: gate-frame yaw, rad. :param vx: gate-frame x velocity, m/s.
    :param bounds: (3, 2) array of the drone-centre bounds, m.
    :return: ``(reward, outcome)``; outcome is one of the codes above (``NONE``: the episode goes
        on).
    """
    from .course import PAPER_RULES, period_one

    s = (x, y, z, yaw, vx, 0.0, 0.0, 0.0)
    r, outcome, _ = period_one(_paper(bounds), x, y, z, s, 0, PAPER_RULES, 0.0)
    return r, outcome


def reward_outcome_batch(state, bounds=spec.BOUNDS_M):
    """Vectorised :func:`reward_outcome` for states of shape (N, 8).

    :return: ``(reward (N,) float64, outcome (N,) int8)``.
    """
    return reward_outcome_columns(state[:, 0], state[:, 1], state[:, 2], state[:, 3], state[:, 4],
                                  bounds)


def reward_outcome_columns(x, y, z, yaw, vx, bounds=spec.BOUNDS_M):
    """:func:`reward_outcome_batch` on separate (N,) arrays of x, y, z, yaw and vx: the
    vectorised rules (:func:`gate_sim.course.events_columns`, :func:`~gate_sim.course.step_reward`)
    on the paper's course."""
    from .course import events_columns, step_reward

    x, y, z = (np.asarray(v, dtype=np.float64) for v in (x, y, z))
    target = np.zeros(x.shape, dtype=np.int64)
    ev = events_columns(_paper(bounds).batch(), x, y, z, x, y, z, target, True)
    xb, yb, zb = ev["after"]
    r = step_reward(xb, yb, zb, spec.wrap_angle(np.asarray(yaw, dtype=np.float64)),
                    np.asarray(vx, dtype=np.float64), 0.0, ev["passed"], ev["cross_y"],
                    ev["cross_z"], ev["outcome"], 0.0, (ev["crash"], ev["ground"], ev["oob"]))
    return r, ev["outcome"]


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
