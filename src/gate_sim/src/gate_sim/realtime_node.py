"""gate_sim in real time: an OptiTrack (VRPN) + PX4/mavros stand-in for the flight node.

``rosrun gate_sim gate_sim_node _mode:=realtime`` (``gate_sim.ros_node.main`` dispatches here).
The simulated drone is the core's point mass (:mod:`gate_sim.dynamics`: the same Tustin response,
noise, command latency and start draw as :class:`gate_sim.env.GateFlightEnv` for the same seed,
checked by ``tests/test_realtime_sim.py``), stepped at 1/Ts = 50 Hz of wall time, behind a PX4-like offboard state machine (:class:`gate_sim.px4_model.PX4Model`): it follows
the latest velocity setpoint only while armed and in OFFBOARD, and otherwise holds (zero velocity
command; disarmed, it does not move at all).

Unlike the episode env, a flight does not end on an outcome: the drone keeps flying (the flight
node decides what to do after the gate), except that it is clamped to the floor (it never sinks
below ``~floor_z``). The first outcome of Algorithm 1 after the drone is first under offboard
control (success, gate_crash, ground_crash, out_of_bounds) is published once on ``~outcome``.

Topics (``tcp_nodelay`` on the hot ones; world frame ENU, conversions in
:mod:`gate_sim.ros_conversions`):

* subscribes ``/mavros/setpoint_velocity/cmd_vel`` (``geometry_msgs/TwistStamped``, world ENU,
  ``angular.z`` = yaw rate);
* publishes ``/vrpn_client_node/<body>/pose`` (``PoseStamped``, ``~pose_rate`` = 100 Hz, the VRPN
  client's default; between two sim steps the position is extrapolated with the velocity),
  ``/mavros/local_position/pose`` (``PoseStamped``) and ``/mavros/local_position/velocity_local``
  (``TwistStamped``) at 50 Hz, ``/mavros/state`` (``mavros_msgs/State``, on every change and at
  ``~state_rate``), ``/mavros/extended_state`` (``mavros_msgs/ExtendedState``, landed state),
  ``~outcome`` (``gate_sim/EpisodeOutcome``, once) and ``~markers``
  (``visualization_msgs/MarkerArray``: the gate frame and its opening, the bounds, the drone);
* services ``/mavros/cmd/arming`` (``mavros_msgs/CommandBool``) and ``/mavros/set_mode``
  (``mavros_msgs/SetMode``, PX4 custom modes: "OFFBOARD", "AUTO.LOITER", "POSCTL", ...; like
  mavros, ``mode_sent`` says the mode name was understood, whether PX4 then accepts it shows on
  ``/mavros/state``).

Parameters: those of :func:`gate_sim.ros_node.read_params` (``body``, ``gate_x/y/z/yaw``,
``stochastic``, ``seed``, ``sim_config``, ``frame_id``; ``publish_clock`` is ignored: real time
needs no ``/clock``), and

* ``~start``: ``[x, y, z, yaw]`` start pose in the world (m, rad), at rest; default (empty): a
  seeded draw (``~seed``) from the core's start region in front of the gate, mapped through the
  gate frame;
* ``~pose_rate`` (100 Hz, an integer multiple of 50 Hz), ``~state_rate`` (2 Hz),
  ``~marker_rate`` (10 Hz);
* ``~floor_z``: world height of the floor (default: the gate frame's ground,
  ``gate_z + bounds z min`` = ``gate_z - 1.5``);
* ``~offboard_loss_timeout``: PX4's ``COM_OF_LOSS_T`` (1.0 s).
"""
from __future__ import annotations

import collections
import math
import threading
import time

import numpy as np

from . import frames, noise, spec
from .dynamics import advance
from .episode import episode_init, position_noise, velocity_noise
from .px4_model import PX4Model
from .reward import NONE, OUTCOMES, reward_outcome

CMD_TOPIC = "/mavros/setpoint_velocity/cmd_vel"
LOCAL_POSE_TOPIC = "/mavros/local_position/pose"
VELOCITY_TOPIC = "/mavros/local_position/velocity_local"
STATE_TOPIC = "/mavros/state"
EXTENDED_STATE_TOPIC = "/mavros/extended_state"
ARMING_SERVICE = "/mavros/cmd/arming"
SET_MODE_SERVICE = "/mavros/set_mode"
#: mavros's local frame id.
MAVROS_FRAME = "map"

#: MAV_RESULT codes for the CommandBool response.
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
#: MAV_STATE values for State.system_status.
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4


def start_state(config, gate, seed=None, start=None):
    """``(gate-frame state (8,), episode key)`` of the flight's start.

    :param start: ``[x, y, z, yaw]`` in the world (m, rad), at rest; None: a draw from
        ``config.start_region`` (gate frame) with the episode key drawn from ``seed``.
    """
    rng = np.random.default_rng(None if seed is None or seed < 0 else int(seed))
    key = noise.key_from_generator(rng)
    if start is None or len(start) == 0:
        s = episode_init(config, np.array([key], dtype=np.uint64))[0]
        return s[0].copy(), key
    w = np.asarray(start, dtype=np.float64)
    if w.shape != (4,) or not np.all(np.isfinite(w)):
        raise ValueError("~start must be 4 finite numbers [x, y, z, yaw] (world, m and rad), "
                         "got %r" % (list(start),))
    state = frames.world_to_gate_state(w[0:3], w[3], np.zeros(3), 0.0, gate)
    return state, key


class RealtimeSim(object):
    """The simulated drone behind :class:`PX4Model`; no ROS (``step(t)`` once per Ts).

    :param config: :class:`gate_sim.config.SimConfig`.
    :param gate: :class:`gate_sim.frames.GatePose`.
    :param state: gate-frame start state (8,).
    :param key: 64-bit episode key (tau draw and noise of the stochastic model).
    :param floor_z: world floor height (m); default the gate frame's ground.
    :param px4: a :class:`PX4Model` (default: a fresh one).
    """

    def __init__(self, config, gate, state, key, floor_z=None, px4=None):
        self.config = config
        self.gate = gate
        self.px4 = px4 if px4 is not None else PX4Model()
        self.key = np.array([key], dtype=np.uint64)
        init = episode_init(config, self.key, np.asarray(state, dtype=np.float64)[None])
        s, a, b, tau = init[:4]
        self.state = s[0].copy()
        self.a, self.b, self.tau = a[0], b[0], tau[0]
        #: command latency in periods (SimConfig.latency_steps_min/max), as in GateFlightEnv
        self.latency = int(init[4][0]) if len(init) > 4 else 0
        self.prev_cmd = self.state[4:8].copy()  # steady state at the start (at rest: zero)
        self._pending = collections.deque([self.prev_cmd.copy() for _ in range(self.latency)])
        self.floor_gate_z = (float(config.bounds[2, 0]) if floor_z is None
                             else float(floor_z) - gate.z)
        self.steps = 0  # sim steps with the vehicle armed (noise counter)
        self.control_steps = 0  # steps under offboard control since the first one
        self.episode_return = 0.0
        self.outcome = None  # name of the first outcome under control, once known
        self._bounds = config.bounds.tolist()
        self.clamp_to_floor()

    def clamp_to_floor(self):
        if self.state[2] < self.floor_gate_z:
            self.state[2] = self.floor_gate_z
            self.state[6] = max(self.state[6], 0.0)
            return True
        return False

    @property
    def on_floor(self):
        return self.state[2] <= self.floor_gate_z + 1e-3

    def step(self, t):
        """Advance one Ts at time ``t``; returns the outcome name when it is first determined."""
        px4 = self.px4
        in_control = px4.in_control(t)
        if not px4.armed:
            self.state[4:8] = 0.0  # disarmed: motors off, nothing moves
            self.prev_cmd[:] = 0.0
            for c in self._pending:
                c[:] = 0.0
            return None
        cmd_world = np.asarray(px4.command(t), dtype=np.float64)
        cmd = spec.clamp_command(frames.world_command_to_gate(cmd_world, self.gate))
        cfg = self.config
        self.steps += 1
        k = self.steps
        vn = None
        if cfg.stochastic:
            vn = velocity_noise(cfg, self.key, np.array([k], dtype=np.uint64))[0]
        if self.latency:
            self._pending.append(cmd)
            cmd = self._pending.popleft()
        advance(self.state[0:4], self.state[4:8], cmd, self.prev_cmd, self.a, self.b, cfg.ts_s,
                vn)
        if cfg.stochastic and k % cfg.pos_noise_period_steps == 0:
            self.state[0:3] += position_noise(cfg, self.key, np.array([k], dtype=np.uint64))[0]
        x, y, z, yaw, vx = self.state[:5].tolist()
        self.clamp_to_floor()
        if not (in_control or self.control_steps):
            return None
        self.control_steps += 1
        reward, code = reward_outcome(x, y, z, yaw, vx, self._bounds)
        if self.outcome is None:
            self.episode_return += reward
            if code != NONE:
                self.outcome = OUTCOMES[code]
                return self.outcome
        return None

    def world(self, dt=0.0):
        """``(position (3,), yaw, velocity (3,), yaw_rate)`` in the world, extrapolated by ``dt``."""
        s = self.state.copy()
        s[0:4] += s[4:8] * dt
        s[2] = max(s[2], self.floor_gate_z)
        return frames.gate_to_world_state(s, self.gate)


# -- ROS ------------------------------------------------------------------------------------------


def _markers(gate, bounds, frame_id, drone=None):
    """MarkerArray: gate frame (4 bars around the opening), the bounds box, the drone."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    arr = MarkerArray()
    q = frames.yaw_to_quaternion(gate.yaw)

    def marker(ns, mid, mtype, pos_gate, size, rgba, yaw_q=q):
        m = Marker()
        m.header.frame_id = frame_id
        m.ns, m.id, m.type, m.action = ns, mid, mtype, Marker.ADD
        p = frames.gate_to_world_position(np.asarray(pos_gate, dtype=np.float64), gate)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in p)
        (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
         m.pose.orientation.w) = yaw_q
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in size)
        m.color.r, m.color.g, m.color.b, m.color.a = rgba
        return m

    depth, width, height = (float(v) for v in spec.GATE_BOX_M)
    wall = float(spec.GATE_WALL_M)
    orange = (1.0, 0.5, 0.0, 0.9)
    bars = [  # (centre y, centre z, size y, size z) in the gate frame
        (0.0, (height - wall) / 2, width, wall),
        (0.0, -(height - wall) / 2, width, wall),
        ((width - wall) / 2, 0.0, wall, height - 2 * wall),
        (-(width - wall) / 2, 0.0, wall, height - 2 * wall),
    ]
    for i, (cy, cz, sy, sz) in enumerate(bars):
        arr.markers.append(marker("gate", i, Marker.CUBE, (0.0, cy, cz), (depth, sy, sz), orange))
    # bounds: wireframe (LINE_LIST, points in the marker frame = gate frame at the gate pose)
    b = np.asarray(bounds, dtype=np.float64)
    m = marker("bounds", 0, Marker.LINE_LIST, (0.0, 0.0, 0.0), (0.02, 0.0, 0.0),
               (0.3, 0.6, 1.0, 0.6))
    corners = [(x, y, z) for x in b[0] for y in b[1] for z in b[2]]
    for i in range(8):
        for j in range(i + 1, 8):
            if sum(corners[i][k] != corners[j][k] for k in range(3)) == 1:
                for c in (corners[i], corners[j]):
                    m.points.append(Point(*(float(v) for v in c)))
    arr.markers.append(m)
    if drone is not None:
        pos, yaw = drone
        gp = frames.world_to_gate_position(pos, gate)
        arr.markers.append(marker("drone", 0, Marker.CUBE, gp, spec.DRONE_BOX_M,
                                  (0.1, 0.9, 0.2, 0.9), frames.yaw_to_quaternion(yaw)))
        arrow = marker("drone", 1, Marker.ARROW, gp, (0.5, 0.06, 0.06), (0.9, 0.1, 0.1, 1.0),
                       frames.yaw_to_quaternion(yaw))
        arr.markers.append(arrow)
    return arr


class RealtimeNode(object):
    """ROS wiring of :class:`RealtimeSim` (create after ``rospy.init_node``)."""

    def __init__(self, params, start=None, pose_rate=100.0, state_rate=2.0, marker_rate=10.0,
                 floor_z=None, offboard_loss_timeout=1.0):
        self.params = params
        self.gate = params.gate
        self.config = params.config
        self.ts = float(self.config.ts_s)
        ratio = pose_rate * self.ts
        if pose_rate <= 0 or abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError("~pose_rate must be a positive multiple of %.6g Hz, got %r"
                             % (1.0 / self.ts, pose_rate))
        self.sub_steps = int(round(ratio))  # pose ticks per sim step
        self.pose_period = self.ts / self.sub_steps
        self.state_every = max(1, int(round(1.0 / (state_rate * self.pose_period))))
        self.marker_every = max(1, int(round(1.0 / (marker_rate * self.pose_period))))
        state, key = start_state(self.config, self.gate, params.seed, start)
        self.px4 = PX4Model(offboard_loss_timeout_s=offboard_loss_timeout)
        self.sim = RealtimeSim(self.config, self.gate, state, key, floor_z, self.px4)
        self._lock = threading.Lock()
        self._tick = 0
        self._last_step_t = None
        self._last_state = None

    def start(self):
        import warnings

        import rospy
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from mavros_msgs.msg import ExtendedState, State
        from mavros_msgs.srv import CommandBool, CommandBoolResponse, SetMode, SetModeResponse
        from visualization_msgs.msg import MarkerArray

        from .msg import EpisodeOutcome
        from .ros_node import pose_topic

        self._rospy = rospy
        self._State, self._ExtendedState = State, ExtendedState
        self._CommandBoolResponse, self._SetModeResponse = CommandBoolResponse, SetModeResponse
        self._EpisodeOutcome = EpisodeOutcome
        self._pose_msg, self._local_msg, self._vel_msg = PoseStamped(), PoseStamped(), TwistStamped()
        fid = self.params.frame_id
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)  # queue_size=None (synchronous)
            self._pose_pub = rospy.Publisher(pose_topic(self.params.body), PoseStamped,
                                             queue_size=None, tcp_nodelay=True)
            self._local_pub = rospy.Publisher(LOCAL_POSE_TOPIC, PoseStamped, queue_size=None,
                                              tcp_nodelay=True)
            self._vel_pub = rospy.Publisher(VELOCITY_TOPIC, TwistStamped, queue_size=None,
                                            tcp_nodelay=True)
        self._state_pub = rospy.Publisher(STATE_TOPIC, State, queue_size=10, tcp_nodelay=True,
                                          latch=True)
        self._ext_pub = rospy.Publisher(EXTENDED_STATE_TOPIC, ExtendedState, queue_size=10,
                                        latch=True)
        self._outcome_pub = rospy.Publisher("~outcome", EpisodeOutcome, queue_size=10,
                                            latch=True)
        self._marker_pub = rospy.Publisher("~markers", MarkerArray, queue_size=1, latch=True)
        self._arming_srv = rospy.Service(ARMING_SERVICE, CommandBool, self._on_arming)
        self._mode_srv = rospy.Service(SET_MODE_SERVICE, SetMode, self._on_set_mode)
        self._sub = rospy.Subscriber(CMD_TOPIC, TwistStamped, self._on_cmd, queue_size=10,
                                     tcp_nodelay=True)
        self._publish_state(time.monotonic())
        self._timer = rospy.Timer(rospy.Duration(self.pose_period), self._on_timer)
        pos, yaw, _, _ = self.sim.world()
        rospy.loginfo(
            "gate_sim realtime: body %s, gate at (%.3f, %.3f, %.3f) m yaw %.3f rad, start "
            "(%.3f, %.3f, %.3f) m yaw %.3f rad (gate frame %s), floor z %.3f m, %s, pose %.0f Hz, "
            "sim %.0f Hz; frame %s", self.params.body, self.gate.x, self.gate.y, self.gate.z,
            self.gate.yaw, pos[0], pos[1], pos[2], yaw, np.round(self.sim.state[:4], 3).tolist(),
            self.sim.floor_gate_z + self.gate.z,
            "stochastic" if self.config.stochastic else "deterministic",
            1.0 / self.pose_period, 1.0 / self.ts, fid)
        return self

    def shutdown(self):
        self._timer.shutdown()

    # -- callbacks ---------------------------------------------------------------------------------
    def _on_cmd(self, msg):
        from .ros_conversions import twist_to_command

        cmd = twist_to_command(msg)
        with self._lock:
            if not self.px4.setpoint(cmd, time.monotonic()):
                self._rospy.logwarn_throttle(2.0, "gate_sim realtime: non-finite setpoint %s "
                                             "dropped" % cmd.tolist())

    def _on_arming(self, req):
        t = time.monotonic()
        with self._lock:
            ok = self.px4.arm(bool(req.value), t)
            self._drain_events()
        self._publish_state(t)
        return self._CommandBoolResponse(
            success=ok, result=MAV_RESULT_ACCEPTED if ok else MAV_RESULT_TEMPORARILY_REJECTED)

    def _on_set_mode(self, req):
        from .px4_model import KNOWN_MODES

        t = time.monotonic()
        mode = str(req.custom_mode).strip().upper()
        if not mode:
            self._rospy.logwarn("gate_sim realtime: set_mode with base_mode %d only is not "
                                "supported; give custom_mode (PX4 name)", req.base_mode)
            return self._SetModeResponse(mode_sent=False)
        with self._lock:
            self.px4.set_mode(mode, t)
            self._drain_events()
        self._publish_state(t)
        return self._SetModeResponse(mode_sent=mode in KNOWN_MODES)

    def _on_timer(self, event):
        rospy = self._rospy
        t = time.monotonic()
        outcome = None
        with self._lock:
            self._tick += 1
            if self._tick % self.sub_steps == 0:
                outcome = self.sim.step(t)
                self._last_step_t = t
                self._drain_events()
                step = True
            else:
                step = False
            dt = 0.0 if self._last_step_t is None else min(t - self._last_step_t, self.ts)
            pos, yaw, vel, rate = self.sim.world(dt if self.px4.armed else 0.0)
            sim_state = self.sim.state.copy()
            on_floor = self.sim.on_floor
        stamp = rospy.Time.now()
        from .ros_conversions import make_pose_stamped, make_twist_stamped

        fid = self.params.frame_id
        make_pose_stamped(pos, yaw, stamp, fid, self._pose_msg)
        self._pose_pub.publish(self._pose_msg)
        if step:
            make_pose_stamped(pos, yaw, stamp, MAVROS_FRAME, self._local_msg)
            self._local_pub.publish(self._local_msg)
            make_twist_stamped(vel, rate, stamp, MAVROS_FRAME, self._vel_msg)
            self._vel_pub.publish(self._vel_msg)
        if outcome is not None:
            m = self._EpisodeOutcome()
            m.header.stamp, m.header.frame_id = stamp, fid
            m.outcome, m.steps = outcome, self.sim.control_steps
            m.episode_return, m.final_state = self.sim.episode_return, sim_state.tolist()
            self._outcome_pub.publish(m)
            rospy.loginfo("gate_sim realtime: outcome %s after %d steps under control "
                          "(return %.2f), gate-frame state %s; the drone keeps flying", outcome,
                          m.steps, m.episode_return, np.round(sim_state, 3).tolist())
        if self._tick % self.state_every == 0:
            self._publish_state(t, on_floor)
        if self._tick % self.marker_every == 0:
            self._marker_pub.publish(_markers(self.gate, self.config.bounds, fid, (pos, yaw)))

    # -- helpers ---------------------------------------------------------------------------------
    def _drain_events(self):
        for _, text in self.px4.events:
            self._rospy.loginfo("gate_sim realtime (PX4): %s", text)
        del self.px4.events[:]

    def _publish_state(self, t, on_floor=None):
        with self._lock:
            self.px4.update(t)
            self._drain_events()
            px4 = self.px4
            key = (px4.armed, px4.mode)
            s = self._State(connected=px4.connected, armed=px4.armed, guided=px4.guided,
                            manual_input=px4.manual_input, mode=px4.mode,
                            system_status=MAV_STATE_ACTIVE if px4.armed else MAV_STATE_STANDBY)
            if on_floor is None:
                on_floor = self.sim.on_floor
        s.header.stamp = self._rospy.Time.now()
        self._state_pub.publish(s)
        self._last_state = key
        e = self._ExtendedState()
        e.header.stamp = s.header.stamp
        e.vtol_state = self._ExtendedState.VTOL_STATE_MC
        e.landed_state = (self._ExtendedState.LANDED_STATE_ON_GROUND if on_floor or not key[0]
                          else self._ExtendedState.LANDED_STATE_IN_AIR)
        self._ext_pub.publish(e)

    def check_state_change(self, t):
        """Publish ``/mavros/state`` at once when arming or mode changed (e.g. the failsafe)."""
        with self._lock:
            self.px4.update(t)
            key = (self.px4.armed, self.px4.mode)
        if key != self._last_state:
            self._publish_state(t)


def _param_float(rospy, name, default, positive=True):
    v = rospy.get_param("~" + name, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)) \
            or (positive and float(v) <= 0):
        raise ValueError("~%s must be a %snumber, got %r" % (name, "positive " if positive else "",
                                                             v))
    return float(v)


def main(argv=None):
    """Entry point of ``gate_sim_node`` with ``~mode: realtime``; returns the exit status."""
    import sys

    import rospy

    from .ros_node import EXIT_BAD_PARAM, NODE_NAME, ParamError, read_params

    rospy.init_node(NODE_NAME, argv=sys.argv if argv is None else argv)
    try:
        params = read_params()
        start = rospy.get_param("~start", [])
        if isinstance(start, str):
            start = [float(v) for v in start.replace(",", " ").split()] if start.strip() else []
        floor_z = rospy.get_param("~floor_z", None)
        if floor_z in ("", None):
            floor_z = None
        else:
            floor_z = _param_float(rospy, "floor_z", 0.0, positive=False)
        node = RealtimeNode(
            params, start=start or None,
            pose_rate=_param_float(rospy, "pose_rate", 100.0),
            state_rate=_param_float(rospy, "state_rate", 2.0),
            marker_rate=_param_float(rospy, "marker_rate", 10.0),
            floor_z=floor_z,
            offboard_loss_timeout=_param_float(rospy, "offboard_loss_timeout", 1.0))
    except (ParamError, ValueError) as e:
        rospy.logfatal("gate_sim realtime: %s", e)
        return EXIT_BAD_PARAM
    node.start()
    # /mavros/state changes that happen inside the model (offboard-loss failsafe) go out at once
    rate = rospy.Rate(50.0)
    while not rospy.is_shutdown():
        node.check_state_change(time.monotonic())
        try:
            rate.sleep()
        except rospy.ROSInterruptException:
            break
    node.shutdown()
    return 0
