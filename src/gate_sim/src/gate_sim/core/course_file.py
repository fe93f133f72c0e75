"""The course file: the Course, its validation (CourseError), loading and saving (course_from_dict,
load_course, course_to_yaml, save_course), the shipped courses (courses_dir, named_courses) and
the held-out ones (held_out_courses), and the paper's one-gate course (paper_course) (numpy +
PyYAML).

Split out of ``gate_sim.course`` (issue 18; docs/layout.md). Format: ``docs/course.md``.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Tuple

import numpy as np

from . import spec
from .course_rules import (
    _DHZ,
    _GHZ,
    VIRTUAL_GATE_DISTANCE_M,
    CourseBatch,
    _drone_touches_gate,
    _gate_extent_xy,
    gates_overlap,
    lap_time_lower_bound_s,
    segment_violations,
)
from .frames import GatePose
from .spec import wrap_angle

# -- defaults and the random generator's rules (issue 11), SI units -----------------------------
#: Default flight volume (world ENU), rows x, y, z; columns min, max, m (16 x 12 x 3.5 m).
DEFAULT_VOLUME_M = np.array([[-8.0, 8.0], [-6.0, 6.0], [0.0, 3.5]])
#: Default floor height, m (the volume's bottom).
DEFAULT_FLOOR_Z_M = 0.0
# VIRTUAL_GATE_DISTANCE_M (imported above, a name of this module as before): the distance of the
# virtual gate(s) straight beyond the last gate, m (the observation after it); defined in
# course_rules, whose start_gate lies as far behind the start (no import back to this module).
#: The flyability rule of long courses (issue 20): every straight segment (start -> gates[0],
#: gate -> next gate) clears every other gate's frame by this much, m (the random generator's
#: default ``clearance_m``; every shipped course keeps it).
SEGMENT_CLEARANCE_M = 0.5

_TOP_KEYS = ("name", "flight_volume", "floor_z", "start", "gates")
_OPTIONAL_KEYS = ("description", "held_out")


class CourseError(ValueError):
    """A bad course (file, dict or argument); the message names the source and the key or gate."""


# -- the course ---------------------------------------------------------------------------------
def _frozen_array(a, shape):
    arr = np.array(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError("expected shape %s, got %s" % (shape, arr.shape))
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Course:
    """A race course (world ENU, SI units); constructing one validates it (:class:`CourseError`).

    :param name: the course name.
    :param flight_volume: (3, 2) rows x, y, z, columns min, max, m; the drone centre leaving it is
        ``out_of_bounds``.
    :param floor_z: floor height, m; the drone centre below it is ``ground_crash``.
    :param start: ``[x, y, z, yaw]`` (m, rad); the drone starts there at rest.
    :param gates: the gates in order, :class:`gate_sim.core.frames.GatePose` (yaw = direction of
        passage).
    :param source: where the course came from (a file path, ``random:N``, ...), for messages.
    :param held_out: a held-out course (issue 20; the course file's ``held_out: true``): for
        evaluation only, the trainer refuses it (docs/course.md "Held-out courses").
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
    held_out: bool = False
    _cache: Dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        src = self.source

        def fail(key, msg):
            raise CourseError("%s: %s: %s" % (src, key, msg))

        if not isinstance(self.name, str) or not self.name:
            fail("name", "must be a non-empty string, got %r" % (self.name,))
        if not isinstance(self.held_out, (bool, np.bool_)):
            fail("held_out", "must be true or false, got %r" % (self.held_out,))
        object.__setattr__(self, "held_out", bool(self.held_out))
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
        """The course as the YAML mapping of the course-file format (``held_out`` only when
        set)."""
        v = self.flight_volume.tolist()
        d = {
            "name": self.name,
            "flight_volume": {"x": v[0], "y": v[1], "z": v[2]},
            "floor_z": self.floor_z,
            "start": [float(x) for x in self.start],
            "gates": [[float(g.x), float(g.y), float(g.z), float(g.yaw)] for g in self.gates],
        }
        if self.held_out:
            d["held_out"] = True
        return d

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

    def approach_offsets_rad(self):
        """Per gate, its yaw less the heading of its straight approach (previous gate, or the
        start, -> the gate), rad in [-pi, pi): how far the gate stands off its approach."""
        pts = [self.start[:3]] + [g.position for g in self.gates]
        out = []
        for a, g in zip(pts[:-1], self.gates):
            h = math.atan2(g.y - a[1], g.x - a[0])
            out.append(float(wrap_angle(g.yaw - h)))
        return out

    def total_turn_rad(self):
        """Sum of |yaw change| from gate to gate, rad."""
        return float(sum(abs(float(wrap_angle(b.yaw - a.yaw)))
                         for a, b in zip(self.gates[:-1], self.gates[1:])))

    def summary(self):
        """A few lines describing the course (the CLI's output)."""
        v = self.flight_volume
        lines = ["course %s (%s): %d gate(s)%s" % (self.name, self.source, self.n_gates,
                                                   ", held out (evaluation only)"
                                                   if self.held_out else ""),
                 "flight volume x [%g, %g] y [%g, %g] z [%g, %g] m, floor z %g m"
                 % (tuple(v.ravel()) + (self.floor_z,)),
                 "start x %.2f y %.2f z %.2f m, yaw %.1f deg (at rest)"
                 % (self.start[0], self.start[1], self.start[2], math.degrees(self.start[3]))]
        for i, (g, (d, dz, turn), off) in enumerate(zip(self.gates, self.segments(),
                                                       self.approach_offsets_rad())):
            lines.append("  gate %d: x %.2f y %.2f z %.2f m, yaw %.1f deg; segment %.2f m, "
                         "dz %+.2f m, turn %+.1f deg, %+.1f deg off its approach"
                         % (i, g.x, g.y, g.z, math.degrees(g.yaw), d, dz, math.degrees(turn),
                            math.degrees(off)))
        z = [g.z for g in self.gates]
        lines.append("total gate-to-gate turn %.1f deg, gate heights %.2f..%.2f m"
                     % (math.degrees(self.total_turn_rad()), min(z), max(z)))
        bad = segment_violations(self, SEGMENT_CLEARANCE_M)
        lines.append("straight segments clear of the other gates' frames by >= %g m: %s"
                     % (SEGMENT_CLEARANCE_M, "yes" if not bad else "no (%s)" % ", ".join(
                         "segment %d near gates[%d]" % sg for sg in bad)))
        lines.append("lap-time lower bound %.2f s" % self.lower_bound_s())
        return "\n".join(lines)


# -- loading ------------------------------------------------------------------------------------
def courses_dir():
    """The folder of the shipped courses: ``$GATE_SIM_COURSES_DIR`` if set, else
    ``src/gate_sim/courses`` next to this source (source and devel space), else
    ``<prefix>/share/gate_sim/courses`` of an install (module in
    ``<prefix>/lib/python3/dist-packages/gate_sim/core``)."""
    env = os.environ.get("GATE_SIM_COURSES_DIR")
    if env:
        return env
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # gate_sim/, above core/
    source = os.path.normpath(os.path.join(here, "..", "..", "courses"))
    if os.path.isdir(source):
        return source
    installed = os.path.normpath(os.path.join(here, "..", "..", "..", "..", "share", "gate_sim",
                                              "courses"))
    return installed if os.path.isdir(installed) else source


def named_courses(held_out=None):
    """``{name: path}`` of the shipped courses (``*.yaml`` in :func:`courses_dir`).

    :param held_out: None: all of them; True: the held-out ones only (their file says
        ``held_out: true``: for evaluation only); False: the others (what training may use).
    """
    d = courses_dir()
    if not os.path.isdir(d):
        return {}
    out = {f[:-5]: os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".yaml")}
    if held_out is None:
        return out
    return {k: p for k, p in out.items() if load_course(p).held_out == bool(held_out)}


def held_out_courses():
    """``{name: path}`` of the shipped held-out courses (:func:`named_courses` ``held_out=True``;
    docs/course.md "Held-out courses")."""
    return named_courses(held_out=True)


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
    held_out = d.get("held_out", False)
    if not isinstance(held_out, bool):
        raise CourseError("%s: held_out: must be true or false, got %r" % (src, held_out))
    return Course(name=name.strip(), flight_volume=rows, floor_z=floor, start=start, gates=gates,
                  source=src, held_out=held_out)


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
    lines = ["name: %s" % yaml.safe_dump(d["name"]).splitlines()[0]]
    if d.get("held_out"):
        lines.append("held_out: true")
    lines += ["flight_volume: {x: [%r, %r], y: [%r, %r], z: [%r, %r]}"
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


def paper_course(config=None):
    """The paper's single gate as a one-gate course in its own frame (the gate at the origin):
    the flight volume is ``config.bounds_m``, the floor its bottom; with :data:`PAPER_RULES` the
    starts are drawn from ``config.start_region`` (its centre is the course's nominal start).

    :param config: a :class:`gate_sim.core.sim_config.SimConfig` (default ``SimConfig()``).
    """
    from .sim_config import SimConfig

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
