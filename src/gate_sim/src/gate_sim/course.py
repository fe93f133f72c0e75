"""The race course contract: course files, the random generator, the pass / crash rules, the
course observation, the per-period course reward and the lap-time lower bound (numpy + PyYAML).

One module for every consumer (the course env, the nodes' course mode, training, evaluation and
the flight node), so all apply the same rules. Format, rules and reward: ``docs/course.md``.
``python -m gate_sim.course FILE|NAME|random:N [--seed S]`` checks a course and prints a summary.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from typing import Any, Dict, Tuple

import numpy as np

from . import reward, spec
from .frames import GatePose, world_to_gate_vector
from .reward import GATE_CRASH, GROUND_CRASH, NONE, OUT_OF_BOUNDS, TIMEOUT
from .spec import wrap_angle, wrap_float

# -- outcome codes: gate_sim.reward's integers, code 1 means "finished" on a course --------------
#: The course is complete: the last gate was passed (same code as ``reward.SUCCESS``).
FINISHED = reward.SUCCESS
#: Outcome names by code; ``reward.episode_end`` splits them into terminated / truncated.
COURSE_OUTCOMES = ("none", "finished", "gate_crash", "ground_crash", "out_of_bounds", "timeout")
assert COURSE_OUTCOMES[GATE_CRASH] == reward.OUTCOMES[GATE_CRASH]
assert COURSE_OUTCOMES[TIMEOUT] == reward.OUTCOMES[TIMEOUT]

#: Reward per metre the distance to the target gate's centre shrinks in a period (1/m; the course
#: reward, docs/course.md; Algorithm 1's constants stay in gate_sim.reward).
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

# -- defaults and the random generator's rules (issue 11), SI units -----------------------------
#: Default flight volume (world ENU), rows x, y, z; columns min, max, m (16 x 12 x 3.5 m).
DEFAULT_VOLUME_M = np.array([[-8.0, 8.0], [-6.0, 6.0], [0.0, 3.5]])
#: Default floor height, m (the volume's bottom).
DEFAULT_FLOOR_Z_M = 0.0
#: Distance of the virtual gate(s) straight beyond the last gate, m (the observation after it).
VIRTUAL_GATE_DISTANCE_M = 4.0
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


# -- geometry, from spec.py ---------------------------------------------------------------------
_OX, _OY, _OZ = (float(v) for v in reward.OVERLAP_M)  # box-overlap distances, m
_SY, _SZ = reward.SUCCESS_Y_M, reward.SUCCESS_Z_M  # drone box inside the opening, m
_OVERLAP3 = np.array([[_OX], [_OY], [_OZ]])  # the same, as columns for (3, N) arrays
_OPENING2 = np.array([[_SY], [_SZ]])
_GHX, _GHY, _GHZ = (float(v) for v in spec.GATE_HALF_M)
_DHX, _DHY, _DHZ = (float(v) for v in spec.DRONE_HALF_M)
_GATE_REACH_M2 = 4.0 * (_GHX * _GHX + _GHY * _GHY)  # (2 half diagonals of the footprint)^2

#: Observation layouts by name: the paper's 8 values in the target gate's frame, optionally
#: followed by the next gate's pose in the target gate's frame.
OBS_LAYOUTS = {
    "gate": tuple(spec.STATE_NAMES),
    "gate+next": tuple(spec.STATE_NAMES) + ("next_x", "next_y", "next_z", "next_yaw"),
}
OBS_UNITS = {
    "gate": tuple(spec.STATE_UNITS),
    "gate+next": tuple(spec.STATE_UNITS) + ("m", "m", "m", "rad"),
}

_TOP_KEYS = ("name", "flight_volume", "floor_z", "start", "gates")
_OPTIONAL_KEYS = ("description",)


class CourseError(ValueError):
    """A bad course (file, dict or argument); the message names the source and the key or gate."""


def obs_layout_names(layout):
    """The input names of observation layout ``layout`` ("gate" or "gate+next")."""
    try:
        return OBS_LAYOUTS[layout]
    except (KeyError, TypeError):
        raise ValueError("observation layout must be one of %s, got %r"
                         % (sorted(OBS_LAYOUTS), layout))


# -- the course ---------------------------------------------------------------------------------
def _frozen_array(a, shape):
    arr = np.array(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError("expected shape %s, got %s" % (shape, arr.shape))
    arr.setflags(write=False)
    return arr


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


@dataclass(frozen=True, eq=False)
class Course:
    """A race course (world ENU, SI units); constructing one validates it (:class:`CourseError`).

    :param name: the course name.
    :param flight_volume: (3, 2) rows x, y, z, columns min, max, m; the drone centre leaving it is
        ``out_of_bounds``.
    :param floor_z: floor height, m; the drone centre below it is ``ground_crash``.
    :param start: ``[x, y, z, yaw]`` (m, rad); the drone starts there at rest.
    :param gates: the gates in order, :class:`gate_sim.frames.GatePose` (yaw = direction of
        passage).
    :param source: where the course came from (a file path, ``random:N``, ...), for messages.
    """

    name: str
    flight_volume: Any
    floor_z: float
    start: Any
    gates: Tuple[GatePose, ...]
    source: str = "<course>"
    #: distance of the virtual gates beyond the last one, m (the paper's course: 0, its
    #: observation stays in the gate's frame after the pass)
    virtual_gate_m: float = VIRTUAL_GATE_DISTANCE_M
    _cache: Dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        src = self.source

        def fail(key, msg):
            raise CourseError("%s: %s: %s" % (src, key, msg))

        if not isinstance(self.name, str) or not self.name:
            fail("name", "must be a non-empty string, got %r" % (self.name,))
        try:
            vol = _frozen_array(self.flight_volume, (3, 2))
        except (TypeError, ValueError) as e:
            fail("flight_volume", "must be 3 rows [min, max] (x, y, z): %s" % e)
        for k, axis in enumerate("xyz"):
            lo, hi = vol[k]
            if not (math.isfinite(lo) and math.isfinite(hi)):
                fail("flight_volume.%s" % axis, "must be finite, got [%r, %r]" % (lo, hi))
            if not lo < hi:
                fail("flight_volume.%s" % axis, "must be [min, max] with min < max, got [%r, %r]"
                     % (lo, hi))
        object.__setattr__(self, "flight_volume", vol)
        try:
            floor = float(self.floor_z)
        except (TypeError, ValueError):
            fail("floor_z", "must be a number, got %r" % (self.floor_z,))
        if not math.isfinite(floor):
            fail("floor_z", "must be finite, got %r" % (floor,))
        if not vol[2, 0] <= floor < vol[2, 1]:
            fail("floor_z", "%g must lie in the flight volume's z range [%g, %g)"
                 % (floor, vol[2, 0], vol[2, 1]))
        object.__setattr__(self, "floor_z", floor)
        try:
            start = _frozen_array(self.start, (4,))
        except (TypeError, ValueError) as e:
            fail("start", "must be [x, y, z, yaw]: %s" % e)
        if not np.all(np.isfinite(start)):
            fail("start", "must be finite, got %s" % start.tolist())
        object.__setattr__(self, "start", start)
        gates = tuple(self.gates)
        if len(gates) < 1:
            fail("gates", "a course needs at least one gate")
        for i, g in enumerate(gates):
            if not isinstance(g, GatePose):
                fail("gates[%d]" % i, "must be a GatePose, got %r" % (g,))
        object.__setattr__(self, "gates", gates)
        # the drone at the start inside the volume, above the floor, clear of every gate box
        for k, axis in enumerate("xyz"):
            half = float(spec.DRONE_HALF_M[k])
            if start[k] - half < vol[k, 0] or start[k] + half > vol[k, 1]:
                fail("start", "the drone (half size %g m) at %s=%g is outside the flight volume "
                     "[%g, %g]" % (half, axis, start[k], vol[k, 0], vol[k, 1]))
        if start[2] - _DHZ < floor:
            fail("start", "the drone at z=%g is below floor_z=%g" % (start[2], floor))
        for i, g in enumerate(gates):
            ex, ey = _gate_extent_xy(g)
            for axis, c, e, (lo, hi) in (("x", g.x, ex, vol[0]), ("y", g.y, ey, vol[1]),
                                         ("z", g.z, _GHZ, vol[2])):
                if c - e < lo or c + e > hi:
                    fail("gates[%d]" % i, "the gate box (%s from %g to %g) is outside the flight "
                         "volume [%g, %g]" % (axis, c - e, c + e, lo, hi))
            if _drone_touches_gate(start, g):
                fail("start", "the drone at the start touches gates[%d]" % i)
            for j in range(i):
                if gates_overlap(gates[j], g):
                    fail("gates[%d]" % i, "its box overlaps the box of gates[%d]" % j)

    # -- derived ------------------------------------------------------------------------------
    @property
    def n_gates(self):
        return len(self.gates)

    def gate_array(self):
        """(G, 4) ``[x, y, z, yaw]`` of the gates."""
        return np.array([[g.x, g.y, g.z, g.yaw] for g in self.gates], dtype=np.float64)

    def gate(self, i):
        """Gate ``i``; ``i >= n_gates`` are the virtual gates straight beyond the last one
        (every :attr:`virtual_gate_m`), same yaw."""
        i = int(i)
        if i < 0:
            raise IndexError("gate index must be >= 0, got %d" % i)
        if i < self.n_gates:
            return self.gates[i]
        last = self.gates[-1]
        d = self.virtual_gate_m * (i - self.n_gates + 1)
        return GatePose(last.x + d * math.cos(last.yaw), last.y + d * math.sin(last.yaw),
                        last.z, last.yaw)

    def start_state(self):
        """The start as an 8-vector world state ``[x, y, z, yaw, 0, 0, 0, 0]`` (at rest)."""
        s = np.zeros(spec.STATE_DIM)
        s[0:4] = self.start
        return s

    def lower_bound_s(self):
        """The lap-time lower bound, s (:func:`lap_time_lower_bound_s`)."""
        return lap_time_lower_bound_s(self)

    def to_dict(self):
        """The course as the YAML mapping of the course-file format."""
        v = self.flight_volume.tolist()
        return {
            "name": self.name,
            "flight_volume": {"x": v[0], "y": v[1], "z": v[2]},
            "floor_z": self.floor_z,
            "start": [float(x) for x in self.start],
            "gates": [[float(g.x), float(g.y), float(g.z), float(g.yaw)] for g in self.gates],
        }

    def batch(self):
        """A cached one-drone :class:`CourseBatch` of this course."""
        b = self._cache.get("batch")
        if b is None:
            b = self._cache["batch"] = CourseBatch([self])
        return b

    def segments(self):
        """Per segment (start -> gate 0, gate i -> gate i+1): ``(horizontal length m, height
        change m, heading change rad from the previous segment's heading)``."""
        pts = [self.start[:3]] + [g.position for g in self.gates]
        out, prev_h = [], None
        for a, b in zip(pts[:-1], pts[1:]):
            d = b - a
            h = math.atan2(d[1], d[0])
            turn = 0.0 if prev_h is None else float(wrap_angle(h - prev_h))
            out.append((float(math.hypot(d[0], d[1])), float(d[2]), turn))
            prev_h = h
        return out

    def total_turn_rad(self):
        """Sum of |yaw change| from gate to gate, rad."""
        return float(sum(abs(float(wrap_angle(b.yaw - a.yaw)))
                         for a, b in zip(self.gates[:-1], self.gates[1:])))

    def summary(self):
        """A few lines describing the course (the CLI's output)."""
        v = self.flight_volume
        lines = ["course %s (%s): %d gate(s)" % (self.name, self.source, self.n_gates),
                 "flight volume x [%g, %g] y [%g, %g] z [%g, %g] m, floor z %g m"
                 % (tuple(v.ravel()) + (self.floor_z,)),
                 "start x %.2f y %.2f z %.2f m, yaw %.1f deg (at rest)"
                 % (self.start[0], self.start[1], self.start[2], math.degrees(self.start[3]))]
        for i, (g, (d, dz, turn)) in enumerate(zip(self.gates, self.segments())):
            lines.append("  gate %d: x %.2f y %.2f z %.2f m, yaw %.1f deg; segment %.2f m, "
                         "dz %+.2f m, turn %+.1f deg"
                         % (i, g.x, g.y, g.z, math.degrees(g.yaw), d, dz, math.degrees(turn)))
        z = [g.z for g in self.gates]
        lines.append("total gate-to-gate turn %.1f deg, gate heights %.2f..%.2f m"
                     % (math.degrees(self.total_turn_rad()), min(z), max(z)))
        lines.append("lap-time lower bound %.2f s" % self.lower_bound_s())
        return "\n".join(lines)


# -- loading ------------------------------------------------------------------------------------
def courses_dir():
    """The folder of the shipped courses: ``$GATE_SIM_COURSES_DIR`` if set, else
    ``src/gate_sim/courses`` next to this source (source and devel space), else
    ``<prefix>/share/gate_sim/courses`` of an install (module in
    ``<prefix>/lib/python3/dist-packages/gate_sim``)."""
    env = os.environ.get("GATE_SIM_COURSES_DIR")
    if env:
        return env
    here = os.path.dirname(os.path.abspath(__file__))
    source = os.path.normpath(os.path.join(here, "..", "..", "courses"))
    if os.path.isdir(source):
        return source
    installed = os.path.normpath(os.path.join(here, "..", "..", "..", "..", "share", "gate_sim",
                                              "courses"))
    return installed if os.path.isdir(installed) else source


def named_courses():
    """``{name: path}`` of the shipped courses (``*.yaml`` in :func:`courses_dir`)."""
    d = courses_dir()
    if not os.path.isdir(d):
        return {}
    return {f[:-5]: os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".yaml")}


def _number(value, key, src):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise CourseError("%s: %s: must be a number, got %r" % (src, key, value))
    v = float(value)
    if not math.isfinite(v):
        raise CourseError("%s: %s: must be finite, got %r" % (src, key, value))
    return v


def _numbers(value, n, key, src, what):
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n:
        raise CourseError("%s: %s: must be %s (%d numbers), got %r" % (src, key, what, n, value))
    return [_number(v, "%s[%d]" % (key, i), src) for i, v in enumerate(value)]


def course_from_dict(d, source="<dict>"):
    """A validated :class:`Course` from the course-file mapping (docs/course.md).

    :raises CourseError: naming ``source`` and the key or gate index.
    """
    src = source
    if not isinstance(d, dict):
        raise CourseError("%s: expected a mapping with keys %s, got %r"
                          % (src, ", ".join(_TOP_KEYS), type(d).__name__))
    for key in _TOP_KEYS:
        if key not in d:
            raise CourseError("%s: missing key %s" % (src, key))
    unknown = sorted(str(k) for k in d if k not in _TOP_KEYS + _OPTIONAL_KEYS)
    if unknown:
        raise CourseError("%s: unknown key(s) %s (known: %s)"
                          % (src, ", ".join(unknown), ", ".join(_TOP_KEYS + _OPTIONAL_KEYS)))
    name = d["name"]
    if not isinstance(name, str) or not name.strip():
        raise CourseError("%s: name: must be a non-empty string, got %r" % (src, name))
    vol = d["flight_volume"]
    if not isinstance(vol, dict):
        raise CourseError("%s: flight_volume: must be a mapping {x: [min, max], y: [min, max], "
                          "z: [min, max]}, got %r" % (src, vol))
    rows = []
    for axis in "xyz":
        if axis not in vol:
            raise CourseError("%s: missing key flight_volume.%s" % (src, axis))
        rows.append(_numbers(vol[axis], 2, "flight_volume.%s" % axis, src, "[min, max]"))
    extra = sorted(str(k) for k in vol if k not in ("x", "y", "z"))
    if extra:
        raise CourseError("%s: flight_volume: unknown key(s) %s" % (src, ", ".join(extra)))
    floor = _number(d["floor_z"], "floor_z", src)
    start = _numbers(d["start"], 4, "start", src, "[x, y, z, yaw]")
    gates_in = d["gates"]
    if not isinstance(gates_in, (list, tuple)):
        raise CourseError("%s: gates: must be a list of [x, y, z, yaw], got %r" % (src, gates_in))
    if len(gates_in) < 1:
        raise CourseError("%s: gates: a course needs at least one gate" % src)
    gates = tuple(GatePose(*_numbers(g, 4, "gates[%d]" % i, src, "[x, y, z, yaw]"))
                  for i, g in enumerate(gates_in))
    return Course(name=name.strip(), flight_volume=rows, floor_z=floor, start=start, gates=gates,
                  source=src)


def load_course(name_or_path):
    """A :class:`Course` from a shipped course name (:func:`named_courses`) or a YAML file path.

    :raises CourseError: unknown name, missing file, bad YAML or a bad course (naming the file).
    """
    if isinstance(name_or_path, Course):
        return name_or_path
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise CourseError("course must be a name, a YAML path or random:N, got %r"
                          % (name_or_path,))
    s = os.fspath(name_or_path)
    if os.path.isfile(s):
        path = s
    else:
        named = named_courses()
        if s in named:
            path = named[s]
        elif s.endswith((".yaml", ".yml")) or os.sep in s:
            raise CourseError("%s: no such course file" % s)
        else:
            raise CourseError("unknown course %r: not a file, not a shipped course (%s), not "
                              "random:N" % (s, ", ".join(sorted(named)) or "none found"))
    import yaml  # local: only needed for files

    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except yaml.YAMLError as e:
        raise CourseError("%s: invalid YAML: %s" % (path, e))
    except OSError as e:
        raise CourseError("%s: cannot read: %s" % (path, e))
    return course_from_dict(data, source=path)


def course_to_yaml(course):
    """The course as YAML text in the course-file format (load it back with
    :func:`load_course`)."""
    import yaml

    d = course.to_dict()
    v = d["flight_volume"]
    lines = ["name: %s" % yaml.safe_dump(d["name"]).splitlines()[0],
             "flight_volume: {x: [%r, %r], y: [%r, %r], z: [%r, %r]}"
             % tuple(v["x"] + v["y"] + v["z"]),
             "floor_z: %r" % d["floor_z"],
             "start: [%s]" % ", ".join(repr(x) for x in d["start"]),
             "gates:"]
    lines += ["  - [%s]" % ", ".join(repr(x) for x in g) for g in d["gates"]]
    return "\n".join(lines) + "\n"


def save_course(course, path):
    """Write ``course`` as a course file."""
    with open(path, "w") as f:
        f.write(course_to_yaml(course))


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


def paper_course(config=None):
    """The paper's single gate as a one-gate course in its own frame (the gate at the origin):
    the flight volume is ``config.bounds_m``, the floor its bottom; with :data:`PAPER_RULES` the
    starts are drawn from ``config.start_region`` (its centre is the course's nominal start).

    :param config: a :class:`gate_sim.config.SimConfig` (default ``SimConfig()``).
    """
    from .config import SimConfig

    cfg = SimConfig() if config is None else config
    b, st = cfg.bounds, cfg.start
    return Course(name="paper", flight_volume=b, floor_z=float(b[2, 0]),
                  start=0.5 * (st[:, 0] + st[:, 1]), gates=(GatePose(0.0, 0.0, 0.0, 0.0),),
                  source="paper (SimConfig bounds_m)", virtual_gate_m=0.0)


# -- Algorithm 1 of a gate-frame state ---------------------------------------------------------
def _paper(bounds):
    """The paper's course with drone-centre bounds ``bounds`` (cached per bounds)."""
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
    """Reward and outcome code of one step for one drone (Algorithm 1) on the gate-frame state
    after the step: :func:`period_one` on the paper's course with :data:`PAPER_RULES`.

    :param x, y, z: gate-frame position after the step, m.
    :param yaw: gate-frame yaw, rad. :param vx: gate-frame x velocity, m/s.
    :param bounds: (3, 2) array of the drone-centre bounds, m.
    :return: ``(reward, outcome)``; outcome is a :mod:`gate_sim.reward` code (``NONE``: the
        episode goes on).
    """
    s = (x, y, z, yaw, vx, 0.0, 0.0, 0.0)
    r, outcome, _ = period_one(_paper(bounds), x, y, z, s, 0, PAPER_RULES)
    return r, outcome


def reward_outcome_batch(state, bounds=spec.BOUNDS_M):
    """Vectorised :func:`reward_outcome` for states of shape (N, 8).

    :return: ``(reward (N,) float64, outcome (N,) int8)``.
    """
    return reward_outcome_columns(state[:, 0], state[:, 1], state[:, 2], state[:, 3], state[:, 4],
                                  bounds)


def reward_outcome_columns(x, y, z, yaw, vx, bounds=spec.BOUNDS_M):
    """:func:`reward_outcome_batch` on separate (N,) arrays of x, y, z, yaw and vx: the
    vectorised rules (:func:`events_columns`, :func:`step_reward`) on the paper's course."""
    x, y, z = (np.asarray(v, dtype=np.float64) for v in (x, y, z))
    target = np.zeros(x.shape, dtype=np.int64)
    ev = events_columns(_paper(bounds).batch(), x, y, z, x, y, z, target, True)
    xb, yb, zb = ev["after"]
    r = step_reward(xb, yb, zb, spec.wrap_angle(np.asarray(yaw, dtype=np.float64)),
                    np.asarray(vx, dtype=np.float64), 0.0, ev["passed"], ev["cross_y"],
                    ev["cross_z"], ev["outcome"], 0.0, (ev["crash"], ev["ground"], ev["oob"]))
    return r, ev["outcome"]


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
    pose ``[x, y, z, yaw]`` of gate j + 1 in gate j's frame.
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
    # its opening (gate_sim.reward's box test)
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
        out[:, 8:12] = batch.nxt[batch.rows if rows is None else rows, target]
    return out


def observe(batch, world_state, target, layout="gate"):
    """Course observations of N drones: the paper's 8 values in the target gate's frame
    (``[x, y, z, yaw, vx, vy, vz, yaw_rate]``), for ``"gate+next"`` followed by the next gate's
    pose ``[x, y, z, yaw]`` in the target gate's frame (past the last gate: the virtual gate
    :data:`VIRTUAL_GATE_DISTANCE_M` straight beyond it).

    :param world_state: (N, 8) world ENU states. :param target: (N,) target indices.
    :return: (N, 8) or (N, 12) float64 (names: :data:`OBS_LAYOUTS`).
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


def observe_one(course, state, target, layout="gate", frame=None):
    """:func:`observe` of one drone in Python floats (the same bits): ``state`` (8,) in the
    course frame, ``frame`` the first five values if at hand (:func:`period_tables`, while the
    target stays). :return: float64 (8,) or (12,)."""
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
    return np.array(obs)


class CourseProgress(object):
    """One drone's progress along a course: target gate, gates passed and the episode outcome,
    updated once per period from world positions (the nodes and the flight node).

    :param max_steps_without_pass: periods without passing the target before ``timeout``
        (default ``spec.MAX_EPISODE_STEPS``); None: no timeout.
    """

    def __init__(self, course, max_steps_without_pass=spec.MAX_EPISODE_STEPS):
        self.course = load_course(course) if not isinstance(course, Course) else course
        self.max_steps_without_pass = (None if max_steps_without_pass is None
                                       else int(max_steps_without_pass))
        self.reset()

    def reset(self):
        self.target = 0
        self.gates_passed = 0
        self.steps = 0
        self.steps_since_pass = 0
        self.outcome = NONE

    @property
    def done(self):
        return self.outcome != NONE

    @property
    def target_gate(self):
        """The target gate's pose (the virtual gate beyond the last once finished)."""
        return self.course.gate(self.target)

    def update(self, prev_pos, pos):
        """Apply one period's motion. :return: ``(outcome code, passed)``; the outcome includes
        ``TIMEOUT``. After the episode ended it raises RuntimeError (call :meth:`reset`)."""
        if self.done:
            raise RuntimeError("the course episode has ended (%s): call reset()"
                               % COURSE_OUTCOMES[self.outcome])
        p0 = np.asarray(prev_pos, dtype=np.float64).reshape(3)
        s = np.zeros(spec.STATE_DIM)
        s[0:3] = np.asarray(pos, dtype=np.float64).reshape(3)
        _, outcome, passed = period_one(self.course, float(p0[0]), float(p0[1]), float(p0[2]),
                                        s, self.target)
        self.steps += 1
        self.steps_since_pass = 0 if passed else self.steps_since_pass + 1
        if passed:
            self.target += 1
            self.gates_passed += 1
        if (outcome == NONE and self.max_steps_without_pass is not None
                and self.steps_since_pass >= self.max_steps_without_pass):
            outcome = TIMEOUT
        self.outcome = outcome
        return outcome, passed

    def observation(self, position, yaw, velocity, yaw_rate, layout="gate"):
        """The course observation (:func:`observe`) of one drone from world quantities."""
        s = np.zeros((8, 1))
        s[0:3, 0] = np.asarray(position, dtype=np.float64).reshape(3)
        s[3, 0] = float(yaw)
        s[4:7, 0] = np.asarray(velocity, dtype=np.float64).reshape(3)
        s[7, 0] = float(yaw_rate)
        return observe_columns(self.course.batch(), s, np.array([self.target]), layout)[0]


# -- CLI ----------------------------------------------------------------------------------------
def main(argv=None):
    """``python -m gate_sim.course FILE|NAME|random:N [--seed S] [--yaml]``: exit 0 and a
    summary, or exit 2 and the error."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m gate_sim.course",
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
