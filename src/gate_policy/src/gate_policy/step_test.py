"""The paper's step-input test for system identification, without ROS (Python 3.8).

Schedule, safety checks and commands; every input carries its time ``t`` (one monotonic clock).
The bag it records is fitted by ``rosrun gate_sim identify``; the test, its states and limits:
docs/sysid.md. The ROS node: :mod:`gate_policy.step_test_node`.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from gate_sim.core import spec
from gate_sim.ros.param_decl import param

AXES = ("vx", "vy", "vz", "yaw_rate")
OFFBOARD = "OFFBOARD"

WAIT_POSE = "WAIT_POSE"
STREAM_ZERO = "STREAM_ZERO"
WAIT_OFFBOARD = "WAIT_OFFBOARD"
TEST = "TEST"
DONE = "DONE"
ABORT = "ABORT"
STATES = (WAIT_POSE, STREAM_ZERO, WAIT_OFFBOARD, TEST, DONE, ABORT)
FINAL_STATES = (DONE, ABORT)

#: Largest step per axis the test accepts (m/s, m/s, m/s, rad/s): half the trained limits.
MAX_STEP = tuple(float(v) for v in 0.5 * spec.ACTION_SCALE)
ZERO = np.zeros(4)


def _four(value, name, positive=True):
    v = np.asarray(value, dtype=np.float64).ravel()
    if v.size == 1:
        v = np.repeat(v, 4)
    if v.shape != (4,) or not np.all(np.isfinite(v)) or (positive and np.any(v <= 0)):
        raise ValueError("%s must be 1 or 4 finite %snumbers (vx, vy, vz, yaw_rate), got %r"
                         % (name, "positive " if positive else "", value))
    return tuple(float(x) for x in v)


@dataclass
class StepTestParams:
    """Parameters of :class:`StepTestCore` (SI units); defaults are the paper-style test."""

    axes: Tuple[str, ...] = param(AXES, doc="axes to test, in order (names from AXES: vx, vy, "
                                  "vz, yaw_rate; a list or a comma-separated text)")
    step: Tuple[float, ...] = param((0.5, 0.5, 0.3, 0.5), unit="m/s, rad/s",
                                    doc="step height per axis (vx, vy, vz, yaw_rate), at most "
                                        "half the trained limit")
    step_s: Tuple[float, ...] = param((1.5, 1.5, 1.0, 1.0), unit="s",
                                      doc="length of each +step and -step per axis")
    zero_s: float = param(1.0, unit="s", doc="zero command after each step (the open-loop decay)")
    hold_s: float = param(2.0, unit="s", doc="position hold between axes")
    settle_s: float = param(1.0, unit="s", doc="position hold at the start, before the first step")
    repeat: int = param(1, doc="times the whole axis sequence is flown")
    kp_pos: float = param(1.0, unit="1/s", doc="position-hold gain")
    kp_yaw: float = param(1.0, unit="1/s", doc="yaw-hold gain")
    hold_max_speed: float = param(0.5, unit="m/s", doc="speed limit of the position hold")
    hold_max_yaw_rate: float = param(0.5, unit="rad/s", doc="yaw-rate limit of the position hold")
    box_m: Tuple[float, ...] = param((1.5, 1.5, 1.5), unit="m",
                                     doc="half sizes (x, y, z) of the safety box around the start")
    stale_pose_s: float = param(0.2, unit="s", doc="a pose older than this is stale (ABORT)")
    stream_zero_s: float = param(1.5, unit="s", doc="zero setpoints streamed before any OFFBOARD "
                                 "/ arming request (>= 1)")
    auto_offboard: bool = param(False, doc="request OFFBOARD once the zero stream is done (sim; on "
                                "the vehicle: the pilot switches)")
    auto_arm: bool = param(False, doc="request arming once the zero stream is done (sim)")
    request_interval_s: float = param(1.0, unit="s",
                                      doc="minimum time between two requests of the same kind")
    hold_mode: str = param("AUTO.LOITER", doc="mode requested at DONE and on ABORT (PX4 custom "
                           "mode)")

    def __post_init__(self):
        axes = self.axes
        if isinstance(axes, str):
            axes = [a for a in axes.replace(" ", "").split(",") if a]
        axes = tuple(axes)
        bad = [a for a in axes if a not in AXES]
        if not axes or bad:
            raise ValueError("axes must be a non-empty subset of %s, got %r" % (AXES, self.axes))
        self.axes = axes
        self.step = _four(self.step, "step")
        self.step_s = _four(self.step_s, "step_s")
        for j, a in enumerate(AXES):
            if self.step[j] > MAX_STEP[j]:
                raise ValueError("step %s = %g exceeds the safe limit %g (half the trained "
                                 "limit)" % (a, self.step[j], MAX_STEP[j]))
        for name in ("zero_s", "hold_s", "kp_pos", "kp_yaw", "hold_max_speed",
                     "hold_max_yaw_rate", "stale_pose_s", "stream_zero_s", "request_interval_s"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError("%s must be finite and > 0, got %r" % (name, v))
            setattr(self, name, v)
        s = float(self.settle_s)
        if not (math.isfinite(s) and s >= 0):
            raise ValueError("settle_s must be finite and >= 0, got %r" % (self.settle_s,))
        self.settle_s = s
        if self.stream_zero_s < 1.0:
            raise ValueError("stream_zero_s must be >= 1 s (PX4 needs a setpoint stream before "
                             "OFFBOARD), got %r" % (self.stream_zero_s,))
        if int(self.repeat) != self.repeat or int(self.repeat) < 1:
            raise ValueError("repeat must be an integer >= 1, got %r" % (self.repeat,))
        self.repeat = int(self.repeat)
        box = np.asarray(self.box_m, dtype=np.float64).ravel()
        if box.size == 1:
            box = np.repeat(box, 3)
        if box.shape != (3,) or not np.all(np.isfinite(box)) or np.any(box <= 0):
            raise ValueError("box_m must be 1 or 3 positive half sizes (x, y, z), got %r"
                             % (self.box_m,))
        self.box_m = tuple(float(b) for b in box)
        for j, a in enumerate(AXES[:3]):
            if a in self.axes and self.step[j] * self.step_s[j] > 0.8 * box[j]:
                raise ValueError(
                    "the %s step moves the vehicle about step x step_s = %.2f m, more than 0.8 "
                    "of the safety box half size %.2f m: shorten the step or widen box_m"
                    % (a, self.step[j] * self.step_s[j], box[j]))
        if not isinstance(self.hold_mode, str) or not self.hold_mode or self.hold_mode == OFFBOARD:
            raise ValueError("hold_mode must be a non-OFFBOARD PX4 mode, got %r"
                             % (self.hold_mode,))

    @classmethod
    def from_dict(cls, d: Optional[Dict[str, Any]] = None):
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError("unknown step test parameter(s): %s" % ", ".join(unknown))
        return cls(**d)

    def to_dict(self):
        return asdict(self)


@dataclass
class Segment:
    """One piece of the schedule: ``kind`` "hold" (P to the start) or "open" (``command``)."""

    name: str
    kind: str
    start_s: float
    duration_s: float
    axis: Optional[str] = None
    command: Tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)

    @property
    def end_s(self):
        return self.start_s + self.duration_s


def schedule(params: StepTestParams) -> List[Segment]:
    """The test's segments, times from the start of TEST: ``settle_s`` of position hold, then per
    axis (``repeat`` times) ``+step`` for ``step_s``, zero for ``zero_s``, ``-step``, zero (open
    loop, other axes zero) and ``hold_s`` of position hold back to the start."""
    segs = []
    t = 0.0

    def add(name, kind, dur, axis=None, cmd=(0.0, 0.0, 0.0, 0.0)):
        nonlocal t
        if dur > 0:
            segs.append(Segment(name, kind, t, float(dur), axis, tuple(float(c) for c in cmd)))
            t += dur

    add("settle", "hold", params.settle_s)
    for r in range(params.repeat):
        for a in params.axes:
            j = AXES.index(a)
            for tag, sign, dur in (("+", 1.0, params.step_s[j]), ("0", 0.0, params.zero_s),
                                   ("-", -1.0, params.step_s[j]), ("0", 0.0, params.zero_s)):
                cmd = [0.0] * 4
                cmd[j] = sign * params.step[j]
                add("%s%s" % (a, tag), "open", dur, a, cmd)
            add("hold", "hold", params.hold_s)
    return segs


def duration_s(params: StepTestParams) -> float:
    """Length of the test from the first TEST tick, s."""
    segs = schedule(params)
    return segs[-1].end_s if segs else 0.0


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class TickOutput:
    """What the node does this period."""

    command: np.ndarray
    state: str
    segment: Optional[str]
    #: FCU requests: ("set_mode", name) or ("arm", True)
    requests: List[Tuple[str, Any]]
    finished: bool


class StepTestCore(object):
    """The step test's logic; feed it poses and FCU states, call :meth:`tick` once per period.

    WAIT_POSE -> STREAM_ZERO (zero setpoints, stream_zero_s) -> WAIT_OFFBOARD (requests or the
    pilot) -> TEST (the :func:`schedule`, from the pose where the FCU first reports armed +
    OFFBOARD; hold segments: P control to that start, clipped) -> DONE. ABORT during TEST: the
    pose leaves the box (``box_m``), goes stale or is not finite, or the pilot takes over (then no
    mode request). DONE and ABORT request ``hold_mode`` and are final; :attr:`finished` turns true
    once the FCU is no longer armed + OFFBOARD.
    """

    def __init__(self, params: Optional[StepTestParams] = None):
        self.params = params or StepTestParams()
        self.segments = schedule(self.params)
        self.total_s = self.segments[-1].end_s
        self.state = WAIT_POSE
        self.reason = ""  # why ABORT
        self.events = []  # (t, text), oldest first; the node logs and clears them
        self._pose = None  # (position (3,), yaw, t)
        self._fcu = (False, "", None)  # armed, mode, t
        self._t_state = None
        self._t_test = None
        self._start = None  # (position (3,), yaw)
        self._last_request = {}
        self._seg_i = 0

    # -- inputs ----------------------------------------------------------------------------------
    def on_pose(self, position, yaw, t):
        """A pose (world ENU position (3,) m, yaw rad) measured at ``t``. Non-finite poses are
        kept (they make the pose invalid: pre-flight back to WAIT_POSE, in TEST an ABORT)."""
        self._pose = (np.asarray(position, dtype=np.float64).copy(), float(yaw), float(t))

    def on_state(self, armed, mode, t):
        """The FCU's ``/mavros/state``."""
        self._fcu = (bool(armed), str(mode), float(t))

    # -- queries ---------------------------------------------------------------------------------
    @property
    def fcu_in_control(self):
        return self._fcu[0] and self._fcu[1] == OFFBOARD

    @property
    def finished(self):
        return self.state in FINAL_STATES and not self.fcu_in_control

    @property
    def start(self):
        """``(position (3,), yaw)`` of the test's start, None before TEST."""
        return None if self._start is None else (self._start[0].copy(), self._start[1])

    def pose_problem(self, t):
        """None if the latest pose is valid and fresh at ``t``, else the reason."""
        if self._pose is None:
            return "no pose yet"
        p, yaw, tp = self._pose
        if not (np.all(np.isfinite(p)) and math.isfinite(yaw)):
            return "pose not finite: %s, yaw %r" % (p.tolist(), yaw)
        if t - tp > self.params.stale_pose_s:
            return "pose stale: %.3f s old (limit %.3f s)" % (t - tp, self.params.stale_pose_s)
        return None

    # -- the control period ----------------------------------------------------------------------
    def tick(self, t):
        t = float(t)
        req = []
        cmd = ZERO
        segment = None
        problem = self.pose_problem(t)
        s = self.state
        if s in (WAIT_POSE, STREAM_ZERO, WAIT_OFFBOARD):
            if problem is not None:
                if s != WAIT_POSE:
                    self._enter(WAIT_POSE, t, problem)
            elif s == WAIT_POSE:
                self._enter(STREAM_ZERO, t, "valid pose")
            elif s == STREAM_ZERO and t - self._t_state >= self.params.stream_zero_s:
                self._enter(WAIT_OFFBOARD, t, "zero setpoints streamed for %.2f s"
                            % (t - self._t_state))
            if self.state == WAIT_OFFBOARD:
                if self.fcu_in_control:
                    p, yaw, _ = self._pose
                    self._start = (p.copy(), yaw)
                    self._t_test = t
                    self._seg_i = 0
                    self._enter(TEST, t, "FCU armed + OFFBOARD: start (%.3f, %.3f, %.3f) m yaw "
                                "%.3f rad, %.1f s of test" % (p[0], p[1], p[2], yaw, self.total_s))
                else:
                    armed, mode, _ = self._fcu
                    if self.params.auto_offboard and mode != OFFBOARD:
                        self._request(req, "set_mode", OFFBOARD, t)
                    if self.params.auto_arm and not armed:
                        self._request(req, "arm", True, t)
        if self.state == TEST:
            cmd, segment = self._test_tick(t, problem)
        if self.state in FINAL_STATES and self.fcu_in_control and not (
                self.state == ABORT and self.reason.startswith("FCU")):
            self._request(req, "set_mode", self.params.hold_mode, t)
        return TickOutput(np.array(cmd, dtype=np.float64), self.state, segment, req,
                          self.finished)

    def _test_tick(self, t, problem):
        if not self.fcu_in_control:
            armed, mode, _ = self._fcu
            self._abort(t, "FCU left armed + OFFBOARD (armed %s, mode %s): pilot override"
                        % (armed, mode))
            return ZERO, None
        if problem is not None:
            self._abort(t, problem)
            return ZERO, None
        p, yaw, _ = self._pose
        p0, yaw0 = self._start
        off = p - p0
        box = np.asarray(self.params.box_m)
        if np.any(np.abs(off) > box):
            self._abort(t, "left the safety box: offset (%.3f, %.3f, %.3f) m from the start, "
                        "half sizes %s m" % (off[0], off[1], off[2], list(self.params.box_m)))
            return ZERO, None
        el = t - self._t_test
        if el >= self.total_s:
            self._enter(DONE, t, "step test complete (%.1f s)" % el)
            return ZERO, None
        while self._seg_i < len(self.segments) - 1 and el >= self.segments[self._seg_i].end_s:
            self._seg_i += 1
        seg = self.segments[self._seg_i]
        if seg.kind == "open":
            cmd = np.array(seg.command)
        else:
            pr = self.params
            v = np.clip(pr.kp_pos * (p0 - p), -pr.hold_max_speed, pr.hold_max_speed)
            w = float(np.clip(pr.kp_yaw * _wrap(yaw0 - yaw), -pr.hold_max_yaw_rate,
                              pr.hold_max_yaw_rate))
            cmd = np.append(v, w)
        return spec.clamp_command(cmd), seg.name

    # -- helpers ---------------------------------------------------------------------------------
    def _abort(self, t, why):
        self.reason = why
        self._enter(ABORT, t, why)

    def _enter(self, state, t, why):
        self.events.append((t, "%s -> %s: %s" % (self.state, state, why)))
        if len(self.events) > 200:
            del self.events[:-200]
        self.state = state
        self._t_state = t

    def _request(self, req, kind, value, t):
        last = self._last_request.get((kind, value))
        if last is None or t - last >= self.params.request_interval_s:
            self._last_request[(kind, value)] = t
            req.append((kind, value))
