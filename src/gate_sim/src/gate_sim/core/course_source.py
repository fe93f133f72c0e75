"""Where each episode's course comes from: the random course generator (random_course) and its
named ranges (GeneratorRanges: WIDE, the default, and LEGACY, issue 11's "v1"), a fixed or random
course per episode (CourseSource) and the course argument NAME|FILE|random:N[:RANGES]|paper
(parse_course_arg); ``main`` checks a course and prints a summary (numpy).

Split out of ``gate_sim.course`` (issue 18; docs/layout.md).
``python -m gate_sim.core.course_source FILE|NAME|random:N[:RANGES] [--seed S]`` checks a course
and prints a summary (exit 2 on bad input).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .course_file import (
    DEFAULT_VOLUME_M,
    Course,
    CourseError,
    course_from_dict,
    course_to_yaml,
    load_course,
    named_courses,
    paper_course,
)
from .course_rules import _DHZ, _GHZ, _drone_touches_gate, gates_overlap, segment_clears_gate
from .frames import GatePose
from .spec import wrap_angle

# -- the v1 ranges (issue 11), GeneratorRanges.LEGACY / "random:N:v1" ----------------------------
# (the start rules, RANDOM_FIRST_DISTANCE_M, RANDOM_START_HEIGHT_M and
# RANDOM_START_YAW_JITTER_RAD, are the wide ranges' too: gate_policy.flight checks a course
# start by them)
#: Horizontal distance start -> first gate, m (uniform).
RANDOM_FIRST_DISTANCE_M = (3.0, 8.0)
#: Horizontal distance gate -> next gate, m (uniform).
RANDOM_NEXT_DISTANCE_M = (3.0, 6.0)
#: Largest heading change from one segment to the next, rad (uniform in +-).
RANDOM_TURN_MAX_RAD = math.pi / 2.0
#: Gate centre height above the floor, m (uniform).
RANDOM_GATE_HEIGHT_M = (0.8, 2.2)
#: Gate yaw = segment heading + U(-x, x), rad (20 deg).
RANDOM_GATE_YAW_JITTER_RAD = math.radians(20.0)
#: Start height above the floor, m (uniform); the start is at rest.
RANDOM_START_HEIGHT_M = (0.8, 2.0)
#: Start yaw = heading to the first gate + U(-x, x), rad (30 deg).
RANDOM_START_YAW_JITTER_RAD = math.radians(30.0)
#: The start and every gate centre lie at least this far inside the volume horizontally, m.
RANDOM_MARGIN_M = 1.5
#: Candidate draws per gate before the whole course is drawn again (in blocks of
#: ``_RANDOM_BLOCK``), and whole courses before giving up.
RANDOM_GATE_TRIES = 256
_RANDOM_BLOCK = 64
RANDOM_COURSE_TRIES = 200


class CourseGenerationError(CourseError, RuntimeError):
    """The generator could not place a course within its tries (a :class:`CourseError`, so a
    ValueError: the CLI exits 2; also a RuntimeError, what it raised before issue 20)."""


def _pair(value, key, name, lo_min):
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError("GeneratorRanges %s: %s must be (min, max), got %r" % (name, key, value))
    if not (math.isfinite(a) and math.isfinite(b)) or not lo_min <= a <= b:
        raise ValueError("GeneratorRanges %s: %s must be finite (min, max) with %g <= min <= max, "
                         "got %r" % (name, key, lo_min, value))
    return (a, b)


@dataclass(frozen=True)
class GeneratorRanges:
    """The random course generator's ranges (:func:`random_course`; docs/course.md "Random
    courses"). Distances are horizontal, heights above the floor; a bad value is a ValueError
    (naming the field) when the ranges are made.

    :param name: the ranges' name in the course argument ``random:N:NAME``
        (:data:`GENERATOR_RANGES`).
    :param first_distance_m: start -> first gate, m (uniform).
    :param next_distance_m: gate -> next gate, m (uniform).
    :param turn_max_rad: heading change from one segment to the next, U(-x, x), rad.
    :param gate_height_m: gate centre height, m (uniform, within ``height_step_max_m`` of the
        previous gate's or the start's height when that is set).
    :param height_step_max_m: largest height change start -> first gate and gate -> next gate,
        m; None: none (the gate height alone).
    :param gate_yaw_off_max_rad: gate yaw = its approach heading (previous gate or start -> the
        gate) + U(-x, x), rad; below pi / 2.
    :param start_height_m: start height, m (uniform); the start is at rest.
    :param start_yaw_jitter_rad: start yaw = heading to the first gate + U(-x, x), rad.
    :param margin_m: the start and every gate centre this far inside the volume horizontally, m.
    :param clearance_m: every straight segment (start -> first gate, gate -> next gate) clears
        every other gate's frame by this much, m (:func:`gate_sim.core.course_rules.
        segment_clears_gate`); None: not checked.
    :param gate_tries: candidates per gate (drawn in blocks of 64, rounded up) before the whole
        course is drawn again; :param course_tries: whole courses before
        :class:`CourseGenerationError`.
    """

    name: str = "wide"
    first_distance_m: Tuple[float, float] = RANDOM_FIRST_DISTANCE_M
    next_distance_m: Tuple[float, float] = (2.5, 8.0)
    turn_max_rad: float = math.radians(135.0)
    gate_height_m: Tuple[float, float] = RANDOM_GATE_HEIGHT_M
    height_step_max_m: Optional[float] = 1.0
    gate_yaw_off_max_rad: float = math.radians(60.0)
    start_height_m: Tuple[float, float] = RANDOM_START_HEIGHT_M
    start_yaw_jitter_rad: float = RANDOM_START_YAW_JITTER_RAD
    margin_m: float = RANDOM_MARGIN_M
    clearance_m: Optional[float] = 0.5
    gate_tries: int = RANDOM_GATE_TRIES
    course_tries: int = RANDOM_COURSE_TRIES

    def __post_init__(self):
        name = self.name
        if not isinstance(name, str) or not name or ":" in name or name != name.strip():
            raise ValueError("GeneratorRanges: name must be a non-empty string without ':' or "
                             "spaces around it, got %r" % (name,))
        # gates stand on the floor at the lowest (their box's half height), the drone box above it
        for key, lo_min in (("first_distance_m", 1e-9), ("next_distance_m", 1e-9),
                            ("gate_height_m", _GHZ), ("start_height_m", _DHZ)):
            object.__setattr__(self, key, _pair(getattr(self, key), key, name, lo_min))

        def number(key, lo, hi, hi_open=False, optional=False):
            v = getattr(self, key)
            if v is None and optional:
                return
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError("GeneratorRanges %s: %s must be a number%s, got %r"
                                 % (name, key, " or None" if optional else "", v))
            v = float(v)
            ok = math.isfinite(v) and lo <= v and (v < hi if hi_open else v <= hi)
            if not ok:
                raise ValueError("GeneratorRanges %s: %s must lie in [%g, %g%s, got %r"
                                 % (name, key, lo, hi, ")" if hi_open else "]", v))
            object.__setattr__(self, key, v)

        number("turn_max_rad", 0.0, math.pi)
        number("gate_yaw_off_max_rad", 0.0, math.pi / 2.0, hi_open=True)
        number("start_yaw_jitter_rad", 0.0, math.pi)
        number("margin_m", 0.0, math.inf, hi_open=True)
        number("height_step_max_m", 1e-9, math.inf, hi_open=True, optional=True)
        number("clearance_m", 0.0, math.inf, hi_open=True, optional=True)
        step = self.height_step_max_m
        (s0, s1), (g0, g1) = self.start_height_m, self.gate_height_m
        if step is not None and (s0 + step < g0 or s1 - step > g1):
            raise ValueError("GeneratorRanges %s: height_step_max_m %g m cannot reach the gate "
                             "heights %s m from every start height %s m"
                             % (name, step, list(self.gate_height_m), list(self.start_height_m)))
        for key in ("gate_tries", "course_tries"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError("GeneratorRanges %s: %s must be an integer >= 1, got %r"
                                 % (name, key, v))
            object.__setattr__(self, key, int(v))

    def label(self, n_gates):
        """The course argument that draws ``n_gates``-gate courses of these ranges:
        ``random:N`` for the default (:data:`WIDE`), else ``random:N:NAME``."""
        if self.name == WIDE_NAME:
            return "random:%d" % n_gates
        return "random:%d:%s" % (n_gates, self.name)


#: Name of the default ranges (``random:N`` = ``random:N:wide``).
WIDE_NAME = "wide"
#: The default ranges (issue 20): gates 2.5-8 m apart (the first 3-8 m from the start), turns
#: up to +-135 deg, gates up to +-60 deg off their approach, height steps up to 1 m, every
#: straight segment >= 0.5 m clear of the other gates' frames.
WIDE = GeneratorRanges()
#: Issue 11's ranges (``random:N:v1``): gates 3-6 m apart, turns up to +-90 deg, gate yaw within
#: +-20 deg of the approach, any height step, no segment clearance. Draws, for the same
#: generator, the courses (and generator state) of ``random_course`` before issue 20.
LEGACY = GeneratorRanges(name="v1", first_distance_m=RANDOM_FIRST_DISTANCE_M,
                         next_distance_m=RANDOM_NEXT_DISTANCE_M, turn_max_rad=RANDOM_TURN_MAX_RAD,
                         gate_height_m=RANDOM_GATE_HEIGHT_M, height_step_max_m=None,
                         gate_yaw_off_max_rad=RANDOM_GATE_YAW_JITTER_RAD,
                         start_height_m=RANDOM_START_HEIGHT_M,
                         start_yaw_jitter_rad=RANDOM_START_YAW_JITTER_RAD,
                         margin_m=RANDOM_MARGIN_M, clearance_m=None,
                         gate_tries=RANDOM_GATE_TRIES, course_tries=RANDOM_COURSE_TRIES)
#: The named ranges of the course argument ``random:N:NAME``.
GENERATOR_RANGES = {WIDE.name: WIDE, LEGACY.name: LEGACY}


def generator_ranges(ranges):
    """A :class:`GeneratorRanges` from itself, a name of :data:`GENERATOR_RANGES` or None (the
    default, :data:`WIDE`); ValueError otherwise."""
    if ranges is None:
        return WIDE
    if isinstance(ranges, GeneratorRanges):
        return ranges
    if isinstance(ranges, str) and ranges in GENERATOR_RANGES:
        return GENERATOR_RANGES[ranges]
    raise ValueError("unknown generator ranges %r (known: %s)"
                     % (ranges, ", ".join(sorted(GENERATOR_RANGES))))


# -- random courses -----------------------------------------------------------------------------
def random_course(rng_or_seed, n_gates, flight_volume=DEFAULT_VOLUME_M, floor_z=None, name=None,
                  ranges=None):
    """A random course by ``ranges`` (:class:`GeneratorRanges`, a name of
    :data:`GENERATOR_RANGES`; default :data:`WIDE`), deterministic for a seed.

    The start uniformly in the volume less the margin, at rest, its height in
    ``start_height_m``. The first gate ``first_distance_m`` (horizontally) from the start in a
    uniformly random direction (the first heading); each next gate ``next_distance_m`` from the
    previous one along the previous heading turned by U(-turn_max, turn_max). Gate centres
    ``gate_height_m`` above the floor (uniform on the part within ``height_step_max_m`` of the
    previous point's height, when set); gate yaw = its heading + U(-gate_yaw_off_max,
    gate_yaw_off_max); start yaw = first heading + U(-start_yaw_jitter, start_yaw_jitter). A
    gate that leaves the margin, overlaps an earlier gate (or the start), or (with
    ``clearance_m``) brings a straight segment within ``clearance_m`` of a gate's frame that is
    not one of its ends, is drawn again (``gate_tries`` per gate, then the whole course, up to
    ``course_tries`` courses). :data:`LEGACY` draws the courses of issue 11's generator, bit
    for bit, with the same use of the generator.

    :param rng_or_seed: a ``numpy.random.Generator`` (advanced) or a seed for ``default_rng``.
    :param floor_z: default: the volume's bottom.
    :param name: the course name; default the course argument (:meth:`GeneratorRanges.label`).
    :raises ValueError: bad ``n_gates``, volume or ranges, or a volume too small for the
        ranges; :class:`CourseGenerationError` (a CourseError) when no course fits.
    """
    R = generator_ranges(ranges)
    if isinstance(n_gates, bool) or not isinstance(n_gates, (int, np.integer, float)):
        raise ValueError("n_gates must be an integer >= 1, got %r" % (n_gates,))
    n = int(n_gates)
    if n != n_gates or n < 1:
        raise ValueError("n_gates must be an integer >= 1, got %r" % (n_gates,))
    rng = (rng_or_seed if isinstance(rng_or_seed, np.random.Generator)
           else np.random.default_rng(rng_or_seed))
    vol = np.array(flight_volume, dtype=np.float64)
    if vol.shape != (3, 2) or not np.all(np.isfinite(vol)):
        raise ValueError("flight_volume must be 3 finite [min, max] rows, got %r"
                         % (flight_volume,))
    floor = float(vol[2, 0] if floor_z is None else floor_z)
    margin = R.margin_m
    lo, hi = vol[:2, 0] + margin, vol[:2, 1] - margin
    h0, h1 = R.gate_height_m
    if np.any(lo > hi) or floor + h1 + _GHZ > vol[2, 1]:
        raise ValueError("flight_volume %s is too small for random courses (margin %g m, gates "
                         "up to %g m above the floor)" % (vol.tolist(), margin, h1))
    if floor + R.start_height_m[1] + _DHZ > vol[2, 1]:
        raise ValueError("flight_volume %s is too small for random courses (starts up to %g m "
                         "above the floor)" % (vol.tolist(), R.start_height_m[1]))
    label = name or R.label(n)
    step, clear = R.height_step_max_m, R.clearance_m
    blocks = -(-R.gate_tries // _RANDOM_BLOCK)
    fd0, fd1 = R.first_distance_m
    nd0, nd1 = R.next_distance_m
    turn, yaw_off = R.turn_max_rad, R.gate_yaw_off_max_rad
    for _ in range(R.course_tries):
        sx, sy = rng.uniform(lo, hi)
        sz = floor + rng.uniform(*R.start_height_m)
        start_pos = (sx, sy, sz)
        gates, heading, first_heading = [], 0.0, 0.0
        px, py, pz = sx, sy, sz
        pts = [start_pos]  # the segments' ends: the start, then the gate centres
        for i in range(n):
            g = None
            if step is None:
                a, b = h0, h1
            else:
                a, b = max(h0, pz - floor - step), min(h1, pz - floor + step)
            for _ in range(blocks):
                # a block of candidates at once; the first one that fits is taken (rejection
                # sampling: the same distribution as one draw at a time)
                u = rng.random((_RANDOM_BLOCK, 4))
                if i == 0:
                    h = -math.pi + 2.0 * math.pi * u[:, 0]
                    d0, d1 = fd0, fd1
                else:
                    h = heading + turn * (2.0 * u[:, 0] - 1.0)
                    d0, d1 = nd0, nd1
                d = d0 + (d1 - d0) * u[:, 1]
                gx, gy = px + d * np.cos(h), py + d * np.sin(h)
                fits = (gx >= lo[0]) & (gx <= hi[0]) & (gy >= lo[1]) & (gy <= hi[1])
                for k in np.flatnonzero(fits).tolist():
                    gz = floor + a + (b - a) * float(u[k, 2])
                    gyaw = float(wrap_angle(float(h[k]) + yaw_off * (2.0 * float(u[k, 3]) - 1.0)))
                    cand = GatePose(float(gx[k]), float(gy[k]), gz, gyaw)
                    if _drone_touches_gate(start_pos, cand) or any(
                            gates_overlap(p, cand) for p in gates):
                        continue
                    if clear is not None and not _segments_clear(pts, gates, cand, clear):
                        continue
                    g, hk = cand, float(h[k])
                    break
                if g is not None:
                    break
            if g is None:
                break  # this gate cannot be placed: draw the whole course again
            gates.append(g)
            pts.append((g.x, g.y, g.z))
            heading = hk
            if i == 0:
                first_heading = hk
            px, py, pz = g.x, g.y, g.z
        if len(gates) == n:
            j = R.start_yaw_jitter_rad * (2.0 * rng.uniform() - 1.0)
            syaw = float(wrap_angle(first_heading + j))
            return Course(name=label, flight_volume=vol, floor_z=floor,
                          start=[sx, sy, sz, syaw], gates=tuple(gates), source=label)
    raise CourseGenerationError(
        "%s: could not place %d gates in the flight volume %s after %d courses (%d candidates "
        "per gate): use fewer gates, a larger volume or other ranges"
        % (R.label(n), n, vol.tolist(), R.course_tries, blocks * _RANDOM_BLOCK))


def _segments_clear(pts, gates, cand, clearance):
    """The clearance rule for a candidate next gate ``cand``: the new segment (last point ->
    cand) clears every placed gate but the last, and every placed segment clears cand."""
    p = pts[-1]
    q = (cand.x, cand.y, cand.z)
    for g in gates[:-1]:
        if not segment_clears_gate(p, q, g, clearance):
            return False
    for a, b in zip(pts[:-1], pts[1:]):
        if not segment_clears_gate(a, b, cand, clearance):
            return False
    return True


class CourseSource(object):
    """Where each episode's course comes from: one fixed course, or a random course of
    ``n_random`` gates drawn from the episode's generator (:func:`random_course` with
    ``ranges``, default :data:`WIDE`).

    :func:`parse_course_arg` builds one from a CLI / env argument.
    """

    def __init__(self, fixed=None, n_random=None, flight_volume=DEFAULT_VOLUME_M, ranges=None):
        if (fixed is None) == (n_random is None):
            raise ValueError("give exactly one of fixed and n_random")
        if fixed is not None and ranges is not None:
            raise ValueError("ranges are for random courses (n_random), not a fixed course")
        self.fixed = fixed
        self.n_random = None if n_random is None else int(n_random)
        self.ranges = None if fixed is not None else generator_ranges(ranges)
        self.flight_volume = np.array(flight_volume, dtype=np.float64)
        self.label = fixed.name if fixed is not None else self.ranges.label(self.n_random)

    def draw(self, rng):
        """The course of an episode; a fixed course draws nothing from ``rng``."""
        if self.fixed is not None:
            return self.fixed
        return random_course(rng, self.n_random, self.flight_volume, ranges=self.ranges)

    @property
    def max_gates(self):
        return self.fixed.n_gates if self.fixed is not None else self.n_random

    @property
    def max_extent_m(self):
        """Diagonal of the largest flight volume this source can give, m."""
        v = self.fixed.flight_volume if self.fixed is not None else self.flight_volume
        return float(np.linalg.norm(v[:, 1] - v[:, 0]))

    def __repr__(self):
        return "CourseSource(%s)" % self.label


def parse_course_arg(arg, flight_volume=DEFAULT_VOLUME_M, config=None):
    """A :class:`CourseSource` from a :class:`Course`, a course-file mapping, a shipped name, a
    YAML path, ``"random:N"`` (N >= 1 gates per random course, the default ranges
    :data:`WIDE`), ``"random:N:NAME"`` (the named ranges of :data:`GENERATOR_RANGES`: ``wide``
    or ``v1``, issue 11's, :data:`LEGACY`) or ``"paper"`` (the paper's gate in its own frame
    from ``config``, :func:`paper_course`); :class:`CourseError` otherwise."""
    if isinstance(arg, CourseSource):
        return arg
    if isinstance(arg, str) and arg == "paper":
        return CourseSource(fixed=paper_course(config))
    if isinstance(arg, Course):
        return CourseSource(fixed=arg)
    if isinstance(arg, dict):
        return CourseSource(fixed=course_from_dict(arg))
    if isinstance(arg, str) and arg.startswith("random:"):
        n, ranges = parse_random_arg(arg)
        return CourseSource(n_random=n, flight_volume=flight_volume, ranges=ranges)
    return CourseSource(fixed=load_course(arg))


def parse_random_arg(arg):
    """``(N, GeneratorRanges)`` of ``"random:N"`` or ``"random:N:NAME"``; :class:`CourseError`
    (naming the argument) for anything else."""
    parts = str(arg).split(":")
    if len(parts) not in (2, 3) or parts[0] != "random":
        raise CourseError("course %r: random courses are random:N or random:N:RANGES (RANGES: "
                          "%s)" % (arg, ", ".join(sorted(GENERATOR_RANGES))))
    text = parts[1]
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1 or str(n) != text.strip():
        raise CourseError("course %r: random:N needs an integer N >= 1 (gates per course)"
                          % arg)
    if len(parts) == 2:
        return n, WIDE
    if parts[2] not in GENERATOR_RANGES:
        raise CourseError("course %r: unknown generator ranges %r in random:N:RANGES (known: "
                          "%s; docs/course.md)" % (arg, parts[2],
                                                   ", ".join(sorted(GENERATOR_RANGES))))
    return n, GENERATOR_RANGES[parts[2]]


# -- CLI ----------------------------------------------------------------------------------------
def main(argv=None):
    """``python -m gate_sim.core.course_source FILE|NAME|random:N[:RANGES] [--seed S] [--yaml]``:
    exit 0 and a summary, or exit 2 and the error (a bad course, course argument or generator
    ranges, or a random course that cannot be placed)."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m gate_sim.core.course_source",
                                description="Check a race course and print a summary "
                                            "(docs/course.md).")
    p.add_argument("course", help="a course file, a shipped name (%s), random:N (the default "
                   "generator ranges) or random:N:RANGES (RANGES: %s)"
                   % (", ".join(sorted(named_courses())), ", ".join(sorted(GENERATOR_RANGES))))
    p.add_argument("--seed", type=int, default=0, help="seed of a random course (default 0)")
    p.add_argument("--yaml", action="store_true", help="print the course file instead")
    args = p.parse_args(argv)
    try:
        src = parse_course_arg(args.course)
        course = src.draw(np.random.default_rng(args.seed))
    except ValueError as e:  # CourseError included
        print("error: %s" % e, file=sys.stderr)
        return 2
    print(course_to_yaml(course) if args.yaml else course.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
