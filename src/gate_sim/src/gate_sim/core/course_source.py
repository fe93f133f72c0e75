"""Where each episode's course comes from: the random course generator (random_course), a fixed
or random course per episode (CourseSource) and the course argument NAME|FILE|random:N|paper
(parse_course_arg); ``main`` checks a course and prints a summary (numpy).

Split out of ``gate_sim.course`` (issue 18; docs/layout.md).
``python -m gate_sim.core.course_source FILE|NAME|random:N [--seed S]`` (or the old
``python -m gate_sim.core.course_source``) checks a course and prints a summary.
"""
from __future__ import annotations

import math
import sys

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
from .course_rules import _GHZ, _drone_touches_gate, gates_overlap
from .frames import GatePose
from .spec import wrap_angle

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


# -- random courses -----------------------------------------------------------------------------
def random_course(rng_or_seed, n_gates, flight_volume=DEFAULT_VOLUME_M, floor_z=None, name=None):
    """A random course by issue 11's rules (the ``RANDOM_*`` constants), deterministic for a seed.

    First gate 3-8 m (horizontally) from the start in a uniformly random direction (the first
    heading); each next gate 3-6 m from the previous one along the previous heading turned by
    U(-90, 90) deg; gate centres 0.8-2.2 m above the floor; gate yaw = heading + U(-20, 20) deg;
    the start and every gate centre >= 1.5 m inside the volume horizontally; the start at rest,
    0.8-2.0 m above the floor, yaw = first heading + U(-30, 30) deg. A gate that leaves the
    margin or overlaps an earlier gate (or the start) is drawn again.

    :param rng_or_seed: a ``numpy.random.Generator`` (advanced) or a seed for ``default_rng``.
    :param floor_z: default: the volume's bottom.
    """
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
    lo, hi = vol[:2, 0] + RANDOM_MARGIN_M, vol[:2, 1] - RANDOM_MARGIN_M
    if np.any(lo > hi) or floor + RANDOM_GATE_HEIGHT_M[1] + _GHZ > vol[2, 1]:
        raise ValueError("flight_volume %s is too small for random courses (margin %g m, gates "
                         "up to %g m above the floor)"
                         % (vol.tolist(), RANDOM_MARGIN_M, RANDOM_GATE_HEIGHT_M[1]))
    label = name or "random:%d" % n
    for _ in range(RANDOM_COURSE_TRIES):
        sx, sy = rng.uniform(lo, hi)
        sz = floor + rng.uniform(*RANDOM_START_HEIGHT_M)
        start_pos = (sx, sy, sz)
        gates, heading, first_heading = [], 0.0, 0.0
        px, py = sx, sy
        for i in range(n):
            g = None
            for _ in range(RANDOM_GATE_TRIES // _RANDOM_BLOCK):
                # a block of candidates at once; the first one that fits is taken (rejection
                # sampling: the same distribution as one draw at a time)
                u = rng.random((_RANDOM_BLOCK, 4))
                if i == 0:
                    h = -math.pi + 2.0 * math.pi * u[:, 0]
                    d0, d1 = RANDOM_FIRST_DISTANCE_M
                else:
                    h = heading + RANDOM_TURN_MAX_RAD * (2.0 * u[:, 0] - 1.0)
                    d0, d1 = RANDOM_NEXT_DISTANCE_M
                d = d0 + (d1 - d0) * u[:, 1]
                gx, gy = px + d * np.cos(h), py + d * np.sin(h)
                fits = (gx >= lo[0]) & (gx <= hi[0]) & (gy >= lo[1]) & (gy <= hi[1])
                for k in np.flatnonzero(fits).tolist():
                    h0, h1 = RANDOM_GATE_HEIGHT_M
                    gz = floor + h0 + (h1 - h0) * float(u[k, 2])
                    gyaw = float(wrap_angle(float(h[k]) + RANDOM_GATE_YAW_JITTER_RAD
                                            * (2.0 * float(u[k, 3]) - 1.0)))
                    cand = GatePose(float(gx[k]), float(gy[k]), gz, gyaw)
                    if _drone_touches_gate(start_pos, cand) or any(
                            gates_overlap(p, cand) for p in gates):
                        continue
                    g, hk = cand, float(h[k])
                    break
                if g is not None:
                    break
            if g is None:
                break  # this gate cannot be placed: draw the whole course again
            gates.append(g)
            heading = hk
            if i == 0:
                first_heading = hk
            px, py = g.x, g.y
        if len(gates) == n:
            j = RANDOM_START_YAW_JITTER_RAD * (2.0 * rng.uniform() - 1.0)
            syaw = float(wrap_angle(first_heading + j))
            return Course(name=label, flight_volume=vol, floor_z=floor,
                          start=[sx, sy, sz, syaw], gates=tuple(gates), source=label)
    raise RuntimeError("could not place %d gates in the flight volume %s after %d courses"
                       % (n, vol.tolist(), RANDOM_COURSE_TRIES))


class CourseSource(object):
    """Where each episode's course comes from: one fixed course, or a random course of
    ``n_random`` gates drawn from the episode's generator (:func:`random_course`).

    :func:`parse_course_arg` builds one from a CLI / env argument.
    """

    def __init__(self, fixed=None, n_random=None, flight_volume=DEFAULT_VOLUME_M):
        if (fixed is None) == (n_random is None):
            raise ValueError("give exactly one of fixed and n_random")
        self.fixed = fixed
        self.n_random = None if n_random is None else int(n_random)
        self.flight_volume = np.array(flight_volume, dtype=np.float64)
        self.label = fixed.name if fixed is not None else "random:%d" % self.n_random

    def draw(self, rng):
        """The course of an episode; a fixed course draws nothing from ``rng``."""
        if self.fixed is not None:
            return self.fixed
        return random_course(rng, self.n_random, self.flight_volume)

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
    YAML path, ``"random:N"`` (N >= 1 gates per random course) or ``"paper"`` (the paper's
    gate in its own frame from ``config``, :func:`paper_course`); :class:`CourseError`
    otherwise."""
    if isinstance(arg, CourseSource):
        return arg
    if isinstance(arg, str) and arg == "paper":
        return CourseSource(fixed=paper_course(config))
    if isinstance(arg, Course):
        return CourseSource(fixed=arg)
    if isinstance(arg, dict):
        return CourseSource(fixed=course_from_dict(arg))
    if isinstance(arg, str) and arg.startswith("random:"):
        text = arg[len("random:"):]
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n < 1 or str(n) != text.strip():
            raise CourseError("course %r: random:N needs an integer N >= 1 (gates per course)"
                              % arg)
        return CourseSource(n_random=n, flight_volume=flight_volume)
    return CourseSource(fixed=load_course(arg))


# -- CLI ----------------------------------------------------------------------------------------
def main(argv=None):
    """``python -m gate_sim.course FILE|NAME|random:N [--seed S] [--yaml]``: exit 0 and a
    summary, or exit 2 and the error."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m gate_sim.core.course_source",
                                description="Check a race course and print a summary "
                                            "(docs/course.md).")
    p.add_argument("course", help="a course file, a shipped name (%s) or random:N"
                   % ", ".join(sorted(named_courses())))
    p.add_argument("--seed", type=int, default=0, help="seed of a random:N course (default 0)")
    p.add_argument("--yaml", action="store_true", help="print the course file instead")
    args = p.parse_args(argv)
    try:
        src = parse_course_arg(args.course)
        course = src.draw(np.random.default_rng(args.seed))
    except CourseError as e:
        print("error: %s" % e, file=sys.stderr)
        return 2
    print(course_to_yaml(course) if args.yaml else course.summary())
    return 0


if __name__ == "__main__":
    sys.exit(main())
