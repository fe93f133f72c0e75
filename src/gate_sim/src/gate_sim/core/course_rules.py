"""The course rules: how an episode on a course is judged (Rules, COURSE_RULES, PAPER_RULES),
the outcome codes, the gate geometry, the N drones' courses as arrays (CourseBatch), the gate
pass / crash events (events_columns, gate_events) and one period of one drone in Python floats
(period_one, period_tables, course_tables); the lap-time lower bound (numpy).

Split out of ``gate_sim.course`` (issue 18; docs/layout.md). Format, rules and reward:
``docs/course.md``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from . import reward, spec
from .frames import GatePose, world_to_gate_vector
from .reward import GATE_CRASH, GROUND_CRASH, NONE, OUT_OF_BOUNDS, TIMEOUT
from .spec import wrap_angle, wrap_float

#: Distance of the virtual gate(s) straight beyond the last gate, m, and of :func:`start_gate`
#: behind the start (re-exported by :mod:`gate_sim.core.course_file`, where courses use it).
VIRTUAL_GATE_DISTANCE_M = 4.0

# -- outcome codes: gate_sim.reward's integers, code 1 means "finished" on a course --------------
#: The course is complete: the last gate was passed (same code as ``reward.SUCCESS``).
FINISHED = reward.SUCCESS
#: Outcome names by code; ``reward.episode_end`` splits them into terminated / truncated.
COURSE_OUTCOMES = ("none", "finished", "gate_crash", "ground_crash", "out_of_bounds", "timeout")
assert COURSE_OUTCOMES[GATE_CRASH] == reward.OUTCOMES[GATE_CRASH]
assert COURSE_OUTCOMES[TIMEOUT] == reward.OUTCOMES[TIMEOUT]

#: Reward per metre the distance to the target gate's centre shrinks in a period (1/m; the course
#: reward, docs/course.md; Algorithm 1's constants stay in gate_sim.core.reward).
PROGRESS_WEIGHT_PER_M = 1.0


@dataclass(frozen=True)
class Rules:
    """How an episode on a course is judged; the paper's single gate and a race course differ
    only here (docs/course.md "Rules").

    :param pass_rule: ``"crossing"``: the drone centre crosses the target gate's plane with the
        drone box inside the opening; ``"overlap"``: the paper's success, the drone box overlaps
        the gate box inside the opening (Algorithm 1).
    :param additive_penalties: Algorithm 1's penalties, which add up (a ground crash is also out
        of bounds); else one penalty by outcome.
    :param outcome_names: names of the outcome codes (code 1 is "success" or "finished").
    :param random_start: starts drawn from ``SimConfig.start_region`` (the paper's), else the
        course's start, at rest.
    :param progress_weight: the reward's progress weight, 1/m (0: Algorithm 1 alone); the envs'
        ``progress_weight`` argument overrides it.
    """

    pass_rule: str = "crossing"
    additive_penalties: bool = False
    outcome_names: Tuple[str, ...] = COURSE_OUTCOMES
    random_start: bool = False
    progress_weight: float = PROGRESS_WEIGHT_PER_M

    def __post_init__(self):
        if self.pass_rule not in ("crossing", "overlap"):
            raise ValueError("pass_rule must be 'crossing' or 'overlap', got %r"
                             % (self.pass_rule,))


#: A race course's rules.
COURSE_RULES = Rules()
#: The paper's single gate: box-overlap success, Algorithm 1's penalties, its start region and
#: outcome names, no progress term (with :func:`paper_course`).
PAPER_RULES = Rules("overlap", True, reward.OUTCOMES, True, 0.0)


# -- geometry, from spec.py ---------------------------------------------------------------------
_OX, _OY, _OZ = (float(v) for v in reward.OVERLAP_M)  # box-overlap distances, m
_SY, _SZ = reward.SUCCESS_Y_M, reward.SUCCESS_Z_M  # drone box inside the opening, m
_OVERLAP3 = np.array([[_OX], [_OY], [_OZ]])  # the same, as columns for (3, N) arrays
_OPENING2 = np.array([[_SY], [_SZ]])
_GHX, _GHY, _GHZ = (float(v) for v in spec.GATE_HALF_M)
_DHX, _DHY, _DHZ = (float(v) for v in spec.DRONE_HALF_M)
_GATE_REACH_M2 = 4.0 * (_GHX * _GHX + _GHY * _GHY)  # (2 half diagonals of the footprint)^2


def _gate_extent_xy(g):
    """Half extents (x, y) in the world of the gate box's footprint, m."""
    c, s = abs(math.cos(g.yaw)), abs(math.sin(g.yaw))
    return c * _GHX + s * _GHY, s * _GHX + c * _GHY


def gates_overlap(g1, g2):
    """True when the boxes of two gates overlap (separating axes in xy, interval in z)."""
    if abs(g1.z - g2.z) >= 2.0 * _GHZ:
        return False
    dx, dy = g2.x - g1.x, g2.y - g1.y
    if dx * dx + dy * dy >= _GATE_REACH_M2:  # farther apart than two half diagonals
        return False
    d = (dx, dy)
    axes1 = ((math.cos(g1.yaw), math.sin(g1.yaw)), (-math.sin(g1.yaw), math.cos(g1.yaw)))
    axes2 = ((math.cos(g2.yaw), math.sin(g2.yaw)), (-math.sin(g2.yaw), math.cos(g2.yaw)))
    for ax in axes1 + axes2:
        r = 0.0
        for u, v in (axes1, axes2):
            r += _GHX * abs(u[0] * ax[0] + u[1] * ax[1]) + _GHY * abs(v[0] * ax[0] + v[1] * ax[1])
        if abs(d[0] * ax[0] + d[1] * ax[1]) >= r:
            return False
    return True


def _drone_touches_gate(pos, g):
    """True when the drone box at world ``pos`` overlaps the gate's box (opening included)."""
    dx, dy = pos[0] - g.x, pos[1] - g.y
    c, s = math.cos(g.yaw), math.sin(g.yaw)
    return abs(c * dx + s * dy) < _OX and abs(-s * dx + c * dy) < _OY and abs(pos[2] - g.z) < _OZ


def segment_clears_gate(p0, p1, g, clearance_m):
    """True when the straight segment ``p0 -> p1`` (world, m) stays at least ``clearance_m``
    from gate ``g``'s frame, checked conservatively: the segment must not enter the gate's outer
    box (``spec.GATE_BOX_M``, the frame and its opening) grown by ``clearance_m`` on every side
    (an open box, slab test in the gate's frame). Outside that grown box a point is more than
    ``clearance_m`` from the frame along some axis, so the Euclidean clearance is at least
    ``clearance_m`` (up to sqrt(3) times more near the grown box's corners). With a clearance
    of 0.49 m or more (``spec.GATE_OPENING_M`` z / 2) no such segment flies through the
    gate's opening either: every point of the opening is nearer than that to the frame."""
    c, s = math.cos(g.yaw), math.sin(g.yaw)
    ax, ay = p0[0] - g.x, p0[1] - g.y
    bx, by = p1[0] - g.x, p1[1] - g.y
    a = (c * ax + s * ay, -s * ax + c * ay, p0[2] - g.z)
    b = (c * bx + s * by, -s * bx + c * by, p1[2] - g.z)
    r = float(clearance_m)
    t0, t1 = 0.0, 1.0
    for ak, bk, hk in ((a[0], b[0], _GHX + r), (a[1], b[1], _GHY + r), (a[2], b[2], _GHZ + r)):
        dk = bk - ak
        if dk == 0.0:
            if not -hk < ak < hk:
                return True  # parallel to this slab and outside it
            continue
        u0, u1 = (-hk - ak) / dk, (hk - ak) / dk
        if u0 > u1:
            u0, u1 = u1, u0
        if u0 > t0:
            t0 = u0
        if u1 < t1:
            t1 = u1
        if t0 >= t1:
            return True
    return False


def segment_violations(course, clearance_m):
    """``[(segment, gate), ...]``: the straight segments (0: start -> gates[0], i: gates[i - 1]
    -> gates[i]) that do not clear gate ``gate``'s frame by ``clearance_m``
    (:func:`segment_clears_gate`), over every gate but the segment's own end gates; ``[]``
    when the course keeps every segment clear (issue 20's flyability rule for long courses)."""
    pts = [tuple(float(v) for v in course.start[:3])] + [
        (g.x, g.y, g.z) for g in course.gates]
    out = []
    for i in range(course.n_gates):
        for j, g in enumerate(course.gates):
            if j == i or j == i - 1:
                continue
            if not segment_clears_gate(pts[i], pts[i + 1], g, clearance_m):
                out.append((i, j))
    return out


# -- lap-time lower bound -----------------------------------------------------------------------
def lap_time_lower_bound_s(course):
    """Lap-time lower bound, s: per segment (start -> gate 0, gate i -> gate i+1) the largest
    over x, y, z of |delta| / v_max in the target gate's frame (v_max = ``spec.ACTION_SCALE[:3]``,
    the command limits), summed over the segments."""
    vmax = spec.ACTION_SCALE[:3]
    p = np.asarray(course.start[:3], dtype=np.float64)
    total = 0.0
    for g in course.gates:
        d = world_to_gate_vector(g.position - p, g)
        total += float(np.max(np.abs(d) / vmax))
        p = g.position
    return total


# -- the geometry rules, vectorised ---------------------------------------------------------------
class CourseBatch(object):
    """The gates of N drones' courses as padded arrays, for :func:`gate_events` and
    :func:`observe` (one course per drone; :meth:`set` replaces a drone's course).

    ``g*`` arrays (N, G): the real gates (``real`` masks the padding); ``t*`` arrays (N, G + 2):
    target lookup, gates then the two virtual gates beyond the last; ``nxt`` (N, G + 1, 4): the
    pose ``[x, y, z, yaw]`` of gate j + 1 in gate j's frame; ``pas`` (6, N, G + 2): the gate
    passed before target j (``x, y, z, yaw, cos, sin``; before gate 0 :func:`start_gate`).
    """

    def __init__(self, courses, capacity=None):
        courses = list(courses)
        if not courses:
            raise ValueError("a CourseBatch needs at least one course")
        self.n = n = len(courses)
        self.capacity = g = max([c.n_gates for c in courses] + [int(capacity or 0)])
        self.rows = np.arange(n)
        self.courses = [None] * n
        self.n_gates = np.zeros(n, dtype=np.int64)
        self.real = np.zeros((n, g), dtype=bool)
        self.gx, self.gy, self.gz = np.zeros((n, g)), np.zeros((n, g)), np.zeros((n, g))
        self.gc, self.gs = np.ones((n, g)), np.zeros((n, g))
        self.t = np.zeros((6, n, g + 2))  # x, y, z, yaw, cos, sin
        self.nxt = np.zeros((n, g + 1, 4))
        self.pas = np.zeros((6, n, g + 2))
        self.lo, self.hi = np.zeros((3, n)), np.zeros((3, n))
        self.floor = np.zeros(n)
        for i, c in enumerate(courses):
            self.set(i, c)

    def set(self, i, course):
        """Make ``course`` drone ``i``'s course (the arrays grow when it has more gates)."""
        if course.n_gates > self.capacity:
            courses = list(self.courses)
            courses[i] = course
            self.__dict__.update(CourseBatch(courses, capacity=course.n_gates).__dict__)
            return
        ng, g = course.n_gates, self.capacity
        self.courses[i] = course
        self.n_gates[i] = ng
        self.real[i] = np.arange(g) < ng
        ext = [course.gate(j) for j in range(ng + 2)]
        ext += [ext[-1]] * (g + 2 - len(ext))
        for j, gp in enumerate(ext):
            c, s = math.cos(gp.yaw), math.sin(gp.yaw)
            self.t[:, i, j] = (gp.x, gp.y, gp.z, gp.yaw, c, s)
            if j < g:
                self.gx[i, j], self.gy[i, j], self.gz[i, j] = gp.x, gp.y, gp.z
                self.gc[i, j], self.gs[i, j] = c, s
        self.pas[:, i, 1:] = self.t[:, i, :-1]
        sg = start_gate(course)
        self.pas[:, i, 0] = (sg.x, sg.y, sg.z, sg.yaw, math.cos(sg.yaw), math.sin(sg.yaw))
        for j in range(g + 1):
            a, b = ext[j], ext[j + 1]
            dx, dy = b.x - a.x, b.y - a.y
            c, s = self.t[4, i, j], self.t[5, i, j]
            self.nxt[i, j] = (c * dx + s * dy, -s * dx + c * dy, b.z - a.z,
                              float(wrap_angle(b.yaw - a.yaw)))
        self.lo[:, i], self.hi[:, i] = course.flight_volume[:, 0], course.flight_volume[:, 1]
        self.floor[i] = course.floor_z

    def tables(self, i):
        """Drone ``i``'s course as :func:`course_tables`."""
        return course_tables(self.courses[i])

    def target_table(self, target, rows=None):
        """(6, N) ``x, y, z, yaw, cos, sin`` of each drone's target gate (virtual past the end);
        with ``rows``, of those drones only (``target`` then holds their targets)."""
        return self.t[:, self.rows if rows is None else rows, target]

    def target_arrays(self, target, rows=None):
        """:meth:`target_table` as a tuple of six (N,) arrays."""
        return tuple(self.target_table(target, rows))


def start_gate(course):
    """The virtual gate "passed" before the first one (the ``gate+next+passed`` observation's
    passed gate while gate 0 is the target): :data:`~gate_sim.core.course_file.
    VIRTUAL_GATE_DISTANCE_M` behind the start along the heading start -> gate 0, facing it, so
    the drone starts that far past it, centred."""
    x, y, z = (float(v) for v in course.start[:3])
    g = course.gates[0]
    h = math.atan2(g.y - y, g.x - x)
    d = VIRTUAL_GATE_DISTANCE_M
    return GatePose(x - d * math.cos(h), y - d * math.sin(h), z, h)


def _to_frame(px, py, pz, gx, gy, gz, c, s):
    dx, dy = px - gx, py - gy
    return c * dx + s * dy, c * dy - s * dx, pz - gz  # (c * dy - s * dx == -s * dx + c * dy)


def events_columns(batch, x0, y0, z0, x1, y1, z1, target, overlap_rule=False, tg=None,
                   before=None, p1=None):
    """:func:`gate_events` on (N,) coordinate arrays (the envs' component-first layout); also
    returns the target-frame positions before / after and the target's arrays.

    :param overlap_rule: the ``"overlap"`` pass rule (:class:`Rules`), else ``"crossing"``.
    :param tg: the target's arrays (:meth:`CourseBatch.target_arrays`), if at hand.
    :param before: the target-frame ``(x, y, z)`` before the period, if at hand (then ``x0, y0,
        z0`` are not used). :param p1: ``x1, y1, z1`` as one (3, N) array, if at hand.
    :return: dict ``outcome, passed, cross_y, cross_z, before (x, y, z), after (x, y, z),
        target (x, y, z, yaw, cos, sin), crash, ground, oob`` (these three: (N,) bool) and
        ``after_xyz`` (``after`` as one (3, N) array).
    """
    b = batch
    if tg is None:
        tg = b.target_arrays(target)
    tx, ty, tz, _, tc, ts = tg
    xa, ya, za = _to_frame(x0, y0, z0, tx, ty, tz, tc, ts) if before is None else before
    P = np.empty((3,) + np.shape(x1))  # the target-frame position after the period
    dx, dy = x1 - tx, y1 - ty
    np.multiply(tc, dx, out=P[0])  # (_to_frame's operations, without temporaries)
    P[0] += ts * dy
    np.multiply(tc, dy, out=P[1])
    P[1] -= ts * dx
    np.subtract(z1, tz, out=P[2])
    xb, yb, zb = P
    A = np.abs(P)
    real = target < b.n_gates
    # the drone box overlaps the target gate's box (a real gate) ...
    near = A < _OVERLAP3
    box = near[0] & near[1]
    box &= near[2]
    box &= real
    opening = A[1:] <= _OPENING2  # ... with the drone box inside the opening
    inside = opening[0] & opening[1]
    if overlap_rule:
        yc, zc = yb, zb
        passed = box & inside
    else:
        crossed = (xa < 0.0) & (xb >= 0.0) & real
        if np.count_nonzero(crossed):  # (np.count_nonzero: the cheapest "any" on a mask)
            den = np.where(crossed, xb - xa, 1.0)
            t = np.where(crossed, -xa / den, 0.0)
            yc = ya + t * (yb - ya)
            zc = za + t * (zb - za)
            passed = crossed & (np.abs(yc) <= _SY) & (np.abs(zc) <= _SZ)
        else:  # no crossing: the crossing point is the start (t = 0)
            yc, zc, passed = ya, za, crossed
    # every real gate's frame, passed ones included: drone box overlaps the gate box outside
    # its opening (gate_sim.core.reward's box test)
    if b.capacity == 1:  # each drone's one gate is its target while it flies: its frame (same bits)
        crash = box & ~inside
    else:
        DX, DY = x1[:, None] - b.gx, y1[:, None] - b.gy
        ay = np.abs(b.gc * DY - b.gs * DX)
        az = np.abs(z1[:, None] - b.gz)
        overlap = (np.abs(b.gc * DX + b.gs * DY) < _OX) & (ay < _OY) & (az < _OZ) & b.real
        crash = (overlap & ((ay > _SY) | (az > _SZ))).any(axis=1)
    ground = z1 < b.floor
    p1 = np.stack((x1, y1, z1)) if p1 is None else p1
    o = p1 < b.lo
    o |= p1 > b.hi
    oob = o[0] | o[1] | o[2]
    outcome = np.zeros(x1.shape, dtype=np.int8)
    if np.count_nonzero(passed):
        outcome[passed & (target + 1 >= b.n_gates)] = FINISHED
    ended = crash | ground | oob
    if np.count_nonzero(ended):
        outcome[oob] = OUT_OF_BOUNDS
        outcome[ground] = GROUND_CRASH
        outcome[crash] = GATE_CRASH
        passed &= ~ended
    return {"outcome": outcome, "passed": passed, "cross_y": yc, "cross_z": zc,
            "before": (xa, ya, za), "after": (xb, yb, zb), "target": tg, "crash": crash,
            "ground": ground, "oob": oob, "after_xyz": P}


def gate_events(batch, prev_pos, pos, target):
    """The course rules for N drones over one period (issue 11).

    Pass: the drone centre crosses the target gate's plane (gate-frame x from < 0 to >= 0) with
    the drone box inside the opening at the crossing (centre interpolated linearly; |y| <=
    ``reward.SUCCESS_Y_M``, |z| <= ``reward.SUCCESS_Z_M``). ``gate_crash``: the drone box
    overlaps any gate's box outside its opening (passed gates stay solid; flying through a
    non-target gate's opening does nothing). ``ground_crash``: centre below ``floor_z``.
    ``out_of_bounds``: centre outside the flight volume. Precedence gate_crash > ground_crash >
    out_of_bounds > finished. The timeout is the caller's (:class:`CourseProgress`).

    :param batch: :class:`CourseBatch` of the N drones' courses.
    :param prev_pos, pos: (N, 3) world positions before / after the period, m.
    :param target: (N,) target gate indices (``n_gates``: finished, the virtual gate).
    :return: ``(outcome (N,) int8, passed (N,) bool, cross_yz (N, 2))``; ``passed`` marks the
        target gate passed this period (``FINISHED`` when it was the last).
    """
    p0, p1 = np.asarray(prev_pos, dtype=np.float64), np.asarray(pos, dtype=np.float64)
    target = np.asarray(target, dtype=np.int64)
    ev = events_columns(batch, p0[:, 0], p0[:, 1], p0[:, 2], p1[:, 0], p1[:, 1], p1[:, 2],
                        target)
    return ev["outcome"], ev["passed"], np.stack([ev["cross_y"], ev["cross_z"]], axis=1)


# -- one drone ----------------------------------------------------------------------------------
def course_tables(course):
    """Python-float tables of ``course`` for :func:`period_one` (cached): targets ``(x, y, z,
    yaw, cos, sin)`` (gates then the two virtual ones), real gates ``(x, y, z, cos, sin)``,
    volume ``(lo, hi)`` and floor; the same numbers as :class:`CourseBatch`."""
    t = course._cache.get("tables")
    if t is None:
        b = course.batch()
        n = course.n_gates
        targets = [tuple(float(v) for v in b.t[:, 0, j]) for j in range(n + 2)]
        gates = [(float(b.gx[0, j]), float(b.gy[0, j]), float(b.gz[0, j]), float(b.gc[0, j]),
                  float(b.gs[0, j])) for j in range(n)]
        t = course._cache["tables"] = (targets, gates, b.lo[:, 0].tolist(), b.hi[:, 0].tolist(),
                                       float(b.floor[0]), n)
    return t


def period_one(course, x0, y0, z0, s, target, rules=COURSE_RULES, progress_weight=None):
    """One drone's period in Python floats: :func:`events_columns` then :func:`step_reward`, the
    same operations (and bits) as the vectorised envs, without numpy's per-call cost.

    :param x0, y0, z0: world position before the period, m. :param s: the world state after it
        (8 values). :param target: the target gate index at the period's start.
    :param progress_weight: default ``rules.progress_weight``.
    :return: ``(reward, outcome code, passed)`` (no timeout: the caller's).
    """
    if progress_weight is None:
        progress_weight = rules.progress_weight
    return period_tables(course_tables(course), x0, y0, z0, s, target, rules, progress_weight)[:3]


def period_tables(tables, x0, y0, z0, s, target, rules, progress_weight):
    """:func:`period_one` on the course's :func:`course_tables`; also returns the state after the
    period in the frame of the target it started with: ``(reward, outcome, passed, (x, y, z, yaw,
    vx))`` (the observation's first five values while the target stays)."""
    targets, gates, lo, hi, floor, n = tables
    tx, ty, tz, tyaw, c, sn = targets[target]
    x1, y1, z1 = float(s[0]), float(s[1]), float(s[2])
    dx, dy = x0 - tx, y0 - ty
    xa, ya, za = c * dx + sn * dy, -sn * dx + c * dy, z0 - tz
    dx, dy = x1 - tx, y1 - ty
    xb, yb, zb = c * dx + sn * dy, -sn * dx + c * dy, z1 - tz
    live = target < n
    if rules.pass_rule == "overlap":
        yc, zc = yb, zb
        ayb, azb = abs(yb), abs(zb)
        passed = (live and abs(xb) < _OX and ayb < _OY and azb < _OZ and ayb <= _SY
                  and azb <= _SZ)
    else:
        passed = False
        if xa < 0.0 and xb >= 0.0 and live:
            t = -xa / (xb - xa)
            yc, zc = ya + t * (yb - ya), za + t * (zb - za)
            passed = abs(yc) <= _SY and abs(zc) <= _SZ
    crash = False
    for gx, gy, gz, gc, gs in gates:
        DX, DY = x1 - gx, y1 - gy
        ay, az = abs(gc * DY - gs * DX), abs(z1 - gz)
        if abs(gc * DX + gs * DY) < _OX and ay < _OY and az < _OZ and (ay > _SY or az > _SZ):
            crash = True
            break
    ground = z1 < floor
    oob = (x1 < lo[0] or x1 > hi[0] or y1 < lo[1] or y1 > hi[1] or z1 < lo[2] or z1 > hi[2])
    outcome = (GATE_CRASH if crash else GROUND_CRASH if ground else OUT_OF_BOUNDS if oob
               else FINISHED if passed and target + 1 >= n else NONE)
    passed = passed and not (crash or ground or oob)
    # the reward (step_reward's operations)
    yaw = wrap_float(float(s[3]) - tyaw)
    vx = c * float(s[4]) + sn * float(s[5])
    ayaw = abs(yaw)
    r = reward.YAW_WEIGHT * (math.pi / 4.0 - ayaw)
    if xb < 0.0 and vx > 0.0:
        r = r + reward.PROXIMITY_WEIGHT * (1.0 - (xb * xb + yb * yb + zb * zb)
                                           / reward.PROXIMITY_NORM_M2)
    elif xb > 0.0:
        r = r - reward.PASSED_PENALTY
    else:
        r = r - reward.IDLE_PENALTY
    if progress_weight:
        r = r + progress_weight * (math.sqrt(xa * xa + ya * ya + za * za)
                                   - math.sqrt(xb * xb + yb * yb + zb * zb))
    if passed:
        centre = reward.CENTRE_BASE ** (-(yc * yc + zc * zc))
        r += (reward.SUCCESS_BONUS + reward.CENTRE_BONUS * centre
              + (reward.YAW_BONUS * (1.0 - 3.0 * ayaw / math.pi)
                 if ayaw < reward.YAW_BONUS_LIMIT_RAD else 0.0))
    if rules.additive_penalties:
        r = r - reward.CRASH_PENALTY * crash - reward.CRASH_PENALTY * ground \
            - reward.OUT_OF_BOUNDS_PENALTY * oob
    elif outcome == GATE_CRASH or outcome == GROUND_CRASH:
        r = r - reward.CRASH_PENALTY
    elif outcome == OUT_OF_BOUNDS:
        r = r - reward.OUT_OF_BOUNDS_PENALTY
    return r, outcome, passed, (xb, yb, zb, yaw, vx)
