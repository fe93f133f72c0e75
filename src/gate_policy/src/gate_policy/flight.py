"""The flight node's logic without ROS: state machine, safety checks, commands (Python 3.8).

Every input carries its time ``t`` (one monotonic clock), so the behaviour is unit-testable.
States and HOLD causes: :class:`FlightCore` and docs/flight.md; commands go through
:func:`gate_sim.frames.action_to_world_command`; the ROS wiring: :mod:`gate_policy.policy_node`.
One path for the single gate and a race course (issue 17): a :class:`FlightTask`, a course in its
own frame (the paper's gate: :func:`gate_sim.course.paper_course`, in the frame of the gate pose;
a race course, docs/flight.md "Flying a course": in the world) with :mod:`gate_sim.course`'s
rules and observation, no copy of them.
"""
from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from gate_sim.core import (
    course_file,
    course_obs,
    course_progress,
    course_rules,
    course_source,
    frames,
    reward,
    spec,
)
from gate_sim.ros.param_decl import param

WAIT_POSE = "WAIT_POSE"
STREAM_ZERO = "STREAM_ZERO"
WAIT_OFFBOARD = "WAIT_OFFBOARD"
FLY = "FLY"
PASSED = "PASSED"
STOP = "STOP"
HOLD = "HOLD"
STATES = (WAIT_POSE, STREAM_ZERO, WAIT_OFFBOARD, FLY, PASSED, STOP, HOLD)
#: States in which the node has (had) control of the vehicle.
IN_CONTROL_STATES = (FLY, PASSED, STOP)
FINAL_STATES = (STOP, HOLD)
PRE_FLIGHT_STATES = (WAIT_POSE, STREAM_ZERO, WAIT_OFFBOARD)

OFFBOARD = "OFFBOARD"
VELOCITY_SOURCES = ("mavros", "pose_diff")
ZERO = np.zeros(4)
#: mavros_msgs/ExtendedState.LANDED_STATE_IN_AIR.
LANDED_STATE_IN_AIR = 2
#: mavros's /mavros/battery voltage when PX4 does not know it (UINT16_MAX mV), V.
BATTERY_VOLTAGE_UNKNOWN_V = 65.535
#: The only mavros ``setpoint_velocity/mav_frame`` the node flies with (mavros's default).
LOCAL_NED = "LOCAL_NED"
#: Largest trained speed (m/s) and yaw rate (rad/s): the jump limits scale with them.
V_MAX = float(np.linalg.norm(spec.ACTION_SCALE[0:3]))
YAW_RATE_MAX = float(spec.ACTION_SCALE[3])
#: The node's master checks (cmd_vel publishers, mav_frame) must be this recent at takeover, s.
NODE_CHECK_MAX_AGE_S = 3.0
#: Tolerance of the start-region comparison (rounding of the frame transforms).
_REGION_TOL = 1e-6
_NUMBER = re.compile(r"[-+]?\d[\d.]*")
#: Slack of the course start check (hand placement, mocap noise): m on the distance and height
#: ranges, rad on the yaw range (the ranges are gate_sim.course's generator rules).
COURSE_START_TOL_M = 0.1
COURSE_START_TOL_RAD = math.radians(3.0)


def course_start_faults(course, position, yaw):
    """Texts of the ways a drone at world ``position`` / ``yaw`` is outside the start rules of
    the course generator (:mod:`gate_sim.course`: the start the course actor was trained from),
    or ``[]``.

    The rules, relative to gate 0: in front of it (gate-frame x < 0), at a horizontal distance in
    ``RANDOM_FIRST_DISTANCE_M``, ``RANDOM_START_HEIGHT_M`` above ``floor_z``, facing it within
    ``RANDOM_START_YAW_JITTER_RAD``; each range widened by :data:`COURSE_START_TOL_M` /
    :data:`COURSE_START_TOL_RAD`. (The generator's 1.5 m horizontal margin is a placement rule,
    not checked: the geofence is the flight volume.)
    """
    g = course.gates[0]
    p = np.asarray(position, dtype=np.float64).reshape(3)
    out = []
    gx = float(frames.world_to_gate_position(p, g)[0])
    if gx >= 0.0:
        out.append("course start: the drone is not in front of gates[0] (gate-frame x %.3f m "
                   ">= 0)" % gx)
    d = math.hypot(g.x - p[0], g.y - p[1])
    lo, hi = course_source.RANDOM_FIRST_DISTANCE_M
    if not lo - COURSE_START_TOL_M <= d <= hi + COURSE_START_TOL_M:
        out.append("course start: horizontal distance to gates[0] %.3f m not in [%.2f, %.2f] m"
                   % (d, lo, hi))
    h = float(p[2]) - course.floor_z
    lo, hi = course_source.RANDOM_START_HEIGHT_M
    if not lo - COURSE_START_TOL_M <= h <= hi + COURSE_START_TOL_M:
        out.append("course start: height above floor_z %.3f m not in [%.2f, %.2f] m" % (h, lo, hi))
    heading = math.atan2(g.y - p[1], g.x - p[0])
    off = abs(_wrap(float(yaw) - heading))
    lim = course_source.RANDOM_START_YAW_JITTER_RAD
    if off > lim + COURSE_START_TOL_RAD:
        out.append("course start: yaw %.1f deg off the heading to gates[0] (limit %.1f deg)"
                   % (math.degrees(off), math.degrees(lim)))
    return out


def course_fence(course, params):
    """The world box (3, 2) the drone must stay in on ``course``: the course's flight volume,
    intersected with ``params.geofence_world`` when set; its z floor raised to ``floor_z``.

    :raises ValueError: the intersection is empty, or on the vehicle (``params.sim`` false) a
        gate centre or the start not strictly between ``world_floor_z_m`` and
        ``world_ceiling_z_m`` (naming the gate and the parameter).
    """
    box = np.array(course.flight_volume, dtype=np.float64)
    box[2, 0] = max(box[2, 0], course.floor_z)
    if params.geofence_world is not None:
        w = np.asarray(params.geofence_world, dtype=np.float64)
        box[:, 0] = np.maximum(box[:, 0], w[:, 0])
        box[:, 1] = np.minimum(box[:, 1], w[:, 1])
        if np.any(box[:, 0] >= box[:, 1]):
            raise ValueError("geofence_world %s and the flight volume of course %s do not "
                             "overlap" % (np.round(w, 3).tolist(), course.name))
    if not params.sim:
        points = [("start", course.start[2])] + [("gates[%d]" % i, g.z)
                                                 for i, g in enumerate(course.gates)]
        for what, z in points:
            if not params.world_floor_z_m < z < params.world_ceiling_z_m:
                raise ValueError(
                    "course %s: %s z %.3f m is not between world_floor_z_m %.3f m and "
                    "world_ceiling_z_m %.3f m (the vehicle fence): change the course or those "
                    "params" % (course.name, what, z, params.world_floor_z_m,
                                params.world_ceiling_z_m))
    return box


#: The node's pass rule on the paper's gate: the drone centre beyond the gate box by half the drone
#: (target-frame x > this, m), anywhere in y and z; no crash outcomes. No gate_sim.course.Rules
#: option: PAPER_RULES' box-overlap success fires while the drone box is still in the gate box.
PAPER_PASSED_X_M = spec.GATE_PASSED_X_M
#: FlightTask.texts of the paper's gate and of a course (the world-fence ending: the course's).
_PAPER_TEXTS = {"fence": "", "finished": "gate passed: gate-frame x %(x).3f m > %(limit).3f m",
                "timeout": "gate not passed within %(s).1f s of FLY (max_fly_s)"}
_COURSE_TEXTS = {"finished": "course %(name)s finished: %(n)d gate(s) passed",
                 "timeout": "gates[%(i)d] not passed within %(s).1f s (max_fly_s, per gate)"}


@dataclass(frozen=True)
class FlightTask:
    """What :class:`FlightCore` flies (:func:`flight_task`): ``course`` in its own frame, whose pose
    in the world is ``origin``, observed as ``layout``. ``rules`` (:class:`gate_sim.course.Rules`)
    give the start check (``random_start``: the start region, else :func:`course_start_faults`)
    and, without ``passed_x_m`` (:data:`PAPER_PASSED_X_M`), each period's pass and crash rules
    (:func:`gate_sim.course.period_one`). Geofence boxes (3, 2) or None: ``fence`` (course frame),
    ``fence_world``. ``texts``: ``"fence"`` ends the world-fence fault, ``"timeout"`` (max_fly_s)
    and ``"finished"`` are the HOLD / PASSED reasons (``%`` with a dict of the values)."""

    course: Any
    origin: frames.GatePose
    layout: str
    rules: Any
    passed_x_m: Optional[float]
    fence: Optional[np.ndarray]
    fence_world: Optional[np.ndarray]
    texts: Dict[str, str]

    def gate(self, i):
        """Gate ``i`` of the course (virtual ones beyond the last) in the world."""
        g, o = self.course.gate(i), self.origin
        return frames.GatePose(*frames.gate_to_world_position(g.position, o), o.yaw + g.yaw)


def flight_task(gate, params, course=None, layout="gate"):
    """The :class:`FlightTask` of the params: no ``course``: the paper's gate, its one-gate course
    in the gate frame at ``gate`` (PAPER_RULES, :data:`PAPER_PASSED_X_M`, fences ``geofence_gate``
    and ``geofence_world``, 8 inputs); else ``course`` in the world (COURSE_RULES, ``layout``, the
    fence :func:`course_fence`: :raises ValueError: it does not fit the params)."""
    if course is None:
        world = params.geofence_world
        return FlightTask(course_file.paper_course(), gate, "gate", course_rules.PAPER_RULES,
                          PAPER_PASSED_X_M, np.asarray(params.geofence_gate, dtype=np.float64),
                          None if world is None else np.asarray(world, dtype=np.float64),
                          _PAPER_TEXTS)
    box = course_fence(course, params)
    return FlightTask(course, frames.GatePose(), layout, course_rules.COURSE_RULES, None, None, box,
                      dict(_COURSE_TEXTS, fence=" (course %s flight volume %s)"
                           % (course.name, np.round(box, 3).tolist())))


def _box(value, name, rows=3, what="x, y, z"):
    b = np.asarray(value, dtype=np.float64)
    if b.shape != (rows, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 0] >= b[:, 1]):
        raise ValueError("%s must be %d finite [min, max] rows (%s), got %r"
                         % (name, rows, what, value))
    return b


def quaternion_fault(x, y, z, w):
    """Text of a pose quaternion's fault (non-finite, all-zero, not normalisable), or None."""
    q = np.array([x, y, z, w], dtype=np.float64)
    if not np.all(np.isfinite(q)):
        return "pose quaternion has NaN/inf: %s" % q.tolist()
    n = float(np.linalg.norm(q))
    if n < 1e-3:
        return "pose quaternion is not normalisable (norm %.3g): %s" % (n, q.tolist())
    return None


def sample_time(arrival, now, stamp):
    """When a message was measured, on the clock of ``arrival`` (the node's monotonic clock).

    ``now`` and ``stamp`` are on the ROS clock (s): a set stamp (> 0, not in the future) gives
    ``arrival - (now - stamp)``; a zero or future stamp falls back to the arrival time.

    :return: ``(t, source)``, source ``"stamp"`` or ``"arrival"``.
    """
    if stamp is None or not stamp > 0.0 or not math.isfinite(stamp):
        return float(arrival), "arrival"
    age = float(now) - float(stamp)
    if age < -1e-3:  # a future stamp: the clocks disagree
        return float(arrival), "arrival"
    return float(arrival) - max(age, 0.0), "stamp"


@dataclass
class FlightParams:
    """Parameters of :class:`FlightCore`; every one has a safe default (SI units)."""

    # Each field is also a ROS parameter of the flight node (except action_repeat and
    # start_region, which the node takes from the controller): its default, unit and doc here are
    # the one declaration (gate_sim.param_decl.param); config/gate_policy.yaml and docs/flight.md
    # are generated from them (scripts/gen_params.py).
    stream_zero_s: float = param(
        1.5, unit="s", doc="zero setpoints streamed (with valid poses) before any OFFBOARD or "
        "arming request (PX4 accepts OFFBOARD only after > 1 s of > 2 Hz setpoints); >= 1")
    auto_offboard: bool = param(
        False, doc="request OFFBOARD after the zero stream (false: the pilot switches), only when "
        "armed and (vehicle) landed_state IN_AIR, every pre-flight check passes, and never again "
        "once the pilot left OFFBOARD")
    auto_arm: bool = param(
        False, doc="request arming after the zero stream (simulation; on the vehicle the pilot "
        "arms)")
    request_interval_s: float = param(
        1.0, unit="s", doc="minimum time between two identical FCU requests")
    stale_pose_s: float = param(
        0.2, unit="s", doc="no pose for longer than this: HOLD (ages from header stamps where set "
        "and not in the future, else arrival times; the node logs which)")
    max_pose_jump_m: float = param(
        0.5, unit="m", doc="consecutive poses further apart than max(this, 1.5 * 3 m/s * dt): "
        "HOLD (a NaN pose or an all-zero quaternion always holds)")
    velocity_source: str = param(
        "mavros", doc="mavros: /mavros/local_position/velocity_local; pose_diff: low-pass "
        "filtered finite difference of the mocap pose")
    stale_velocity_s: float = param(
        0.5, unit="s", doc="no mavros velocity for longer than this: HOLD (velocity_source "
        "mavros)")
    pose_diff_tau_s: float = param(
        0.05, unit="s", doc="pose_diff low-pass time constant (0 = unfiltered)")
    geofence_gate: Tuple[Tuple[float, float], ...] = param(
        tuple(tuple(r) for r in spec.BOUNDS_M.tolist()), unit="m",
        doc="geofence box in the gate frame, rows x, y, z: [min, max]: HOLD outside; default the "
        "simulation bounds (gate_sim.core.spec.BOUNDS_M), mapped into the world through the gate "
        "frame (not on a course)")
    geofence_world: Optional[Tuple[Tuple[float, float], ...]] = param(
        None, ros_default=[], type="list", unit="m",
        doc="optional extra box in the world ENU frame, same layout ([] = none), e.g. the lab's "
        "walls: [[-4, 4], [-3, 3], [0.2, 2.8]]; on a course: intersected with its flight volume")
    passed_hover_s: float = param(
        2.0, unit="s", doc="after the gate (gate-frame x > spec.GATE_PASSED_X_M): hover (zero "
        "setpoints) this long, then STOP: request stop_mode")
    hold_mode: str = param(
        "AUTO.LOITER", doc="PX4 mode requested on a safety HOLD: once when it starts if the last "
        "/mavros/state showed OFFBOARD; again (every request_interval_s) only while a "
        "/mavros/state received after the request still shows OFFBOARD; never after one that "
        "shows another mode (the pilot's)")
    stop_mode: str = param(
        "AUTO.LOITER", doc="PX4 mode requested at STOP, by the hold_mode rule (a repeat is "
        "logged)")
    #: setpoint periods each actor decision is held (actor.json training_config.action_repeat)
    action_repeat: int = 1
    sim: bool = param(
        False, ros_default="", type="bool",
        doc="required: true: the realtime gate_sim (a missing battery / local pose is a warning, "
        "auto_offboard needs no IN_AIR, no world floor / ceiling); false: the vehicle, strict "
        "(each of those refuses FLY; the gate pose must be given). \"\" (unset): the node exits "
        "with status 2 naming ~sim, no guess; flight.launch sets it from its sim arg")
    #: trained start region, gate frame, rows x, y, z (m), yaw (rad): [min, max]; FLY is refused
    #: outside it (the node sets it from actor.json, else gate_sim.core.spec.START_REGION)
    start_region: Tuple[Tuple[float, float], ...] = tuple(
        tuple(r) for r in spec.START_REGION.tolist())
    max_yaw_jump_rad: float = param(
        0.3, unit="rad", doc="consecutive yaws further apart than max(this, 1.5 * pi/2 rad/s * "
        "dt): HOLD")
    frozen_pose_frames: int = param(
        25, doc="more identical poses in a row than this while commanded to move: stale (HOLD)")
    world_floor_z_m: float = param(
        0.3, unit="m", doc="vehicle (sim false): world floor of the fence; HOLD when z - |vz| * "
        "(fence_brake_tau_s + fence_latency_s) crosses it")
    world_ceiling_z_m: float = param(2.5, unit="m", doc="the same for the ceiling (z + the margin)")
    fence_brake_tau_s: float = param(
        0.4, unit="s", doc="a zero command stops within about v * tau (first-order response)")
    fence_latency_s: float = param(
        0.1, unit="s", doc="plus v * the pose-to-setpoint latency")
    max_fly_s: float = param(
        spec.MAX_EPISODE_STEPS * spec.TS_S, unit="s",
        doc="FLY longer than this without passing the (target) gate: HOLD (the training horizon; "
        "per gate on a course)")
    min_battery_fraction: float = param(
        0.25, doc="/mavros/battery percentage (0-1) below this: no FLY, HOLD if flying")
    min_battery_voltage_v: float = param(
        0.0, unit="V", doc="battery voltage below this (0 = off): no FLY, HOLD if flying")
    frame_yaw_tol_rad: float = param(
        math.radians(5.0), unit="rad", doc="before FLY: mocap yaw vs /mavros/local_position/pose "
        "yaw (5 deg)")
    frame_velocity_tol_mps: float = param(
        0.3, unit="m/s", doc="before FLY: mavros velocity vs pose-difference velocity")
    stale_fcu_state_s: float = param(
        3.0, unit="s", doc="no /mavros/state (PX4's ~1 Hz heartbeat through mavros) for longer "
        "than this: mavros or the link is dead: no FLY, HOLD if flying (any velocity_source)")
    stale_battery_s: float = param(
        5.0, unit="s", doc="no /mavros/battery for longer than this, after one came: the same")
    start_max_speed_mps: float = param(
        0.3, unit="m/s", doc="before FLY: the drone's speed (velocity_source) must be at most "
        "this: every training episode starts at rest")
    start_max_yaw_rate_rad_s: float = param(
        0.3, unit="rad/s", doc="before FLY: the same for the yaw rate")
    gate_max_jump_m: float = param(
        0.5, unit="m", doc="~gate_poses: a gate further than this from its last pose is rejected "
        "(nothing changes): HOLD in flight, FLY refused before, until a set within it arrives")
    gate_max_tilt_rad: float = param(
        math.radians(5.0), unit="rad", doc="~gate_poses: a gate tilted further than this out of "
        "the horizontal (roll / pitch) is rejected (5 deg)")

    def __post_init__(self):
        for name in ("stream_zero_s", "request_interval_s", "stale_pose_s", "max_pose_jump_m",
                     "stale_velocity_s", "passed_hover_s", "max_yaw_jump_rad", "max_fly_s",
                     "frame_yaw_tol_rad", "frame_velocity_tol_mps", "start_max_speed_mps",
                     "start_max_yaw_rate_rad_s", "stale_fcu_state_s", "stale_battery_s",
                     "gate_max_jump_m", "gate_max_tilt_rad"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError("%s must be finite and > 0, got %r" % (name, v))
            setattr(self, name, v)
        if self.stream_zero_s < 1.0:
            raise ValueError("stream_zero_s must be >= 1 s (PX4 needs a setpoint stream before "
                             "OFFBOARD), got %r" % (self.stream_zero_s,))
        tau = float(self.pose_diff_tau_s)
        if not (math.isfinite(tau) and tau >= 0):
            raise ValueError("pose_diff_tau_s must be finite and >= 0, got %r" % (tau,))
        self.pose_diff_tau_s = tau
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ValueError("velocity_source must be one of %s, got %r"
                             % (VELOCITY_SOURCES, self.velocity_source))
        self.geofence_gate = tuple(tuple(r) for r in _box(self.geofence_gate, "geofence_gate"))
        if self.geofence_world is not None and len(self.geofence_world) == 0:
            self.geofence_world = None
        if self.geofence_world is not None:
            self.geofence_world = tuple(
                tuple(r) for r in _box(self.geofence_world, "geofence_world"))
        if int(self.action_repeat) != self.action_repeat or int(self.action_repeat) < 1:
            raise ValueError("action_repeat must be an integer >= 1, got %r"
                             % (self.action_repeat,))
        self.action_repeat = int(self.action_repeat)
        self.auto_offboard = bool(self.auto_offboard)
        self.auto_arm = bool(self.auto_arm)
        self.sim = bool(self.sim)
        self.start_region = tuple(tuple(r) for r in _box(self.start_region, "start_region", 4,
                                                         "x, y, z, yaw"))
        for name in ("fence_brake_tau_s", "fence_latency_s", "min_battery_fraction",
                     "min_battery_voltage_v"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError("%s must be finite and >= 0, got %r" % (name, v))
            setattr(self, name, v)
        if self.min_battery_fraction >= 1.0:
            raise ValueError("min_battery_fraction is a fraction in [0, 1), got %r"
                             % (self.min_battery_fraction,))
        for name in ("world_floor_z_m", "world_ceiling_z_m"):
            setattr(self, name, float(getattr(self, name)))
        if not (math.isfinite(self.world_floor_z_m) and math.isfinite(self.world_ceiling_z_m)
                and self.world_floor_z_m < self.world_ceiling_z_m):
            raise ValueError("world_floor_z_m must be below world_ceiling_z_m (finite), got %r, %r"
                             % (self.world_floor_z_m, self.world_ceiling_z_m))
        if (isinstance(self.frozen_pose_frames, bool) or int(self.frozen_pose_frames)
                != self.frozen_pose_frames or int(self.frozen_pose_frames) < 1):
            raise ValueError("frozen_pose_frames must be an integer >= 1, got %r"
                             % (self.frozen_pose_frames,))
        self.frozen_pose_frames = int(self.frozen_pose_frames)
        for name in ("hold_mode", "stop_mode"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError("%s must be a PX4 mode name, got %r" % (name, getattr(self, name)))
            if getattr(self, name).upper() == OFFBOARD:
                raise ValueError("%s must not be OFFBOARD" % name)

    @classmethod
    def from_dict(cls, d):
        """Params from a mapping; unknown keys raise ValueError naming them."""
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError("unknown flight parameter(s): %s (known: %s)"
                             % (", ".join(unknown), ", ".join(sorted(known))))
        return cls(**d)

    def to_dict(self):
        return asdict(self)


class LowPassFilter(object):
    """First-order low-pass ``y += a (x - y)``, ``a = dt / (tau + dt)`` (tau = 0: pass-through).

    The first sample initialises the output. Works on scalars and numpy arrays.
    """

    def __init__(self, tau_s):
        if not (math.isfinite(tau_s) and tau_s >= 0):
            raise ValueError("tau_s must be finite and >= 0, got %r" % (tau_s,))
        self.tau_s = float(tau_s)
        self.value = None

    def reset(self):
        self.value = None

    def update(self, x, dt):
        x = np.asarray(x, dtype=np.float64)
        if self.value is None or self.tau_s == 0.0:
            self.value = x.copy()
        else:
            a = dt / (self.tau_s + dt) if dt > 0 else 0.0
            self.value = self.value + a * (x - self.value)
        return self.value


class PoseDiffVelocity(object):
    """World velocity and yaw rate from consecutive poses, low-pass filtered.

    ``update(t, position, yaw)`` returns ``(velocity (3,), yaw_rate)``, or None for the first
    pose (and after :meth:`reset`).
    """

    def __init__(self, tau_s=0.05):
        self._filter = LowPassFilter(tau_s)
        self._prev = None

    def reset(self):
        self._prev = None
        self._filter.reset()

    def update(self, t, position, yaw):
        p = np.asarray(position, dtype=np.float64)
        prev, self._prev = self._prev, (float(t), p.copy(), float(yaw))
        if prev is None:
            return None
        dt = float(t) - prev[0]
        if not dt > 0:
            self._prev = prev  # same or older time: ignore the sample
            return None if self._filter.value is None else self._split(self._filter.value)
        raw = np.empty(4)
        raw[0:3] = (p - prev[1]) / dt
        raw[3] = float(spec.wrap_angle(float(yaw) - prev[2])) / dt
        return self._split(self._filter.update(raw, dt))

    @staticmethod
    def _split(v):
        return v[0:3].copy(), float(v[3])


def _wrap(angle):
    """``angle`` wrapped to [-pi, pi) (a float; math, not numpy: the pose callback is hot)."""
    return (float(angle) + math.pi) % (2.0 * math.pi) - math.pi


def _box_fault(x, v, box, lead_s):
    """Text of the braking-margin violation of ``box`` (3, 2) by position ``x`` moving at ``v``
    (the same frame): some face nearer than the speed toward it times ``lead_s``; else ""."""
    for i, axis in enumerate("xyz"):
        lo = float(x[i]) - max(0.0, -float(v[i])) * lead_s
        hi = float(x[i]) + max(0.0, float(v[i])) * lead_s
        if lo < box[i, 0] or hi > box[i, 1]:
            return (" (%s %.3f m, braking margin %.3f m at v%s %.2f m/s, limits [%.3f, %.3f] m)"
                    % (axis, float(x[i]), max(float(x[i]) - lo, hi - float(x[i])), axis,
                       float(v[i]), box[i, 0], box[i, 1]))
    return ""


def _finite(*values):
    for v in values:
        if not np.all(np.isfinite(np.asarray(v, dtype=np.float64))):
            return False
    return True


@dataclass
class StepOutput:
    """What :meth:`FlightCore.step` decided for one setpoint period."""

    #: world ENU command [vx, vy, vz, yaw_rate] to publish (zeros unless flying)
    command: np.ndarray
    #: state after the step
    state: str
    #: gate-frame observation of this step (None without a valid pose)
    observation: Optional[np.ndarray]
    #: FCU requests to send now: ("mode", "OFFBOARD"), ("arm", True), ...
    requests: List[Tuple[str, Any]] = field(default_factory=list)
    #: state changes and warnings of this step, for the log
    events: List[str] = field(default_factory=list)
    #: the controller ran this step (a new decision)
    decided: bool = False
    #: the current pose / velocity / geofence fault (None when all is well)
    fault: Optional[str] = None
    #: the state and why it is there or what blocks the next one (``~status``)
    status: str = ""
    #: publish ``command``: False in WAIT_POSE (no setpoints before a valid pose, so PX4 cannot
    #: accept OFFBOARD on them)
    publish: bool = True


class FlightCore(object):
    """The flight state machine: WAIT_POSE -> STREAM_ZERO (zero setpoints, stream_zero_s) ->
    WAIT_OFFBOARD -> FLY (the controller, only while the FCU is armed + OFFBOARD) -> PASSED (hover
    passed_hover_s) -> STOP; HOLD on a safety fault while in control (e-stop, stale / bad pose or
    velocity, geofence, controller error, pilot override, low battery, max_fly_s). STOP and HOLD
    are final; STOP turns into HOLD only on an e-stop.

    Takeover is edge-triggered: WAIT_OFFBOARD -> FLY only on a change seen on ``/mavros/state``
    while in WAIT_OFFBOARD (into OFFBOARD while armed, or arming in OFFBOARD), with every
    pre-flight check passing (:meth:`preflight_checks`); an FCU found armed + OFFBOARD gets zeros
    until the pilot leaves OFFBOARD and re-enters. :attr:`status` says why (docs/flight.md).

    FLY follows the gates of the :attr:`task` (:class:`FlightTask`; the single gate is a one-gate
    course) in order: the observation is the target gate's (:attr:`gate`; on a course in the
    controller's ``layout``: 8, 12 or 16 inputs), a pass is the task's rule, each pass switches
    :attr:`gate` to the next gate (:attr:`gate_index`), the last one goes to PASSED; on a course
    touching a gate's frame (``gate_crash``) holds; ``max_fly_s`` applies per gate; geofence and
    start check are the task's (a course: :func:`course_fence`, :func:`course_start_faults`).

    :param controller: callable, observation (8, 12 or 16,) -> normalised action (4,) in
        [-1, 1] (a :class:`gate_policy.controllers.Controller`; its ``layout`` picks the course
        observation, default ``"gate"``; ``"gate+next+passed"`` needs a course).
    :param gate: :class:`gate_sim.core.frames.GatePose` in the world (ignored on a course: gate 0).
    :param params: :class:`FlightParams`.
    :param course: a :class:`gate_sim.core.course_file.Course`, or None (the single gate).
    :raises ValueError: a course that does not fit the params (:func:`course_fence`), or a
        ``"gate+next+passed"`` controller without a course (the single gate has no passed gate).
    """

    def __init__(self, controller, gate, params=None, course=None):
        self.controller = controller
        self.params = params if params is not None else FlightParams()
        p = self.params
        self.course = course
        self.layout = getattr(controller, "layout", "gate")
        course_obs.obs_layout_names(self.layout)  # ValueError on an unknown layout
        if course is None and self.layout == "gate+next+passed":
            raise ValueError("a 16-input controller (observation layout 'gate+next+passed') needs "
                             "a course (~course): the passed gate is the course's; the single "
                             "gate gives 8 values (12 with the virtual next gate)")
        self.task = flight_task(gate, p, course, self.layout)
        # target, gates passed, outcome (set by _gate_progress; the timeout is max_fly_s, per gate)
        self.progress = course_progress.CourseProgress(self.task.course,
                                                       max_steps_without_pass=None)
        self.gate = self.task.gate(0)  # the target gate in the world
        self._start_region = np.asarray(p.start_region, dtype=np.float64)
        self._course_prev = None  # course-frame position of the last pass-rule update
        self._target_since = None  # when the current target gate became the target
        self._pose_diff = PoseDiffVelocity(p.pose_diff_tau_s)
        self.state = WAIT_POSE
        self.reason = ""  # why the last transition happened
        self.blocker = None  # pre-flight: what keeps the node from the next state (None: nothing)
        self.state_since = None
        self.transitions = []  # (t, state, reason)
        # inputs
        self._pose = None  # (t, position (3,), yaw)
        self._pose_fault = None  # text of a pose fault not yet handled
        self._frozen = 0  # identical poses in a row while commanded to move
        self._vel = None  # (t, velocity (3,), yaw_rate) of the observation
        self._mavros_vel = None  # (t, velocity (3,), yaw_rate) from mavros
        self._diff_vel = None  # (t, velocity (3,), yaw_rate) from the pose difference
        self._local_pose = None  # (t, position (3,), yaw) from /mavros/local_position/pose
        self._landed = None  # (t, landed_state)
        self._battery = None  # (t, voltage or None, fraction or None)
        self._mav_frame = None  # (t, frame name)
        self._cmd_publishers = None  # (t, [other node names])
        self._fcu = {"connected": False, "armed": False, "mode": ""}
        self._fcu_seen = False
        self._fcu_count = 0  # /mavros/state messages received
        self._fcu_t = None  # when the last one came
        self._final_request = None  # STOP / HOLD: (t, _fcu_count) of the last mode request
        self._final_done = False  # STOP / HOLD: no more mode requests (another mode was seen)
        self._estop = False
        self._gate_jump = None  # text of a rejected ~gate_poses jump (HOLD / FLY refused)
        self._gate_note = None  # text of the last rejected ~gate_poses (in the status)
        self.gate_updates = 0  # accepted ~gate_poses
        self._pending_events = []  # events of the inputs between two steps
        # takeover
        self._edge = None  # text of an OFFBOARD edge seen in WAIT_OFFBOARD, not yet handled
        self._had_offboard = False  # the FCU was in OFFBOARD while the node streamed
        self._pilot_left = None  # the mode the pilot chose after that: no more OFFBOARD requests
        self._refused = False  # a takeover edge was refused; the FCU is still in OFFBOARD
        self._said = (None, -math.inf)  # the last logged blocker (numbers masked) and its time
        # control
        self._stream_since = None
        self._last_request = {}
        self._stop_requests = 0
        self._action = np.zeros(4)
        self._repeat_left = 0
        self._moving = False
        self._warned = set()
        self._events = []

    # -- inputs --------------------------------------------------------------------------------
    def on_pose(self, t, position, yaw, quaternion=None):
        """A mocap pose (world ENU position in m, yaw in rad) measured at ``t``; ``quaternion``
        (x, y, z, w), when given, is checked first (see :func:`quaternion_fault`)."""
        p = self.params
        if quaternion is not None:
            fault = quaternion_fault(*quaternion)
            if fault is not None:
                self._pose_fault = fault
                return
        pos = np.asarray(position, dtype=np.float64).reshape(3)
        if not _finite(pos, yaw):
            self._pose_fault = "pose has NaN/inf: %s yaw %r" % (pos.tolist(), yaw)
            return
        t, yaw = float(t), float(yaw)
        if self._pose is not None:
            dt = max(t - self._pose[0], 0.0)
            jump = float(np.linalg.norm(pos - self._pose[1]))
            limit = max(p.max_pose_jump_m, 1.5 * V_MAX * dt)
            yaw_jump = abs(_wrap(yaw - self._pose[2]))
            yaw_limit = max(p.max_yaw_jump_rad, 1.5 * YAW_RATE_MAX * dt)
            fault = None
            if jump > limit:
                fault = ("pose jumped %.3f m between consecutive poses (limit %.3g m)"
                         % (jump, limit))
            elif yaw_jump > yaw_limit:
                fault = ("pose yaw jumped %.3f rad between consecutive poses (limit %.3g rad)"
                         % (yaw_jump, yaw_limit))
            if fault is not None:
                self._pose_fault = fault
                self._pose = (t, pos, yaw)  # the next one compares with this one
                self._pose_diff.reset()
                self._frozen = 0
                return
            if jump == 0.0 and yaw == self._pose[2]:
                self._frozen = self._frozen + 1 if self._moving else 0
                if self._frozen > p.frozen_pose_frames:
                    self._pose_fault = ("pose frozen: %d identical poses in a row while commanded "
                                        "to move (limit %d)" % (self._frozen, p.frozen_pose_frames))
                    return  # the frozen pose does not refresh the pose age
            else:
                self._frozen = 0
        self._pose = (t, pos, yaw)
        if p.velocity_source == "pose_diff" or self.state in PRE_FLIGHT_STATES:
            # (with mavros velocities the difference only serves the pre-flight frames check)
            v = self._pose_diff.update(t, pos, yaw)
            if v is not None:
                self._diff_vel = (t, v[0], v[1])
                if p.velocity_source == "pose_diff":
                    self._vel = self._diff_vel

    def on_gate_poses(self, t, positions, quaternions):
        """Gate poses measured in flight (``~gate_poses``: world ENU, one per course gate, in
        order; a re-survey or a perception node). Accepted, they replace the gates flown to (the
        target's frame, the observation, the pass rule; the single gate: its frame) from the next
        step on. Rejected, nothing changes and :attr:`status` says why: a count that is not the
        course's, a NaN, a quaternion that is not unit, a gate tilted more than
        ``gate_max_tilt_rad``, a course the gates no longer make (outside its volume), or a gate
        further than ``gate_max_jump_m`` from its last pose, which also holds in flight and
        refuses FLY before, until a set within the limits arrives.

        :param positions: (n, 3) m; :param quaternions: (n, 4) ``(x, y, z, w)``.
        :return: None (accepted) or the reason of the rejection.
        """
        p, task = self.params, self.task
        n = task.course.n_gates
        try:
            pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
            quat = np.asarray(quaternions, dtype=np.float64).reshape(-1, 4)
        except (TypeError, ValueError) as e:
            return self.reject_gate_poses("not (n, 3) positions and (n, 4) quaternions: %s" % e)
        if pos.shape[0] != n or quat.shape[0] != n:
            return self.reject_gate_poses("%d pose(s), the course has %d gate(s)"
                                     % (pos.shape[0], n))
        if not (_finite(pos) and _finite(quat)):
            return self.reject_gate_poses("NaN/inf in gates %s" % np.flatnonzero(
                ~(np.isfinite(pos).all(axis=1) & np.isfinite(quat).all(axis=1))).tolist())
        norm = np.linalg.norm(quat, axis=1)
        bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-3)
        if bad.size:
            return self.reject_gate_poses("gates[%d]: quaternion norm %.4f, not a unit quaternion"
                                     % (bad[0], norm[bad[0]]))
        up_z = 1.0 - 2.0 * (quat[:, 0] ** 2 + quat[:, 1] ** 2)  # the gate's z axis, world z
        tilt = np.arccos(np.clip(up_z, -1.0, 1.0))
        bad = np.flatnonzero(tilt > p.gate_max_tilt_rad)
        if bad.size:
            return self.reject_gate_poses("gates[%d] tilted %.1f deg out of the horizontal (limit "
                                     "%.1f deg: gate_max_tilt_rad)" % (
                                         bad[0], math.degrees(tilt[bad[0]]),
                                         math.degrees(p.gate_max_tilt_rad)))
        yaws = [frames.quaternion_to_yaw(*q) for q in quat]
        if task.passed_x_m is not None:  # the paper's gate: the pose of its frame
            new_task = replace(task, origin=frames.GatePose(*pos[0], yaws[0]))
        else:
            try:  # the course is in the world frame (origin zero)
                course = replace(task.course, gates=tuple(
                    frames.GatePose(*pos[i], yaws[i]) for i in range(n)))
            except course_file.CourseError as e:
                return self.reject_gate_poses(str(e))
            new_task = replace(task, course=course)
        old = np.array([task.gate(i).position for i in range(n)])
        jump = np.linalg.norm(pos - old, axis=1)
        far = int(np.argmax(jump))
        if jump[far] > p.gate_max_jump_m:
            text = ("~gate_poses: gates[%d] jumped %.2f m from its last pose (limit %.2f m: "
                    "gate_max_jump_m)" % (far, jump[far], p.gate_max_jump_m))
            self._gate_jump = text
            return self.reject_gate_poses(text)
        target = self.progress.target
        if self._course_prev is not None and new_task.course is not task.course \
                and target < n:
            # the last position, kept relative to the target gate that moved: a pass is judged
            # on the drone's motion against the gate, not on the gate's step (a noisy pose that
            # moves the plane past the drone must not hide the crossing)
            rel = frames.world_to_gate_position(self._course_prev, task.course.gate(target))
            self._course_prev = frames.gate_to_world_position(rel, new_task.course.gate(target))
        self.task = new_task
        if new_task.course is not task.course:
            self.course = self.progress.course = new_task.course
        self.gate = new_task.gate(target)
        self._gate_jump = self._gate_note = None
        self.gate_updates += 1
        return None

    def reject_gate_poses(self, reason):
        """Record a rejected ``~gate_poses`` (:attr:`status`, an event); returns the text."""
        if not reason.startswith("~gate_poses"):
            reason = "~gate_poses rejected: " + reason
        if reason != self._gate_note:
            self._pending_events.append(reason + " (gates unchanged)")
        self._gate_note = reason
        return reason

    def on_velocity(self, t, velocity, yaw_rate):
        """A world ENU velocity (m/s) and yaw rate (rad/s) from mavros measured at ``t``."""
        v = np.asarray(velocity, dtype=np.float64).reshape(3)
        if _finite(v, yaw_rate):
            self._mavros_vel = (float(t), v, float(yaw_rate))
            if self.params.velocity_source == "mavros":
                self._vel = self._mavros_vel

    def on_local_pose(self, t, position, yaw):
        """``/mavros/local_position/pose`` (PX4's estimate): compared with the mocap yaw."""
        pos = np.asarray(position, dtype=np.float64).reshape(3)
        if _finite(pos, yaw):
            self._local_pose = (float(t), pos, float(yaw))

    def on_extended_state(self, t, landed_state):
        """``/mavros/extended_state`` landed_state (:data:`LANDED_STATE_IN_AIR` = airborne)."""
        self._landed = (float(t), int(landed_state))

    def on_battery(self, t, voltage, percentage):
        """``/mavros/battery``: voltage (V) and remaining fraction (0-1); NaN / negative =
        unknown, and so is a voltage of 0 or :data:`BATTERY_VOLTAGE_UNKNOWN_V` (PX4's UINT16_MAX
        mV: mavros sends ``percentage = -0.01`` with it when PX4 does not know the charge)."""
        def known(x):
            return None if x is None or not math.isfinite(float(x)) or float(x) < 0 else float(x)
        volt = known(voltage)
        if volt is not None and not 0.0 < volt < BATTERY_VOLTAGE_UNKNOWN_V - 0.01:
            volt = None
        self._battery = (float(t), volt, known(percentage))

    def on_mav_frame(self, t, frame):
        """mavros's ``setpoint_velocity/mav_frame`` as read at ``t`` (None: the param is absent,
        i.e. mavros's default LOCAL_NED)."""
        self._mav_frame = (float(t), LOCAL_NED if frame is None else str(frame))

    def on_cmd_publishers(self, t, others):
        """Other nodes publishing the velocity setpoint topic, as the master listed them at
        ``t``."""
        self._cmd_publishers = (float(t), sorted(others))

    def on_fcu_state(self, t, connected, armed, mode):
        """``/mavros/state``: connection, arming and the PX4 custom mode string."""
        prev, seen = self._fcu, self._fcu_seen
        self._fcu = {"connected": bool(connected), "armed": bool(armed), "mode": str(mode)}
        self._fcu_seen = True
        self._fcu_count += 1
        self._fcu_t = float(t)
        now = self._fcu
        if self.state in FINAL_STATES and now["mode"] != OFFBOARD:
            self._final_done = True
        if now["mode"] == OFFBOARD and self.state != WAIT_POSE:
            self._had_offboard = True
        elif (self._had_offboard and self._pilot_left is None and prev["mode"] == OFFBOARD
              and now["mode"] != OFFBOARD):
            self._pilot_left = now["mode"]
        if not (seen and self.state == WAIT_OFFBOARD):
            return
        if not (now["connected"] and prev["connected"]):
            # mavros's heartbeat timeout publishes connected=False, armed=False, mode="": a
            # reconnect to an armed OFFBOARD FCU is no switch by the pilot (issue 19, defect 5)
            self._edge = None
            return
        if now["armed"] and now["mode"] == OFFBOARD:
            if prev["mode"] != OFFBOARD:
                self._edge = "FCU switched to OFFBOARD while armed"
            elif not prev["armed"]:
                self._edge = "FCU armed in OFFBOARD"
        else:
            self._edge = None

    def shutdown(self, t):
        """The node is stopping (Ctrl-C): HOLD, and the FCU requests to send before it exits
        (``hold_mode`` when the last /mavros/state showed OFFBOARD, by the HOLD rule), so what
        follows does not depend on PX4's offboard-loss parameters (issue 19, defect 8)."""
        requests = []
        self._goto(float(t), HOLD, "node shutting down")
        if self.state == HOLD:
            self._final_mode_request(float(t), requests, self.params.hold_mode)
        return requests

    def on_estop(self, t):
        """E-stop: HOLD now (latched)."""
        self._estop = True

    # -- queries -------------------------------------------------------------------------------
    @property
    def fcu_offboard(self):
        f = self._fcu
        return f["connected"] and f["armed"] and f["mode"] == OFFBOARD

    @property
    def gate_index(self):
        """The target gate's index (0-based); the number of gates once the last is passed (a
        single gate: 0, then 1 at PASSED)."""
        return self.progress.target

    @property
    def n_gates(self):
        return self.task.course.n_gates

    @property
    def observation_names(self):
        """Names of the observation values (``gate_sim.course.OBS_LAYOUTS``; 8 on the single
        gate, where a 12-input controller gets the virtual next gate appended; 8, 12 or 16 on a
        course, the controller's layout)."""
        return course_obs.obs_layout_names(self.task.layout)

    @property
    def fence_world(self):
        """The world geofence box (3, 2) or None (the single gate without geofence_world)."""
        return None if self.task.fence_world is None else self.task.fence_world.copy()

    @property
    def status(self):
        """``STATE: why`` (the blocker before FLY, else the last transition's reason)."""
        detail = self.blocker if self.state in PRE_FLIGHT_STATES and self.blocker else self.reason
        if self._gate_note and self._gate_note not in (detail or ""):
            detail = "%s; %s" % (detail, self._gate_note) if detail else self._gate_note
        return "%s: %s" % (self.state, detail) if detail else self.state

    def observation(self, t=None):
        """Observation in the target gate's frame (:attr:`gate`; ``"gate+next"``: then the next
        gate's pose in it; ``"gate+next+passed"``: then the drone's position in the passed gate's
        frame and that gate's yaw in the target's, before gate 0
        :func:`gate_sim.core.course_rules.start_gate`) from the latest pose and velocity (zero
        velocity if none): the course env's values (:func:`gate_sim.core.course_obs.
        observe_columns`) from the course's tables, the gates as last corrected
        (:meth:`on_gate_poses`)."""
        if self._pose is None:
            return None
        _, pos, yaw = self._pose
        if self._vel is None:
            vel, rate = np.zeros(3), 0.0
        else:
            vel, rate = self._vel[1], self._vel[2]
        obs = frames.world_to_gate_state(pos, yaw, vel, rate, self.gate)
        if self.task.layout == "gate":
            return obs
        b, k = self.task.course.batch(), self.progress.target
        if self.task.layout == "gate+next":
            return np.concatenate((obs, b.nxt[0, k]))
        # the passed gate (CourseBatch.pas; a course is in the world frame: ``pos`` as it is)
        passed = np.array(course_obs.passed_columns(pos, b.pas[:, 0, k], b.t[3, 0, k]))
        return np.concatenate((obs, b.nxt[0, k], passed))

    def geofence_fault(self, obs, position, velocity=None):
        """Text of the geofence violation, or None: the task's course-frame box and world box
        (on a course: its flight volume, :func:`course_fence`; no course-frame box) and, on the
        vehicle, the world floor / ceiling, each face with the braking margin: the speed toward
        it times ``fence_brake_tau_s + fence_latency_s`` (issue 19, defect 2; sim and vehicle)."""
        p = self.params
        lead = p.fence_brake_tau_s + p.fence_latency_s
        pos = np.asarray(position, dtype=np.float64)
        vel = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=np.float64)
        b, w = self.task.fence, self.task.fence_world
        if b is not None:
            o = self.task.origin
            x = frames.world_to_gate_position(pos, o)
            fault = _box_fault(x, frames.world_to_gate_position(pos + vel, o) - x, b, lead)
            if fault:
                return "outside the geofence: gate-frame position %s%s" % (
                    np.round(x, 3).tolist(), fault)
        if w is not None:
            fault = _box_fault(pos, vel, w, lead)
            if fault:
                return "outside the geofence: world position %s%s%s" % (
                    np.round(pos, 3).tolist(), fault, self.task.texts["fence"])
        if p.sim:
            return None
        vz = float(vel[2])
        z = float(position[2])
        if z - max(0.0, -vz) * lead < p.world_floor_z_m:
            return ("outside the geofence: world z %.3f m, braking margin %.3f m (vz %.2f m/s), "
                    "floor %.3f m" % (z, max(0.0, -vz) * lead, vz, p.world_floor_z_m))
        if z + max(0.0, vz) * lead > p.world_ceiling_z_m:
            return ("outside the geofence: world z %.3f m, braking margin %.3f m (vz %.2f m/s), "
                    "ceiling %.3f m" % (z, max(0.0, vz) * lead, vz, p.world_ceiling_z_m))
        return None

    def inside_geofence(self, obs, position):
        vel = None if self._vel is None else self._vel[1]
        return self.geofence_fault(obs, position, vel) is None

    def mavros_fault(self, t):
        """Text when mavros looks dead: its /mavros/state (or, once one came, /mavros/battery)
        older than ``stale_fcu_state_s`` / ``stale_battery_s``; else None. With velocity_source
        pose_diff nothing else from mavros is aged (issue 19, defect 9)."""
        p = self.params
        if self._fcu_t is not None and t - self._fcu_t > p.stale_fcu_state_s:
            return ("mavros stale: no /mavros/state for %.2f s (limit %.3g s)"
                    % (t - self._fcu_t, p.stale_fcu_state_s))
        bat = self._battery
        if bat is not None and t - bat[0] > p.stale_battery_s:
            return ("mavros stale: no /mavros/battery for %.2f s (limit %.3g s)"
                    % (t - bat[0], p.stale_battery_s))
        return None

    def preflight_checks(self, t, obs):
        """Pre-flight checks before a takeover: ``(refusals, warnings)``, lists of texts."""
        p = self.params
        refuse, warn = [], []
        if self._gate_jump:
            refuse.append(self._gate_jump)
        stale = self.mavros_fault(t)
        if stale:
            refuse.append(stale)
        soft = warn if p.sim else refuse  # missing data: a warning in sim, a refusal on the vehicle
        pubs = self._cmd_publishers
        if pubs is None or t - pubs[0] > NODE_CHECK_MAX_AGE_S:
            refuse.append("cmd_vel publishers not checked on the master yet")
        elif pubs[1]:
            refuse.append("another node publishes the velocity setpoints: %s" % ", ".join(pubs[1]))
        mf = self._mav_frame
        if mf is None or t - mf[0] > NODE_CHECK_MAX_AGE_S:
            refuse.append("mavros setpoint_velocity/mav_frame not read yet")
        elif mf[1] != LOCAL_NED:
            refuse.append("mavros setpoint_velocity/mav_frame is %r, must be %s (else the "
                          "commands are flown in another frame)" % (mf[1], LOCAL_NED))
        if self._vel is None:
            refuse.append("no velocity yet (the start must be at rest)")
        else:
            speed, rate = float(np.linalg.norm(self._vel[1])), abs(self._vel[2])
            if speed > p.start_max_speed_mps:
                refuse.append("not at rest: speed %.2f m/s > start_max_speed_mps %.2f m/s (the "
                              "actor was trained from rest)" % (speed, p.start_max_speed_mps))
            if rate > p.start_max_yaw_rate_rad_s:
                refuse.append("not at rest: yaw rate %.2f rad/s > start_max_yaw_rate_rad_s %.2f "
                              "rad/s" % (rate, p.start_max_yaw_rate_rad_s))
        if self.task.rules.random_start:  # trained from the start region: FLY only inside it
            region = self._start_region  # in gates[0]'s frame (the observation before FLY)
            for i, name in enumerate(("x", "y", "z", "yaw")):
                v = float(obs[i])
                if v < region[i, 0] - _REGION_TOL or v > region[i, 1] + _REGION_TOL:
                    refuse.append("outside the trained start region: gate-frame %s %.3f not in "
                                  "[%.3f, %.3f]" % (name, v, region[i, 0], region[i, 1]))
        else:  # trained from the course's start: the generator's start rules (course frame)
            o = self.task.origin
            refuse.extend(course_start_faults(self.task.course, frames.world_to_gate_position(
                self._pose[1], o), self._pose[2] - o.yaw))
        bat = self._battery
        if bat is None or (bat[1] is None and bat[2] is None):
            soft.append("no battery state on /mavros/battery (or PX4 does not know the charge)")
        else:
            low = self._battery_low()
            if low:
                refuse.append(low)
        lp = self._local_pose
        if lp is None or t - lp[0] > p.stale_velocity_s:
            soft.append("frames check: no recent /mavros/local_position/pose")
        else:
            d = abs(float(spec.wrap_angle(self._pose[2] - lp[2])))
            if d > p.frame_yaw_tol_rad:
                refuse.append("frames check: mocap yaw and mavros local yaw differ by %.1f deg "
                              "(limit %.1f deg)"
                              % (math.degrees(d), math.degrees(p.frame_yaw_tol_rad)))
        mv, dv = self._mavros_vel, self._diff_vel
        if mv is None or t - mv[0] > p.stale_velocity_s or dv is None:
            soft.append("frames check: no recent mavros velocity and pose-difference velocity")
        else:
            d = float(np.linalg.norm(mv[1] - dv[1]))
            if d > p.frame_velocity_tol_mps:
                refuse.append("frames check: mavros velocity %s and pose-difference velocity %s "
                              "differ by %.2f m/s (limit %.2f m/s)"
                              % (np.round(mv[1], 2).tolist(), np.round(dv[1], 2).tolist(), d,
                                 p.frame_velocity_tol_mps))
        return refuse, warn

    # -- the step ------------------------------------------------------------------------------
    def step(self, t):
        """One setpoint period at time ``t``: returns a :class:`StepOutput`."""
        t = float(t)
        p = self.params
        self._events, self._pending_events = self._pending_events, []
        requests = []
        if self.state_since is None:
            self.state_since = t

        fault = self._fault(t)
        obs = self.observation(t)
        if obs is not None and not _finite(obs):
            obs = None
        geofence = False
        if fault is None and obs is not None:
            fault = self.geofence_fault(obs, self._pose[1],
                                        None if self._vel is None else self._vel[1])
            geofence = fault is not None

        if self._estop and self.state != HOLD:
            self._goto(t, HOLD, "e-stop")
        elif self.state == STOP:
            pass  # the run is over and stopping (zero + stop_mode): a pose gap is no fault
        elif self.state in IN_CONTROL_STATES or (self.state in (STREAM_ZERO, WAIT_OFFBOARD)
                                                 and self.fcu_offboard):
            low = self._battery_low() if self.state in (FLY, PASSED) else None
            if fault is not None:
                self._goto(t, HOLD, fault)
            elif self.state == FLY and self._gate_jump:
                self._goto(t, HOLD, self._gate_jump)
            elif self.state in (FLY, PASSED) and not self.fcu_offboard:
                f = self._fcu
                self._goto(t, HOLD, "FCU left OFFBOARD or disarmed (armed=%s mode=%r connected=%s)"
                           % (f["armed"], f["mode"], f["connected"]))
            elif self.state in (FLY, PASSED) and self.mavros_fault(t):
                self._goto(t, HOLD, self.mavros_fault(t))
            elif low:
                self._goto(t, HOLD, low)
            elif self.state == FLY and t - self._target_since > p.max_fly_s:
                self._goto(t, HOLD, self.task.texts["timeout"]
                           % {"i": self.gate_index, "s": p.max_fly_s})
        elif self.state in PRE_FLIGHT_STATES and fault is not None and not geofence:
            if self.state != WAIT_POSE:
                self._goto(t, WAIT_POSE, fault)
        self._pose_fault = None

        command = ZERO
        decided = False
        if self.state == WAIT_POSE and (fault is None or geofence) and obs is not None:
            self._goto(t, STREAM_ZERO, "valid poses")
            self._stream_since = t
        if self.state == STREAM_ZERO and t - self._stream_since >= p.stream_zero_s:
            self._goto(t, WAIT_OFFBOARD, "zero setpoints streamed for %.2f s"
                       % (t - self._stream_since))
            self._edge = None  # only changes seen from now on hand over
        if self.state == WAIT_OFFBOARD:
            self._wait_offboard(t, obs, fault if geofence else None, requests)
        elif self.state == WAIT_POSE and self.fcu_offboard:
            # no setpoints yet, so not the node's OFFBOARD: no HOLD, no request (issue 19, 7)
            self._say(t, "OFFBOARD refused: %s (no setpoints before a valid pose); leave OFFBOARD "
                      "and switch back once the pose is valid" % (fault or "no valid pose"))
        else:
            self.blocker = None
        if self.state == FLY:
            obs = self._gate_progress(t, obs)
        if self.state == PASSED and t - self.state_since >= p.passed_hover_s:
            self._goto(t, STOP, "hovered %.2f s after the gate" % (t - self.state_since))
        if self.state == FLY and self._repeat_left <= 0:
            try:
                self._action = self._decide(obs)
                self._repeat_left = p.action_repeat
                decided = True
            except Exception as e:  # a failing controller must not stop the setpoint stream
                self._goto(t, HOLD, "controller error: %s: %s" % (type(e).__name__, e))
        if self.state == FLY:
            self._repeat_left -= 1
            command = frames.action_to_world_command(self._action, self.gate)
        if self.state in (STOP, HOLD):
            mode = p.stop_mode if self.state == STOP else p.hold_mode
            if self._final_mode_request(t, requests, mode):
                if self.state == STOP:
                    self._stop_requests += 1
                    if self._stop_requests > 1:
                        self._events.append("STOP: the FCU is still in OFFBOARD, %s requested "
                                            "again (request %d)" % (mode, self._stop_requests))
        if not _finite(command):  # never publish NaN
            command = ZERO
        self._moving = bool(np.any(command != 0.0))
        return StepOutput(command=np.array(command, dtype=np.float64), state=self.state,
                          observation=obs, requests=requests, events=list(self._events),
                          decided=decided, fault=fault, status=self.status,
                          publish=self.state != WAIT_POSE)

    # -- helpers -------------------------------------------------------------------------------
    def _gate_progress(self, t, obs):
        """FLY: the task's pass rule on this step (:attr:`FlightTask.passed_x_m`, else
        :func:`gate_sim.course.period_one` under its rules from the last step's position).
        Returns the observation to decide on (the next gate's after a pass)."""
        task, pr, world = self.task, self.progress, self._pose[1]
        index, n, name = pr.target, task.course.n_gates, task.course.name
        if task.passed_x_m is not None:  # the paper's gate (PAPER_PASSED_X_M): no crash outcomes
            passed = bool(obs[0] > task.passed_x_m)
            outcome = course_rules.FINISHED if passed and index + 1 >= n else reward.NONE
        else:
            s = np.zeros(spec.STATE_DIM)
            s[0:3] = frames.world_to_gate_position(world, task.origin)
            prev = s[0:3] if self._course_prev is None else self._course_prev
            self._course_prev = s[0:3].copy()
            _, outcome, passed = course_rules.period_one(
                task.course, float(prev[0]), float(prev[1]), float(prev[2]), s, index, task.rules)
            if passed:
                self._events.append("gates[%d] of %d passed at world %s; %s"
                                    % (index, n, np.round(world, 3).tolist(),
                                       "course finished" if outcome == course_rules.FINISHED
                                       else "target gates[%d]" % (index + 1)))
        pr.outcome = outcome
        if passed:
            pr.target, pr.gates_passed = index + 1, pr.gates_passed + 1
            self.gate = task.gate(pr.target)
            self._target_since = t
        if outcome == course_rules.FINISHED:
            self._goto(t, PASSED, task.texts["finished"] % {
                "x": obs[0], "limit": task.passed_x_m, "name": name, "n": pr.gates_passed})
        elif outcome != reward.NONE:
            self._goto(t, HOLD, "course %s: %s at world %s (target gates[%d])"
                       % (name, task.rules.outcome_names[outcome], np.round(world, 3).tolist(),
                          pr.target))
        elif passed:
            obs = self.observation(t)  # decide on the new target's frame this period
        return obs

    def _wait_offboard(self, t, obs, fence_fault, requests):
        """WAIT_OFFBOARD: hand over on an edge when every check passes; else say why not."""
        p = self.params
        refuse, warn = self.preflight_checks(t, obs)
        if fence_fault is not None:
            refuse.insert(0, fence_fault)
        for text in warn:
            if text not in self._warned:
                self._warned.add(text)
                self._events.append("warning (%s): %s" % ("sim" if p.sim else "vehicle", text))
        edge, self._edge = self._edge, None
        if edge is not None and self.fcu_offboard:
            if not refuse:
                self._goto(t, FLY, edge)
                self._target_since = t
                self._repeat_left = 0
                self.blocker = None
                return
            self._say(t, "takeover refused (%s): %s; leave OFFBOARD and switch back to retry"
                      % (edge, "; ".join(refuse)))
            self._refused = True
            return
        f = self._fcu
        if self.fcu_offboard:
            if not self._refused:
                self._say(t, "the FCU was armed and in OFFBOARD before the node was ready: "
                          "streaming zeros; leave OFFBOARD and switch back to take over")
            return
        self._refused = False
        if refuse:
            self._say(t, "not ready: " + "; ".join(refuse))
            return
        waiting = []
        if p.auto_arm and not f["armed"]:
            self._request(t, requests, "arm", True)
            waiting.append("arming requested")
        if p.auto_offboard and f["mode"] != OFFBOARD:
            airborne = self._landed is not None and self._landed[1] == LANDED_STATE_IN_AIR
            if self._pilot_left is not None:
                waiting.append("auto_offboard off: the pilot switched to %s after OFFBOARD"
                               % self._pilot_left)
            elif not f["armed"]:
                waiting.append("auto_offboard waits for arming")
            elif not (p.sim or airborne):
                waiting.append("auto_offboard waits for landed_state IN_AIR")
            else:
                self._request(t, requests, "mode", OFFBOARD)
                waiting.append("OFFBOARD requested")
        self._say(t, "ready: waiting for the pilot (OFFBOARD while armed)" if not waiting
                  else "; ".join(waiting), log=False)

    def _say(self, t, text, log=True):
        """Set the pre-flight blocker; log it when it changes (a change of numbers only: at most
        every 2 s)."""
        if text != self.blocker and log:
            kind = _NUMBER.sub("#", text)
            if kind != self._said[0] or t - self._said[1] >= 2.0:
                self._events.append("%s: %s" % (self.state, text))
                self._said = (kind, t)
        self.blocker = text

    def _battery_low(self):
        """Text when the battery is below the params, else None (also with no battery data)."""
        p, bat = self.params, self._battery
        if bat is None:
            return None
        _, volt, frac = bat
        if frac is not None and frac < p.min_battery_fraction:
            return "battery low: %.0f %% (minimum %.0f %%)" % (frac * 100.0,
                                                               p.min_battery_fraction * 100.0)
        if volt is not None and volt < p.min_battery_voltage_v:
            return "battery low: %.2f V (minimum %.2f V)" % (volt, p.min_battery_voltage_v)
        return None

    def _decide(self, obs):
        action = np.asarray(self.controller(obs), dtype=np.float64).reshape(4)
        if not _finite(action):
            raise RuntimeError("controller returned a non-finite action %s for %s" % (action, obs))
        return np.clip(action, -1.0, 1.0)

    def _fault(self, t):
        """Text of the current pose / velocity fault, or None."""
        p = self.params
        if self._pose_fault is not None:
            return self._pose_fault
        if self._pose is None:
            return "no pose yet"
        age = t - self._pose[0]
        if age > p.stale_pose_s:
            return "pose stale: none for %.3f s (limit %.3g s)" % (age, p.stale_pose_s)
        if p.velocity_source == "mavros":
            if self._vel is None:
                return "no velocity from mavros yet"
            age = t - self._vel[0]
            if age > p.stale_velocity_s:
                return "velocity stale: none for %.3f s (limit %.3g s)" % (age, p.stale_velocity_s)
        return None

    def _final_mode_request(self, t, requests, mode):
        """STOP / HOLD: request ``mode`` once when the state starts, if the last /mavros/state
        showed OFFBOARD; again (every request_interval_s) only when a /mavros/state received
        after the last request still shows OFFBOARD; never once one received in STOP / HOLD
        showed another mode (the pilot's or PX4's choice: issue 19, defect 4). Returns whether
        it requested."""
        if self._final_done or self._fcu["mode"] != OFFBOARD:
            self._final_done = True
            return False
        last = self._final_request
        if last is not None and (self._fcu_count <= last[1]
                                 or t - last[0] < self.params.request_interval_s):
            return False
        self._final_request = (t, self._fcu_count)
        requests.append(("mode", mode))
        return True

    def _request(self, t, requests, kind, value):
        last = self._last_request.get((kind, value))
        if last is None or t - last >= self.params.request_interval_s:
            self._last_request[(kind, value)] = t
            requests.append((kind, value))
            return True
        return False

    def _goto(self, t, state, reason):
        if state == self.state:
            return
        self._events.append("%s -> %s: %s" % (self.state, state, reason))
        self.state = state
        self.state_since = t
        self.reason = reason
        self._final_request, self._final_done = None, False  # STOP / HOLD: a new first request
        self._edge = None
        self.transitions.append((t, state, reason))
