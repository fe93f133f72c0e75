"""The course observation and reward: the observation layouts (OBS_LAYOUTS, OBS_UNITS),
observe / observe_columns / observe_one in the target gate's frame, and the per-period course
reward (step_reward) (numpy).

Split out of ``gate_sim.course`` (issue 18; docs/layout.md). Reward: ``docs/course.md``.
"""
from __future__ import annotations

import math

import numpy as np

from . import reward, spec
from .course_rules import PROGRESS_WEIGHT_PER_M, _to_frame, course_tables
from .reward import GATE_CRASH, GROUND_CRASH, OUT_OF_BOUNDS
from .spec import wrap_angle, wrap_float

#: Observation layouts by name: the paper's 8 values in the target gate's frame, optionally
#: followed by the next gate's pose in the target gate's frame, and then by the drone's position
#: in the frame of the gate it passed last (before the first gate: :func:`course_rules.
#: start_gate`, 4 m behind the start) and that gate's yaw in the target gate's frame.
OBS_LAYOUTS = {
    "gate": tuple(spec.STATE_NAMES),
    "gate+next": tuple(spec.STATE_NAMES) + ("next_x", "next_y", "next_z", "next_yaw"),
    "gate+next+passed": tuple(spec.STATE_NAMES) + ("next_x", "next_y", "next_z", "next_yaw",
                                                   "passed_x", "passed_y", "passed_z",
                                                   "passed_yaw"),
}
OBS_UNITS = {
    "gate": tuple(spec.STATE_UNITS),
    "gate+next": tuple(spec.STATE_UNITS) + ("m", "m", "m", "rad"),
    "gate+next+passed": tuple(spec.STATE_UNITS) + ("m", "m", "m", "rad", "m", "m", "m", "rad"),
}


def passed_columns(S, P, target_yaw):
    """The ``passed_*`` values (4, k): the positions of ``S`` (8, k) in the frames of the passed
    gates ``P`` (6, k: ``x, y, z, yaw, cos, sin``) and their yaw less ``target_yaw`` (k,)."""
    px, py, pz = _to_frame(S[0], S[1], S[2], P[0], P[1], P[2], P[4], P[5])
    return px, py, pz, wrap_angle(P[3] - target_yaw)


def obs_layout_names(layout):
    """The input names of observation layout ``layout`` ("gate", "gate+next" or
    "gate+next+passed")."""
    try:
        return OBS_LAYOUTS[layout]
    except (KeyError, TypeError):
        raise ValueError("observation layout must be one of %s, got %r"
                         % (sorted(OBS_LAYOUTS), layout))


def observe_columns(batch, S, target, layout, tg=None, rows=None):
    """:func:`observe` on a component-first world state ``S`` (8, N) (``tg``: the target's
    arrays, if at hand; ``rows``: ``S`` and ``target`` are of those drones only)."""
    names = obs_layout_names(layout)
    tx, ty, tz, tyaw, c, s = batch.target_arrays(target, rows) if tg is None else tg
    out = np.empty((S.shape[1], len(names)))
    out[:, 0], out[:, 1], out[:, 2] = _to_frame(S[0], S[1], S[2], tx, ty, tz, c, s)
    out[:, 3] = wrap_angle(S[3] - tyaw)
    out[:, 4] = c * S[4] + s * S[5]
    out[:, 5] = -s * S[4] + c * S[5]
    out[:, 6] = S[6]
    out[:, 7] = S[7]
    if len(names) > 8:
        r = batch.rows if rows is None else rows
        out[:, 8:12] = batch.nxt[r, target]
        if len(names) > 12:
            out[:, 12], out[:, 13], out[:, 14], out[:, 15] = passed_columns(
                S, batch.pas[:, r, target], tyaw)
    return out


def observe(batch, world_state, target, layout="gate"):
    """Course observations of N drones: the paper's 8 values in the target gate's frame
    (``[x, y, z, yaw, vx, vy, vz, yaw_rate]``), for ``"gate+next"`` followed by the next gate's
    pose ``[x, y, z, yaw]`` in the target gate's frame (past the last gate: the virtual gate
    :data:`VIRTUAL_GATE_DISTANCE_M` straight beyond it), for ``"gate+next+passed"`` then by the
    drone's position in the passed gate's frame and that gate's yaw in the target's frame.

    :param world_state: (N, 8) world ENU states. :param target: (N,) target indices.
    :return: (N, 8), (N, 12) or (N, 16) float64 (names: :data:`OBS_LAYOUTS`).
    """
    S = np.asarray(world_state, dtype=np.float64).T
    return observe_columns(batch, S, np.asarray(target, dtype=np.int64), layout)


def step_reward(x, y, z, yaw, vx, progress_m, passed, cross_y, cross_z, outcome,
                progress_weight=PROGRESS_WEIGHT_PER_M, additive=None, dist2=None):
    """The course reward of one period for N drones (docs/course.md), in the frame of the
    target gate the period started with.

    Algorithm 1's dense terms on the target-frame state after the period (yaw term; proximity
    while approaching, the passed / idle penalties otherwise), plus ``progress_weight`` times
    ``progress_m`` (how much the distance to the target centre shrank, m), plus at each pass
    Algorithm 1's success bonus (``SUCCESS_BONUS + CENTRE_BONUS * CENTRE_BASE^-(y^2 + z^2)`` with
    y, z at the crossing, and the yaw bonus); ``gate_crash`` / ``ground_crash`` cost
    ``CRASH_PENALTY``, ``out_of_bounds`` ``OUT_OF_BOUNDS_PENALTY``.

    :param additive: Algorithm 1's penalties that add up (:class:`Rules`): ``(crash, ground,
        oob)`` (N,) bool masks (:func:`events_columns`); None: one penalty by ``outcome``.
    :param dist2: ``x * x + y * y + z * z``, if at hand.
    :return: (N,) float64 rewards.
    """
    ayaw = np.abs(yaw)
    r = reward.YAW_WEIGHT * (math.pi / 4.0 - ayaw)
    approach = (x < 0.0) & (vx > 0.0)
    if dist2 is None:
        dist2 = x * x + y * y + z * z
    prox = reward.PROXIMITY_WEIGHT * (1.0 - dist2 / reward.PROXIMITY_NORM_M2)
    # r + prox while approaching, else r - the passed / idle penalty (r + (-p) == r - p)
    r += np.where(approach, prox, np.where(x > 0.0, _NEG_PASSED, _NEG_IDLE))
    if progress_weight:
        r += progress_weight * progress_m
    if np.count_nonzero(passed):
        # Python float power on the (rare) pass rows: the same bits for any N
        idx = np.flatnonzero(passed)
        bonus = [reward.SUCCESS_BONUS
                 + reward.CENTRE_BONUS * reward.CENTRE_BASE ** (-(a * a + b * b))
                 + (reward.YAW_BONUS * (1.0 - 3.0 * w / math.pi)
                    if w < reward.YAW_BONUS_LIMIT_RAD else 0.0)
                 for a, b, w in zip(cross_y[idx].tolist(), cross_z[idx].tolist(),
                                    ayaw[idx].tolist())]
        r[idx] += bonus
    # the penalties on the (rare) rows that have them: r[m] - p, as np.where(m, r - p, r)
    if additive is not None:
        for mask, penalty in zip(additive, _ADDITIVE_PENALTIES):
            if np.count_nonzero(mask):
                r[mask] -= penalty
        return r
    if np.count_nonzero(outcome):
        crash = (outcome == GATE_CRASH) | (outcome == GROUND_CRASH)
        r[crash] -= reward.CRASH_PENALTY
        r[outcome == OUT_OF_BOUNDS] -= reward.OUT_OF_BOUNDS_PENALTY
    return r


_NEG_PASSED, _NEG_IDLE = -reward.PASSED_PENALTY, -reward.IDLE_PENALTY
_ADDITIVE_PENALTIES = (reward.CRASH_PENALTY, reward.CRASH_PENALTY, reward.OUT_OF_BOUNDS_PENALTY)


def observe_one(course, state, target, layout="gate", frame=None, passed_course=None):
    """:func:`observe` of one drone in Python floats (the same bits): ``state`` (8,) in the
    course frame, ``frame`` the first five values if at hand (:func:`period_tables`, while the
    target stays); ``passed_course``: the course whose gate is the passed one (default
    ``course``; the real one once seen, with the gates off their survey).
    :return: float64 (8,), (12,) or (16,)."""
    tx, ty, tz, tyaw, c, s = course_tables(course)[0][target]
    vx, vy = float(state[4]), float(state[5])
    if frame is None:
        dx, dy = float(state[0]) - tx, float(state[1]) - ty
        frame = (c * dx + s * dy, -s * dx + c * dy, float(state[2]) - tz,
                 wrap_float(float(state[3]) - tyaw), c * vx + s * vy)
    obs = [*frame, -s * vx + c * vy, float(state[6]), float(state[7])]
    if layout != "gate":
        nxt = course._cache.get("nxt")
        if nxt is None:
            nxt = course._cache["nxt"] = course.batch().nxt[0].tolist()
        obs += nxt[target]
        if layout != "gate+next":
            pc = course if passed_course is None else passed_course
            pas = pc._cache.get("pas")
            if pas is None:
                pas = pc._cache["pas"] = pc.batch().pas[:, 0].T.tolist()
            px, py, pz, pyaw, pc_, ps_ = pas[target]
            dx, dy = float(state[0]) - px, float(state[1]) - py
            obs += [pc_ * dx + ps_ * dy, -ps_ * dx + pc_ * dy, float(state[2]) - pz,
                    wrap_float(pyaw - tyaw)]
    return np.array(obs)
