"""The flight node's logic without ROS: state machine, safety checks and command computation.

Pure numpy + :mod:`gate_sim` core (Python 3.8-compatible). Every input carries its time ``t``
(seconds on one monotonic clock, the node passes ``time.monotonic()``), so the whole behaviour is
unit-testable; :mod:`gate_policy.policy_node` only moves ROS messages in and out.

States (``FlightCore.state``)::

    WAIT_POSE     no valid, fresh pose yet: zero setpoints
    STREAM_ZERO   valid poses: zero setpoints for stream_zero_s (PX4 needs a live stream
                  before it accepts OFFBOARD)
    WAIT_OFFBOARD zero setpoints; requests OFFBOARD / arming (auto_offboard / auto_arm) or waits
                  for the pilot to switch; FLY once the FCU reports armed and OFFBOARD
    FLY           the controller's commands (only while the FCU says armed + OFFBOARD)
    PASSED        the gate is passed (gate-frame x > spec.GATE_PASSED_X_M): zero setpoints
                  (hover) for passed_hover_s, then STOP
    STOP          end of the run: zero setpoints, requests stop_mode (AUTO.LOITER) while OFFBOARD
    HOLD          a safety stop: zero setpoints, requests hold_mode (AUTO.LOITER) while OFFBOARD

STOP and HOLD are final (restart the node to fly again). HOLD is entered on: an e-stop; a stale
pose (none for more than stale_pose_s), a pose with NaN / inf or one that jumps more than
max_pose_jump_m from the previous one, a stale velocity (velocity_source "mavros"), leaving the
geofence, a controller error (exception or non-finite action), or the FCU leaving OFFBOARD /
disarming (pilot override: then no mode is requested),
whenever the node is in control (FLY, PASSED) or the FCU is armed and in OFFBOARD. STOP stays STOP
(only an e-stop turns it into HOLD): it already commands zero and requests stop_mode. Before
that (pre-flight), pose faults only send the node back to WAIT_POSE, and a drone outside the
geofence is not handed to the controller (no OFFBOARD request, no FLY).

Commands are world ENU ``[vx, vy, vz, yaw_rate]`` (m/s, rad/s): the controller's normalised
gate-frame action, :func:`gate_sim.spec.scale_action`, :func:`gate_sim.spec.clamp_command`, then
rotated into the world by the gate yaw.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from gate_sim import frames, spec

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


def _box(value, name):
    b = np.asarray(value, dtype=np.float64)
    if b.shape != (3, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 0] >= b[:, 1]):
        raise ValueError("%s must be 3 finite [min, max] rows (x, y, z), got %r" % (name, value))
    return b


@dataclass
class FlightParams:
    """Parameters of :class:`FlightCore`; every one has a safe default (SI units)."""

    #: zero setpoints streamed (with valid poses) before any OFFBOARD / arming request, s (>= 1)
    stream_zero_s: float = 1.5
    #: request OFFBOARD from the FCU once the zero stream is done (else the pilot switches)
    auto_offboard: bool = False
    #: request arming once the zero stream is done (sim; on the vehicle the pilot arms)
    auto_arm: bool = False
    #: minimum time between two requests of the same kind, s
    request_interval_s: float = 1.0
    #: a pose older than this is stale, s
    stale_pose_s: float = 0.2
    #: consecutive poses further apart than this are a jump (tracking glitch), m
    max_pose_jump_m: float = 0.5
    #: "mavros" (/mavros/local_position/velocity_local) or "pose_diff" (filtered difference)
    velocity_source: str = "mavros"
    #: a mavros velocity older than this is stale (velocity_source "mavros"), s
    stale_velocity_s: float = 0.5
    #: time constant of the pose-difference low-pass filter, s (0 = unfiltered)
    pose_diff_tau_s: float = 0.05
    #: geofence in the gate frame, rows x, y, z, columns min, max (m); default the sim bounds
    geofence_gate: Tuple[Tuple[float, float], ...] = tuple(
        tuple(r) for r in spec.BOUNDS_M.tolist())
    #: optional extra geofence in the world ENU frame (same layout; None = none)
    geofence_world: Optional[Tuple[Tuple[float, float], ...]] = None
    #: hover (zero setpoints) after the gate is passed, then STOP, s
    passed_hover_s: float = 2.0
    #: mode requested on a safety HOLD and at STOP (PX4 custom mode)
    hold_mode: str = "AUTO.LOITER"
    stop_mode: str = "AUTO.LOITER"
    #: setpoint periods each actor decision is held (actor.json training_config.action_repeat)
    action_repeat: int = 1

    def __post_init__(self):
        for name in ("stream_zero_s", "request_interval_s", "stale_pose_s", "max_pose_jump_m",
                     "stale_velocity_s", "passed_hover_s"):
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


class FlightCore(object):
    """The flight state machine.

    :param controller: callable, gate-frame observation (8,) -> normalised action (4,) in [-1, 1]
        (:class:`gate_policy.tflite_policy.TFLitePolicy` or :class:`gate_policy.pd.PDController`).
    :param gate: :class:`gate_sim.frames.GatePose` in the world.
    :param params: :class:`FlightParams`.
    """

    def __init__(self, controller, gate, params=None):
        self.controller = controller
        self.gate = gate
        self.params = params if params is not None else FlightParams()
        p = self.params
        self._fence_gate = np.asarray(p.geofence_gate, dtype=np.float64)
        self._fence_world = (None if p.geofence_world is None
                             else np.asarray(p.geofence_world, dtype=np.float64))
        self._pose_diff = PoseDiffVelocity(p.pose_diff_tau_s)
        self.state = WAIT_POSE
        self.reason = ""  # why the last HOLD / WAIT_POSE happened
        self.state_since = None
        self.transitions = []  # (t, state, reason)
        # inputs
        self._pose = None  # (t, position (3,), yaw)
        self._pose_fault = None  # text of a pose fault not yet handled
        self._vel = None  # (t, velocity (3,), yaw_rate)
        self._fcu = {"connected": False, "armed": False, "mode": ""}
        self._estop = False
        # control
        self._stream_since = None
        self._last_request = {}
        self._action = np.zeros(4)
        self._repeat_left = 0
        self._events = []

    # -- inputs --------------------------------------------------------------------------------
    def on_pose(self, t, position, yaw):
        """A mocap pose (world ENU position in m, yaw in rad) arrived at ``t``."""
        p = np.asarray(position, dtype=np.float64).reshape(3)
        if not _finite(p, yaw):
            self._pose_fault = "pose has NaN/inf: %s yaw %r" % (p.tolist(), yaw)
            return
        if self._pose is not None:
            jump = float(np.linalg.norm(p - self._pose[1]))
            if jump > self.params.max_pose_jump_m:
                self._pose_fault = ("pose jumped %.3f m between consecutive poses (limit %.3g m)"
                                    % (jump, self.params.max_pose_jump_m))
                self._pose = (float(t), p, float(yaw))  # the next one compares with this one
                self._pose_diff.reset()
                return
        self._pose = (float(t), p, float(yaw))
        if self.params.velocity_source == "pose_diff":
            v = self._pose_diff.update(t, p, yaw)
            if v is not None:
                self._vel = (float(t), v[0], v[1])

    def on_velocity(self, t, velocity, yaw_rate):
        """A world ENU velocity (m/s) and yaw rate (rad/s) from mavros arrived at ``t``."""
        if self.params.velocity_source != "mavros":
            return
        v = np.asarray(velocity, dtype=np.float64).reshape(3)
        if _finite(v, yaw_rate):
            self._vel = (float(t), v, float(yaw_rate))

    def on_fcu_state(self, t, connected, armed, mode):
        """``/mavros/state``: connection, arming and the PX4 custom mode string."""
        self._fcu = {"connected": bool(connected), "armed": bool(armed), "mode": str(mode)}

    def on_estop(self, t):
        """E-stop: HOLD now (latched)."""
        self._estop = True

    # -- queries -------------------------------------------------------------------------------
    @property
    def fcu_offboard(self):
        f = self._fcu
        return f["connected"] and f["armed"] and f["mode"] == OFFBOARD

    def observation(self, t=None):
        """Gate-frame observation from the latest pose and velocity (zero velocity if none)."""
        if self._pose is None:
            return None
        _, pos, yaw = self._pose
        if self._vel is None:
            vel, rate = np.zeros(3), 0.0
        else:
            vel, rate = self._vel[1], self._vel[2]
        return frames.world_to_gate_state(pos, yaw, vel, rate, self.gate)

    def inside_geofence(self, obs, position):
        b = self._fence_gate
        x = obs[0:3]
        if np.any(x < b[:, 0]) or np.any(x > b[:, 1]):
            return False
        w = self._fence_world
        if w is not None and (np.any(position < w[:, 0]) or np.any(position > w[:, 1])):
            return False
        return True

    # -- the step ------------------------------------------------------------------------------
    def step(self, t):
        """One setpoint period at time ``t``: returns a :class:`StepOutput`."""
        t = float(t)
        p = self.params
        self._events = []
        requests = []
        if self.state_since is None:
            self.state_since = t

        fault = self._fault(t)
        obs = self.observation(t)
        if obs is not None and not _finite(obs):
            obs = None
        if fault is None and obs is not None and not self.inside_geofence(obs, self._pose[1]):
            fault = "outside the geofence: gate-frame position %s" % np.round(obs[0:3], 3).tolist()
            geofence = True
        else:
            geofence = False

        if self._estop and self.state != HOLD:
            self._goto(t, HOLD, "e-stop")
        elif self.state == STOP:
            pass  # the run is over and already stopping (zero + stop_mode): a later pose gap is no fault
        elif self.state in IN_CONTROL_STATES or (self.state in PRE_FLIGHT_STATES
                                                 and self.fcu_offboard):
            if fault is not None:
                self._goto(t, HOLD, fault)
            elif self.state in (FLY, PASSED) and not self.fcu_offboard:
                f = self._fcu
                self._goto(t, HOLD, "FCU left OFFBOARD or disarmed (armed=%s mode=%r connected=%s)"
                           % (f["armed"], f["mode"], f["connected"]))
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
        if self.state == WAIT_OFFBOARD and not geofence:
            if self.fcu_offboard:
                self._goto(t, FLY, "FCU armed and OFFBOARD")
                self._repeat_left = 0
            else:
                f = self._fcu
                if p.auto_offboard and f["mode"] != OFFBOARD:
                    self._request(t, requests, "mode", OFFBOARD)
                if p.auto_arm and not f["armed"]:
                    self._request(t, requests, "arm", True)
        if self.state == FLY and obs[0] > spec.GATE_PASSED_X_M:
            self._goto(t, PASSED, "gate passed: gate-frame x %.3f m > %.3f m"
                       % (obs[0], spec.GATE_PASSED_X_M))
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
            gate_cmd = spec.clamp_command(spec.scale_action(self._action))
            command = frames.gate_command_to_world(gate_cmd, self.gate)
        if self.state in (STOP, HOLD):
            mode = p.stop_mode if self.state == STOP else p.hold_mode
            if self._fcu["mode"] == OFFBOARD:
                self._request(t, requests, "mode", mode)
        if not _finite(command):  # never publish NaN
            command = ZERO
        return StepOutput(command=np.array(command, dtype=np.float64), state=self.state,
                          observation=obs, requests=requests, events=list(self._events),
                          decided=decided, fault=fault)

    # -- helpers -------------------------------------------------------------------------------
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

    def _request(self, t, requests, kind, value):
        last = self._last_request.get((kind, value))
        if last is None or t - last >= self.params.request_interval_s:
            self._last_request[(kind, value)] = t
            requests.append((kind, value))

    def _goto(self, t, state, reason):
        if state == self.state:
            return
        self._events.append("%s -> %s: %s" % (self.state, state, reason))
        self.state = state
        self.state_since = t
        self.reason = reason
        self.transitions.append((t, state, reason))


def action_repeat_from_metadata(metadata, default=1):
    """``training_config.action_repeat`` of an actor.json dict (default 1); validated."""
    cfg = (metadata or {}).get("training_config") or {}
    value = cfg.get("action_repeat", default) if isinstance(cfg, dict) else default
    try:
        n = int(value)
    except (TypeError, ValueError):
        raise ValueError("actor.json training_config.action_repeat %r is not an integer" % (value,))
    if n != value or n < 1:
        raise ValueError("actor.json training_config.action_repeat must be an integer >= 1, "
                         "got %r" % (value,))
    return n
