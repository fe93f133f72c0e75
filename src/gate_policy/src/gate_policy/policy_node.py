"""The flight node's ROS wiring: mocap pose and mavros in, velocity setpoints out.

``rosrun gate_policy gate_policy_node``. Decisions: :mod:`gate_policy.flight` (ROS-free);
parameters: :mod:`gate_policy.node_params`; topics, parameters and exit codes: docs/flight.md
(a course: ``~course``, ``~gate_index``, the latched ``~course`` topic; "Flying a course").
Message ages come from header stamps where set and plausible (``flight.sample_time``; the mocap
and onboard clocks must then be synchronised, e.g. chrony).
"""
from __future__ import annotations

import collections
import sys
import threading
import time

import numpy as np

from gate_sim.core import frames
from gate_sim.ros import interface
from gate_sim.ros.interface import ParamError
from gate_sim.ros.publishers import publisher

from .fcu_requests import FcuRequests
from .flight import FINAL_STATES, LOCAL_NED, FlightCore, FlightParams, sample_time
from .node_params import (
    ESTOP_TOPIC,
    MAV_FRAME_PARAM,
    controller_start_region,
    load_node_controller,
    read_params,
    require_sim,
)
from .tflite_policy import PolicyLoadError

#: Zero setpoints the node sends when it shuts down.
SHUTDOWN_ZEROS = 3
#: Send queue of each cmd_vel subscriber (rospy drops the oldest when a subscriber lags).
CMD_QUEUE_SIZE = 5
#: How long the shutdown hook lets the send threads deliver its zero setpoints, s.
SHUTDOWN_FLUSH_S = 0.1
#: Period of the master checks (mav_frame, other cmd_vel publishers), s.
CHECK_PERIOD_S = 1.0


def other_publishers(publishers, topic, own_name):
    """Nodes other than ``own_name`` that publish ``topic``, from the master's
    ``getSystemState()[0]`` list of ``[topic, [node, ...]]``."""
    for name, nodes in publishers:
        if name == topic:
            return sorted(n for n in nodes if n != own_name)
    return []


class Latency(object):
    """Ring buffer of latencies (s) with percentiles."""

    def __init__(self, n=20000):
        self.values = collections.deque(maxlen=n)
        self.count = 0

    def add(self, seconds):
        self.values.append(seconds)
        self.count += 1

    def summary_ms(self):
        """``[p50, p99, max, n]`` in ms (n = samples in the buffer); zeros when empty."""
        if not self.values:
            return [0.0, 0.0, 0.0, 0.0]
        a = np.asarray(self.values) * 1e3
        return [float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max()),
                float(a.size)]


# -- the node --------------------------------------------------------------------------------------


class PolicyNode(object):
    """ROS wiring around :class:`FlightCore` (create after ``rospy.init_node``).

    ``~trigger`` pose: a setpoint is computed in the pose callback, on the first pose after each
    period boundary (a fallback timer keeps zero / hold setpoints flowing without poses); timer:
    on a fixed-rate timer from the latest pose. FCU requests go through a worker thread.
    """

    def __init__(self, settings, controller, action_repeat, start_region=None):
        self.settings = settings
        flight = dict(settings["flight"], action_repeat=int(action_repeat))
        if start_region is not None:
            flight["start_region"] = start_region
        self.core = FlightCore(controller, settings["gate"], FlightParams(**flight),
                               course=settings.get("course"))
        self.period = 1.0 / settings["rate"]
        self._lock = threading.Lock()
        self._next_due = None
        self._last_state = None
        self._last_state_pub = 0.0
        self._last_latency_pub = time.monotonic()
        self.latency = Latency()
        self._requests = None
        self._stopping = False
        self._last_status = None
        self._last_status_pub = 0.0
        self._last_fcu = None
        self._last_gate_index = None
        self._time_sources = {}
        self._checks = {}
        self.setpoints = 0

    def start(self):
        import rospy
        from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
        from mavros_msgs.msg import ExtendedState, State
        from std_msgs.msg import Empty, Float64MultiArray, Int32, String

        self._rospy = rospy
        self._String, self._Array = String, Float64MultiArray
        self._cmd_msg = TwistStamped()
        self._obs_msg, self._gcmd_msg = Float64MultiArray(), Float64MultiArray()
        # never queue_size=None: a viewer that stops reading (RViz on Wi-Fi) must not block
        # publish() under self._lock and stop the setpoints to mavros (issue 19, defect 1;
        # tests/ros/flight_stall.test); direct to each subscriber that keeps up, else queued
        self._cmd_pub = publisher(interface.CMD_TOPIC, TwistStamped, queue_size=CMD_QUEUE_SIZE,
                                  tcp_nodelay=True)
        self._state_pub = rospy.Publisher("~state", String, queue_size=10, latch=True)
        self._status_pub = rospy.Publisher("~status", String, queue_size=10, latch=True)
        self._obs_pub = rospy.Publisher("~observation", Float64MultiArray, queue_size=10,
                                        tcp_nodelay=True)
        self._gcmd_pub = rospy.Publisher("~command", Float64MultiArray, queue_size=10,
                                         tcp_nodelay=True)
        self._lat_pub = rospy.Publisher("~latency", Float64MultiArray, queue_size=1, latch=True)
        self._Int32 = Int32
        self._gate_index_pub = rospy.Publisher("~gate_index", Int32, queue_size=10, latch=True)
        self._course_pub = rospy.Publisher("~course", String, queue_size=1, latch=True)
        # the gates flown to now (world; updated by ~gate_poses), latched: RViz, bags, tests
        self._gates_pub = rospy.Publisher("~gates", PoseArray, queue_size=1, latch=True)
        self._publish_gates()
        course = self.core.course
        if course is not None:  # the course travels with every bag (plot_flight's top view)
            from gate_sim.core.course_file import course_to_yaml

            self._course_pub.publish(String(data=course_to_yaml(course)))
        self._publish_gate_index()
        self._requests = FcuRequests("gate_policy", maxsize=16)
        s = self.settings
        self._subs = [
            rospy.Subscriber(s["pose_topic"], PoseStamped, self._on_pose, queue_size=1,
                             tcp_nodelay=True),
            rospy.Subscriber(s["velocity_topic"], TwistStamped, self._on_velocity, queue_size=1,
                             tcp_nodelay=True),
            rospy.Subscriber(interface.LOCAL_POSE_TOPIC, PoseStamped, self._on_local_pose,
                             queue_size=1, tcp_nodelay=True),
            rospy.Subscriber(interface.STATE_TOPIC, State, self._on_fcu_state, queue_size=10,
                             tcp_nodelay=True),
            rospy.Subscriber(interface.EXTENDED_STATE_TOPIC, ExtendedState,
                             self._on_extended_state, queue_size=10),
            rospy.Subscriber("~estop", Empty, self._on_estop, queue_size=10, tcp_nodelay=True),
            rospy.Subscriber(ESTOP_TOPIC, Empty, self._on_estop, queue_size=10, tcp_nodelay=True),
            # gate poses in flight: a re-survey or a perception node (issue 20, item 5)
            rospy.Subscriber("~gate_poses", PoseArray, self._on_gate_poses, queue_size=1),
        ]
        try:
            from sensor_msgs.msg import BatteryState
        except ImportError:
            rospy.logerr("gate_policy: sensor_msgs is not installed (apt install "
                         "python3-sensor-msgs or ros-noetic-sensor-msgs): %s is not monitored; "
                         "%s", interface.BATTERY_TOPIC,
                         "a warning in sim" if self.core.params.sim else "FLY is refused")
        else:
            self._subs.append(rospy.Subscriber(interface.BATTERY_TOPIC, BatteryState,
                                               self._on_battery, queue_size=1))
        self._on_checks(None)
        self._check_timer = rospy.Timer(rospy.Duration(CHECK_PERIOD_S), self._on_checks)
        timer_period = self.period if s["trigger"] == "timer" else self.period / 2.0
        self._timer = rospy.Timer(rospy.Duration(timer_period), self._on_timer)
        rospy.on_shutdown(self._on_shutdown)
        return self

    # -- callbacks ---------------------------------------------------------------------------------
    def _stamp_time(self, what, msg, arrival):
        """:func:`sample_time` of a message; logs which time the node uses, when it changes."""
        stamp = msg.header.stamp
        t, source = sample_time(arrival, self._rospy.get_time(), stamp.secs + 1e-9 * stamp.nsecs)
        if self._time_sources.get(what) != source:
            self._time_sources[what] = source
            self._rospy.loginfo("gate_policy: %s ages from %s", what,
                                "header stamps" if source == "stamp"
                                else "arrival times (stamp zero or in the future)")
        return t

    def _on_pose(self, msg):
        t0 = time.perf_counter()
        t = time.monotonic()
        from gate_sim.ros.ros_conversions import pose_to_numpy

        q = msg.pose.orientation
        position, yaw = pose_to_numpy(msg)
        t_pose = self._stamp_time("mocap pose", msg, t)
        with self._lock:
            self.core.on_pose(t_pose, position, yaw, quaternion=(q.x, q.y, q.z, q.w))
            if self.settings["trigger"] == "pose" and (self._next_due is None
                                                       or t >= self._next_due):
                self._tick_locked(t, t0)

    def _on_velocity(self, msg):
        from gate_sim.ros.ros_conversions import twist_to_numpy

        v, rate = twist_to_numpy(msg)
        t = self._stamp_time("mavros velocity", msg, time.monotonic())
        with self._lock:
            self.core.on_velocity(t, v, rate)

    def _on_local_pose(self, msg):
        from gate_sim.ros.ros_conversions import pose_to_numpy

        position, yaw = pose_to_numpy(msg)
        t = self._stamp_time("mavros local pose", msg, time.monotonic())
        with self._lock:
            self.core.on_local_pose(t, position, yaw)

    def _on_gate_poses(self, msg):
        from gate_sim.ros.ros_conversions import pose_array_to_numpy

        frame = msg.header.frame_id
        with self._lock:
            if frame not in ("", interface.WORLD_FRAME):
                reason = self.core.reject_gate_poses("frame %r, not the world's (%r)"
                                                     % (frame, interface.WORLD_FRAME))
            else:
                positions, quaternions = pose_array_to_numpy(msg)
                reason = self.core.on_gate_poses(time.monotonic(), positions, quaternions)
        if reason is None:
            self._publish_gates()
            self._rospy.loginfo_throttle(5.0, "gate_policy: ~gate_poses: %d gate pose(s) taken "
                                         "(%d updates)" % (len(msg.poses),
                                                           self.core.gate_updates))
        else:
            self._rospy.logwarn_throttle(2.0, "gate_policy: %s" % reason)

    def _publish_gates(self):
        from gate_sim.ros.ros_conversions import make_pose_array

        with self._lock:
            task = self.core.task
            rows = [[g.x, g.y, g.z, g.yaw] for g in (task.gate(i)
                                                      for i in range(task.course.n_gates))]
        self._gates_pub.publish(make_pose_array(rows, self._rospy.Time.now(),
                                                interface.WORLD_FRAME))

    def _on_extended_state(self, msg):
        with self._lock:
            self.core.on_extended_state(time.monotonic(), msg.landed_state)

    def _on_battery(self, msg):
        with self._lock:
            self.core.on_battery(time.monotonic(), msg.voltage, msg.percentage)

    def _on_fcu_state(self, msg):
        key = (msg.connected, msg.armed, msg.mode)
        with self._lock:
            self.core.on_fcu_state(time.monotonic(), msg.connected, msg.armed, msg.mode)
            if self._last_fcu is not None and key != self._last_fcu:
                self._requests.invalidate("FCU state %s -> %s" % (self._last_fcu, key))
            self._last_fcu = key

    def _on_checks(self, event):
        """The master checks: mavros's mav_frame param and other cmd_vel publishers."""
        rospy = self._rospy
        t = time.monotonic()
        try:
            frame = rospy.get_param(MAV_FRAME_PARAM, None)
        except Exception as e:  # the master is unreachable: no fresh result, FLY is refused
            rospy.logwarn_throttle(5.0, "gate_policy: cannot read %s: %s" % (MAV_FRAME_PARAM, e))
        else:
            text = ("%s (param absent: the mavros default)" % LOCAL_NED if frame is None
                    else repr(frame))
            if self._checks.get("frame") != text:
                self._checks["frame"] = text
                (rospy.loginfo if frame in (None, LOCAL_NED) else rospy.logwarn)(
                    "gate_policy: %s is %s", MAV_FRAME_PARAM, text)
            with self._lock:
                self.core.on_mav_frame(t, frame)
        try:
            import rosgraph

            pubs, _, _ = rosgraph.Master(rospy.get_name()).getSystemState()
        except Exception as e:
            rospy.logwarn_throttle(5.0, "gate_policy: cannot ask the master for publishers of "
                                   "%s: %s" % (interface.CMD_TOPIC, e))
        else:
            others = other_publishers(pubs, interface.CMD_TOPIC, rospy.get_name())
            if self._checks.get("publishers") != others:
                self._checks["publishers"] = others
                if others:
                    rospy.logwarn("gate_policy: other node(s) publish %s: %s; no OFFBOARD "
                                  "request or takeover while they do", interface.CMD_TOPIC,
                                  ", ".join(others))
            with self._lock:
                self.core.on_cmd_publishers(t, others)

    def _on_estop(self, msg):
        self._rospy.logwarn("gate_policy: e-stop received")
        with self._lock:
            self.core.on_estop(time.monotonic())
            self._tick_locked(time.monotonic(), None, force=True)

    def _on_timer(self, event):
        t = time.monotonic()
        with self._lock:
            if self.settings["trigger"] == "timer":
                self._tick_locked(t, None, force=True)
            elif self._next_due is None or t >= self._next_due + 0.5 * self.period:
                # no pose in time: keep the (zero / hold) setpoints flowing
                self._tick_locked(t, None, force=True)
        self._publish_latency(t)

    # -- the step --------------------------------------------------------------------------------
    def _tick_locked(self, t, t_pose, force=False):
        if self._stopping:
            return
        if self._next_due is None or t >= self._next_due + self.period:
            self._next_due = t + self.period
        else:
            self._next_due += self.period
        rospy = self._rospy
        from gate_sim.ros.ros_conversions import command_to_twist_stamped

        try:
            out = self.core.step(t)
        except Exception as e:  # a bug must not stop the stream: zero, and say so
            rospy.logerr_throttle(1.0, "gate_policy: step failed (%s: %s); zero setpoint"
                                  % (type(e).__name__, e))
            command_to_twist_stamped(np.zeros(4), rospy.Time.now(), self.settings["frame_id"],
                                     self._cmd_msg)
            self._cmd_pub.publish(self._cmd_msg)
            return
        if out.publish:  # none in WAIT_POSE
            command_to_twist_stamped(out.command, rospy.Time.now(), self.settings["frame_id"],
                                     self._cmd_msg)
            self._cmd_pub.publish(self._cmd_msg)
            self.setpoints += 1
        if t_pose is not None:
            self.latency.add(time.perf_counter() - t_pose)
        for text in out.events:
            if out.state in ("HOLD",):
                rospy.logwarn("gate_policy: %s", text)
            else:
                rospy.loginfo("gate_policy: %s", text)
        if out.state != self._last_state:
            self._requests.invalidate("state %s -> %s" % (self._last_state, out.state))
        for kind, value in out.requests:
            self._requests.put(kind, value)
        if out.fault is not None and out.state not in FINAL_STATES:
            if out.fault.startswith("no pose yet"):
                rospy.loginfo_throttle(5.0, "gate_policy: waiting for poses on %s"
                                       % self.settings["pose_topic"])
            else:
                rospy.logwarn_throttle(2.0, "gate_policy [%s]: %s" % (out.state, out.fault))
        if out.observation is not None:
            self._obs_msg.data = out.observation.tolist()
            self._obs_pub.publish(self._obs_msg)
        self._gcmd_msg.data = frames.world_command_to_gate(out.command, self.core.gate).tolist()
        self._gcmd_pub.publish(self._gcmd_msg)
        self._publish_gate_index()
        state_changed = out.state != self._last_state
        if state_changed or t - self._last_state_pub >= 0.5:
            self._state_pub.publish(self._String(data=out.state))
            self._last_state, self._last_state_pub = out.state, t
        if out.status != self._last_status and (state_changed
                                                or t - self._last_status_pub >= 0.25):
            self._status_pub.publish(self._String(data=out.status))
            self._last_status, self._last_status_pub = out.status, t

    def _publish_gate_index(self):
        """``~gate_index`` (latched) when the target gate changed."""
        index = self.core.gate_index
        if index != self._last_gate_index:
            self._gate_index_pub.publish(self._Int32(data=int(index)))
            self._last_gate_index = index

    def _publish_latency(self, t):
        if t - self._last_latency_pub >= 2.0 and self.latency.values:
            self._last_latency_pub = t
            self._lat_pub.publish(self._Array(data=self.latency.summary_ms()))

    def _on_shutdown(self):
        with self._lock:
            if self._stopping:
                return
            # zero setpoints: PX4's offboard-loss failsafe takes it from here
            sent = 0
            try:
                from gate_sim.ros.ros_conversions import command_to_twist_stamped

                for _ in range(SHUTDOWN_ZEROS):
                    command_to_twist_stamped(np.zeros(4), self._rospy.Time.now(),
                                             self.settings["frame_id"], self._cmd_msg)
                    self._cmd_pub.publish(self._cmd_msg)
                    sent += 1
            except Exception as e:  # shutting down: the publisher may be gone already
                self._rospy.logwarn("gate_policy: shutdown: zero setpoint failed: %s", e)
            self._rospy.loginfo("gate_policy: shutting down in %s: queued %d zero setpoint(s) on "
                                "%s", self.core.state, sent, interface.CMD_TOPIC)
            self._stopping = True
            requests = self.core.shutdown(time.monotonic())
            self._requests.stop()
        time.sleep(SHUTDOWN_FLUSH_S)  # the per-subscriber send threads deliver the zeros
        for kind, value in requests:  # e.g. hold_mode in FLY: not PX4's offboard-loss action
            self._rospy.logwarn("gate_policy: shutting down: requesting %s %s", kind, value)
            self._requests.send_now(kind, value, timeout=1.0)
        s = self.latency.summary_ms()
        if s[3]:
            self._rospy.loginfo("gate_policy: pose-in to setpoint-out latency p50 %.3f ms, p99 "
                                "%.3f ms, max %.3f ms over %d setpoints", s[0], s[1], s[2], s[3])


def describe(controller):
    """The controller's part of the node's start-up log line."""
    if controller.kind == "pd":
        return "PD %s" % controller.info["gains"]
    if controller.kind == "racer":
        return "racer %s" % controller.info["gains"]
    return "TFLite %s (sha256 %s..., %s)" % (controller.policy.path, controller.info["sha256"],
                                             controller.info["interpreter"])


def main(argv=None):
    """Entry point of ``nodes/gate_policy_node``; returns the exit status."""
    import rospy

    rospy.init_node(interface.POLICY_NODE_NAME, argv=sys.argv if argv is None else argv)
    try:
        settings = read_params(interface.private_getter())
        require_sim(settings)
        controller = load_node_controller(settings)
        start_region, region_source = controller_start_region(controller)
    except ParamError as e:
        rospy.logfatal("gate_policy: bad parameter: %s", e)
        return interface.EXIT_BAD_PARAM
    except PolicyLoadError as e:
        rospy.logfatal("gate_policy: cannot load the policy, refusing to fly (nothing was "
                       "armed or switched): %s", e)
        return interface.EXIT_POLICY
    try:
        node = PolicyNode(settings, controller, controller.action_repeat, start_region)
    except ValueError as e:  # e.g. a course the controller's layout or the fence rejects
        rospy.logfatal("gate_policy: bad parameter: %s", e)
        return interface.EXIT_BAD_PARAM
    node.start()
    g = settings["gate"]
    p = node.core.params
    course = settings.get("course")
    if course is not None:
        rospy.loginfo("gate_policy: course %s (%s): %d gate(s), observation %s (%d inputs), "
                      "geofence %s (world), start check: the course generator's start rules%s",
                      course.name, course.source, course.n_gates, node.core.layout,
                      len(node.core.observation_names), np.round(node.core.fence_world, 3).tolist(),
                      "; ignored on a course: %s" % ", ".join("~" + n for n in settings["ignored"])
                      if settings.get("ignored") else "")
    rospy.loginfo(
        "gate_policy: %s, action_repeat %d; gate (%.3f, %.3f, %.3f) m yaw %.3f rad; pose %s, "
        "velocity %s; %.1f Hz setpoints (%s-triggered); auto_offboard %s, auto_arm %s; %s; "
        "start region %s (%s)",
        describe(controller), p.action_repeat, g.x, g.y, g.z, g.yaw, settings["pose_topic"],
        "pose_diff" if p.velocity_source == "pose_diff" else settings["velocity_topic"],
        settings["rate"], settings["trigger"], p.auto_offboard, p.auto_arm,
        "sim" if p.sim else "vehicle (strict checks)", np.round(p.start_region, 3).tolist(),
        region_source)
    rospy.spin()
    return 0
