"""The gate_sim node in realtime mode: an OptiTrack (VRPN) + PX4/mavros stand-in for the flight
node, :class:`gate_sim.ros.realtime_sim.RealtimeSim` stepped at 1/Ts of wall time.

Publishes the mocap pose (``~pose_rate``), mavros' local pose, velocity, state, extended state and
battery, ``~outcome`` (once) and ``~markers`` (RViz); serves mavros' arming and set_mode. Fault
injection: a draining battery, PX4's local frame rotated / shifted against the mocap frame. Ctrl-C
closes the timer before rospy closes the topics (no publish to a closed topic). Names:
:mod:`gate_sim.ros.interface`; parameters: :mod:`gate_sim.ros.sim_params`; docs/flight.md.

``~course`` (a shipped name, a course file or ``random:N`` drawn from ``~seed``): the drone starts
at the course's start (``~start`` overrides), passes and crashes are the course's rules on all
gates, ``~outcome`` says ``finished`` after the last gate and carries the target gate and the
gates passed, ``~markers`` show every gate (the target highlighted) and the flight volume
(docs/course.md "ROS").
"""
from __future__ import annotations

import sys
import threading
import time

import numpy as np

from ..core.spec import wrap_angle
from ..core.survey import GateCamera, GateOffsets
from .interface import (
    ARMING_SERVICE,
    BATTERY_TOPIC,
    CMD_TOPIC,
    EXIT_BAD_PARAM,
    EXTENDED_STATE_TOPIC,
    LOCAL_POSE_TOPIC,
    MAVROS_FRAME,
    SET_MODE_SERVICE,
    SIM_NODE_NAME,
    STATE_TOPIC,
    VELOCITY_TOPIC,
    WORLD_FRAME,
    ParamError,
    pose_topic,
    private_getter,
)
from .markers import course_marker_array, marker_array
from .publishers import publisher
from .px4_model import KNOWN_MODES, PX4Model
from .realtime_sim import LocalFrame, RealtimeSim, SimBattery, course_start_state, start_state
from .ros_conversions import (
    make_pose_array,
    make_pose_stamped,
    make_twist_stamped,
    twist_to_command,
)
from .sim_params import read_params, read_realtime_params

#: MAV_RESULT codes for the CommandBool response.
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
#: MAV_STATE values for State.system_status.
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4


def realtime_offsets(rt, config):
    """The gates off their survey of the realtime node (a :class:`GateOffsets` or None): its own
    ``~gate_offsets`` with ``~gate_offset_m`` / ``~gate_offset_yaw_rad`` / ``~gate_reveal_m``
    when on, else the ``~sim_config``'s (``SimConfig.gate_offsets``, as the envs and the lockstep
    node take them)."""
    if rt.gate_offsets:
        offsets = GateOffsets(rt.gate_offset_m, rt.gate_offset_yaw_rad, rt.gate_reveal_m)
        return offsets if offsets.active else None
    return config.gate_survey


class RealtimeNode(object):
    """ROS wiring of :class:`RealtimeSim` (create after ``rospy.init_node``)."""

    def __init__(self, params, start=None, pose_rate=100.0, state_rate=2.0, marker_rate=10.0,
                 floor_z=None, offboard_loss_timeout=1.0, battery=None, local_frame=None,
                 survey=None):
        """``survey``: the gates off their survey, ``(GateOffsets, gate_poses_rate_hz,
        gate_poses_noise_m, gate_poses_delay_s)`` (a course only), or None."""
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
        #: the course flown (None: the single gate ~gate_*); random:N is drawn from ~seed
        self.course = None
        fid = params.frame_id
        # the task (for the log, the state's frame, ~outcome's course name) and its markers
        if params.course_source is None:  # the single gate: starts in the gate frame
            state, key = start_state(self.config, self.gate, params.seed, start)
            self._task, self._frame, self._name = ("gate at (%.3f, %.3f, %.3f) m yaw %.3f rad" % (
                self.gate.x, self.gate.y, self.gate.z, self.gate.yaw), "gate frame", "")
            self._markers = lambda target, drone: marker_array(self.gate, self.config.bounds,
                                                               fid, drone)
        else:
            self.course = c = params.course_source.draw(
                np.random.default_rng(None if params.seed < 0 else params.seed))
            state, key = course_start_state(c, params.seed, start)
            self._task, self._frame, self._name = (
                "course %s (%s, %d gates)" % (c.name, c.source, c.n_gates), "world", c.name)
            self._markers = lambda target, drone: course_marker_array(c, target, fid, drone)
        #: the real gates and the camera that reports them (``~gate_poses``), when the gates
        #: stand off their survey (gate_sim.core.survey)
        self.real_course, self.camera, self.gate_poses_every = None, None, 0
        if survey is not None and survey[0] is not None:
            offsets, rate, noise_m, delay_s = survey
            if self.course is None:
                raise ValueError("~gate_offsets needs a ~course (the single gate's pose is the "
                                 "survey: give it as the gate_* args)")
            rng = np.random.default_rng([max(params.seed, 0), 20])  # not the course's stream
            self.real_course = offsets.draw(self.course, rng)
            self.camera = GateCamera(self.course, self.real_course, offsets.reveal_m, noise_m,
                                     delay_s, rng)
            self.gate_poses_every = max(1, int(round(1.0 / (rate * self.pose_period))))
        self.px4 = PX4Model(offboard_loss_timeout_s=offboard_loss_timeout)
        self.sim = RealtimeSim(self.config, self.gate, state, key, floor_z, self.px4,
                               course=self.course, real_course=self.real_course)
        self._lock = threading.Lock()
        self._tick = 0
        self._last_step_t = None
        self._last_state = None
        #: fault injection (default: a full battery that never drains, PX4's frame = mocap's)
        self.battery = battery if battery is not None else SimBattery()
        self.local_frame = local_frame if local_frame is not None else LocalFrame()
        # held while publishing; _close() takes it and sets _closed, so no publish follows
        self._pub_lock = threading.RLock()
        self._closed = False
        self._battery_pub = None

    def start(self):
        import rospy
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from mavros_msgs.msg import ExtendedState, State
        from mavros_msgs.srv import CommandBool, CommandBoolResponse, SetMode, SetModeResponse
        from visualization_msgs.msg import MarkerArray

        from ..msg import EpisodeOutcome

        self._rospy = rospy
        self._State, self._ExtendedState = State, ExtendedState
        self._CommandBoolResponse, self._SetModeResponse = CommandBoolResponse, SetModeResponse
        self._EpisodeOutcome = EpisodeOutcome
        self._pose_msg, self._local_msg = PoseStamped(), PoseStamped()
        self._vel_msg = TwistStamped()
        fid = self.params.frame_id
        # direct-first, else queued per subscriber: a stalled viewer cannot stop the pose stream
        # (issue 19; gate_sim.ros.publishers, tests/ros/flight_stall.test)
        self._pose_pub = publisher(pose_topic(self.params.body), PoseStamped, queue_size=10,
                                   tcp_nodelay=True)
        self._local_pub = publisher(LOCAL_POSE_TOPIC, PoseStamped, queue_size=10,
                                    tcp_nodelay=True)
        self._vel_pub = publisher(VELOCITY_TOPIC, TwistStamped, queue_size=10, tcp_nodelay=True)
        self._state_pub = rospy.Publisher(STATE_TOPIC, State, queue_size=10, tcp_nodelay=True,
                                          latch=True)
        self._ext_pub = rospy.Publisher(EXTENDED_STATE_TOPIC, ExtendedState, queue_size=10,
                                        latch=True)
        self._outcome_pub = rospy.Publisher("~outcome", EpisodeOutcome, queue_size=10,
                                            latch=True)
        self._marker_pub = rospy.Publisher("~markers", MarkerArray, queue_size=1, latch=True)
        if self.camera is not None:
            from geometry_msgs.msg import PoseArray

            self._PoseArray = PoseArray
            self._gate_poses_pub = rospy.Publisher("~gate_poses", PoseArray, queue_size=1)
        try:
            from sensor_msgs.msg import BatteryState
        except ImportError:
            rospy.logwarn("gate_sim realtime: sensor_msgs is not installed (apt install "
                          "python3-sensor-msgs): no %s", BATTERY_TOPIC)
        else:
            self._BatteryState = BatteryState
            self._battery_pub = rospy.Publisher(BATTERY_TOPIC, BatteryState, queue_size=1,
                                                latch=True)
        # client shutdown hooks run before rospy closes the topics
        rospy.on_shutdown(self._close)
        self._arming_srv = rospy.Service(ARMING_SERVICE, CommandBool, self._on_arming)
        self._mode_srv = rospy.Service(SET_MODE_SERVICE, SetMode, self._on_set_mode)
        self._sub = rospy.Subscriber(CMD_TOPIC, TwistStamped, self._on_cmd, queue_size=10,
                                     tcp_nodelay=True)
        self._publish_state(time.monotonic())
        self._publish_battery()
        self._timer = rospy.Timer(rospy.Duration(self.pose_period), self._on_timer)
        pos, yaw, _, _ = self.sim.world()
        rospy.loginfo(
            "gate_sim realtime: body %s, %s, start "
            "(%.3f, %.3f, %.3f) m yaw %.3f rad (%s %s), floor z %.3f m, %s, pose %.0f Hz, "
            "sim %.0f Hz; frame %s", self.params.body, self._task, pos[0], pos[1], pos[2], yaw,
            self._frame,
            np.round(self.sim.state[:4], 3).tolist(), self.sim.floor_gate_z + self.sim.gate.z,
            "stochastic" if self.config.stochastic else "deterministic",
            1.0 / self.pose_period, 1.0 / self.ts, fid)
        if getattr(self, "real_course", None) is not None:
            pairs = list(zip(self.course.gates, self.real_course.gates))
            rospy.loginfo("gate_sim realtime: the gates stand off their survey (the course "
                          "file's), by up to %.3f m on an axis and %.3f rad in yaw; the camera "
                          "stand-in publishes them as seen",
                          max(max(abs(a.x - b.x), abs(a.y - b.y), abs(a.z - b.z))
                              for a, b in pairs),
                          max(abs(float(wrap_angle(a.yaw - b.yaw))) for a, b in pairs))
        if self.battery.drain_per_s or self.battery.fraction < 1.0 or not self.local_frame.identity:
            rospy.logwarn("gate_sim realtime: fault injection: battery %.0f %% draining %.3g %%/s "
                          "armed; PX4 local frame rotated %.3f rad, offset %s m", 100.0
                          * self.battery.fraction, 100.0 * self.battery.drain_per_s,
                          self.local_frame.yaw, self.local_frame.offset.tolist())
        return self

    def shutdown(self):
        self._close()

    def _close(self):
        """Stop publishing (rospy.on_shutdown): waits for a running timer callback, then none
        publishes again."""
        with self._pub_lock:
            self._closed = True
            timer = getattr(self, "_timer", None)
            if timer is not None:
                timer.shutdown()

    # -- callbacks ---------------------------------------------------------------------------------
    def _on_cmd(self, msg):
        cmd = self.local_frame.command_to_world(twist_to_command(msg))  # PX4 flies local frame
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
        with self._pub_lock:
            if self._closed or self._rospy.core.is_shutdown_requested():
                return
            try:
                self._timer_tick()
            except self._rospy.ROSException:
                if not self._rospy.core.is_shutdown_requested():
                    raise  # shutting down: a topic closed under us is expected

    def _timer_tick(self):
        rospy = self._rospy
        t = time.monotonic()
        outcome = None
        with self._lock:
            self._tick += 1
            if self._tick % self.sub_steps == 0:
                outcome = self.sim.step(t)
                self.battery.update(self.ts, self.px4.armed)
                self._last_step_t = t
                self._drain_events()
                step = True
            else:
                step = False
            dt = 0.0 if self._last_step_t is None else min(t - self._last_step_t, self.ts)
            pos, yaw, vel, rate = self.sim.world(dt if self.px4.armed else 0.0)
            sim_state = self.sim.state.copy()
            on_floor = self.sim.on_floor
            target, passed = self.sim.target, self.sim.gates_passed
        stamp = rospy.Time.now()
        fid = self.params.frame_id
        make_pose_stamped(pos, yaw, stamp, fid, self._pose_msg)
        self._pose_pub.publish(self._pose_msg)
        if step:
            local_pos, local_yaw = self.local_frame.pose(pos, yaw)
            make_pose_stamped(local_pos, local_yaw, stamp, MAVROS_FRAME, self._local_msg)
            self._local_pub.publish(self._local_msg)
            make_twist_stamped(self.local_frame.velocity(vel), rate, stamp, MAVROS_FRAME,
                               self._vel_msg)
            self._vel_pub.publish(self._vel_msg)
        if outcome is not None:
            m = self._EpisodeOutcome()
            m.header.stamp, m.header.frame_id = stamp, fid
            m.outcome, m.steps = outcome, self.sim.control_steps
            m.episode_return, m.final_state = self.sim.episode_return, sim_state.tolist()
            m.target_gate, m.gates_passed, m.course = target, passed, self._name
            self._outcome_pub.publish(m)
            rospy.loginfo("gate_sim realtime: outcome %s after %d steps under control "
                          "(return %.2f, gates passed %d), %s state %s; the drone keeps flying",
                          outcome, m.steps, m.episode_return, passed, self._frame,
                          np.round(sim_state, 3).tolist())
        if self._tick % self.state_every == 0:
            self._publish_state(t, on_floor)
            self._publish_battery()
        if self._tick % self.marker_every == 0:
            self._marker_pub.publish(self._markers(target, (pos, yaw)))
        if self.camera is not None and self._tick % self.gate_poses_every == 0:
            self.camera.see(t, pos)
            seen = self.camera.due(t)
            if seen is not None:
                self._gate_poses_pub.publish(make_pose_array(seen, stamp, WORLD_FRAME,
                                                             self._PoseArray()))

    # -- helpers ---------------------------------------------------------------------------------
    def _drain_events(self):
        for _, text in self.px4.events:
            self._rospy.loginfo("gate_sim realtime (PX4): %s", text)
        del self.px4.events[:]

    def _publish_battery(self):
        if self._battery_pub is None:
            return
        m = self._BatteryState()
        m.header.stamp = self._rospy.Time.now()
        with self._lock:
            m.percentage, m.voltage = self.battery.fraction, self.battery.voltage
        m.present = True
        m.power_supply_status = m.POWER_SUPPLY_STATUS_DISCHARGING
        m.power_supply_technology = m.POWER_SUPPLY_TECHNOLOGY_LIPO
        for name in ("current", "charge", "capacity", "design_capacity"):
            setattr(m, name, float("nan"))  # unknown, as mavros sends them
        self._battery_pub.publish(m)

    def _publish_state(self, t, on_floor=None):
        with self._pub_lock:
            if self._closed:
                return
            self._publish_state_locked(t, on_floor)

    def _publish_state_locked(self, t, on_floor):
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


def main(argv=None):
    """Run the realtime node until shutdown (``nodes/gate_sim_node``, ``~mode: realtime``);
    returns the exit status."""
    import rospy

    rospy.init_node(SIM_NODE_NAME, argv=sys.argv if argv is None else argv)
    get = private_getter()
    try:
        params = read_params(get)
        rt = read_realtime_params(get)
        node = RealtimeNode(
            params, start=rt.start, pose_rate=rt.pose_rate, state_rate=rt.state_rate,
            marker_rate=rt.marker_rate, floor_z=rt.floor_z,
            offboard_loss_timeout=rt.offboard_loss_timeout,
            battery=SimBattery(rt.battery_start, rt.battery_drain_per_s),
            local_frame=LocalFrame(rt.px4_frame_yaw, rt.px4_frame_offset),
            survey=(realtime_offsets(rt, params.config), rt.gate_poses_rate_hz,
                    rt.gate_poses_noise_m, rt.gate_poses_delay_s))
    except (ParamError, ValueError) as e:
        rospy.logfatal("gate_sim realtime: %s", e)
        return EXIT_BAD_PARAM
    node.start()
    # /mavros/state changes that happen inside the model (offboard-loss failsafe) go out at once
    rate = rospy.Rate(50.0)
    while not rospy.core.is_shutdown_requested():
        node.check_state_change(time.monotonic())
        try:
            rate.sleep()
        except rospy.ROSInterruptException:
            break
    node.shutdown()
    return 0
