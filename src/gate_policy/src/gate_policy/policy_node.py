"""The gate_policy ROS node: flies the trained actor (or the PD baseline) through mavros.

``rosrun gate_policy gate_policy_node`` (``nodes/gate_policy_node`` calls :func:`main`). All the
decisions live in :class:`gate_policy.flight.FlightCore` (ROS-free, unit-tested); this module
reads parameters, converts messages (:mod:`gate_sim.ros_conversions`) and talks to mavros.

Topics and services (world frame ENU; ``tcp_nodelay`` on the hot topics):

* subscribes ``~pose_topic`` (``geometry_msgs/PoseStamped``, default
  ``/vrpn_client_node/<body>/pose``, the OptiTrack pose through vrpn_client_ros),
  ``~velocity_topic`` (``geometry_msgs/TwistStamped``, ``/mavros/local_position/velocity_local``;
  unused with ``~velocity_source: pose_diff``), ``/mavros/state`` (``mavros_msgs/State``) and
  ``~estop`` (``std_msgs/Empty``: HOLD now, latched);
* publishes ``/mavros/setpoint_velocity/cmd_vel`` (``geometry_msgs/TwistStamped``: linear = world
  velocity, ``angular.z`` = yaw rate) at ``~rate`` (50 Hz), ``~state`` (``std_msgs/String``, the
  FlightCore state name, on change and at 2 Hz), ``~observation`` (``std_msgs/Float64MultiArray``,
  the gate-frame 8-vector the controller sees), ``~command`` (``Float64MultiArray``, the
  gate-frame command ``[vx, vy, vz, yaw_rate]``) and ``~latency`` (``Float64MultiArray``
  ``[p50, p99, max, n]``, pose-in to setpoint-out in ms, every 2 s);
* calls ``/mavros/set_mode`` (``mavros_msgs/SetMode``) and ``/mavros/cmd/arming``
  (``mavros_msgs/CommandBool``) from a worker thread, so the control loop never blocks.

Timing (``~trigger``): ``pose`` (default) computes a setpoint in the pose callback, on the first
pose after each setpoint period boundary, so a setpoint is never older than the pose it is based
on; a fallback timer keeps the zero / hold setpoints flowing when poses stop. ``timer`` computes
on a fixed-rate timer from the latest pose.

A missing or corrupt policy file (:class:`gate_policy.tflite_policy.PolicyLoadError`) or a bad
parameter is fatal before anything is advertised: the node logs the reason and exits with status
:data:`EXIT_POLICY` (3) or :data:`EXIT_BAD_PARAM` (2). Parameter defaults and comments:
``config/gate_policy.yaml``.
"""
from __future__ import annotations

import collections
import math
import os
import queue
import sys
import threading
import time

import numpy as np

from gate_sim import frames, spec
from gate_sim.frames import GatePose

from .flight import FINAL_STATES, FlightCore, FlightParams, action_repeat_from_metadata
from .tflite_policy import PolicyLoadError

NODE_NAME = "gate_policy"
EXIT_BAD_PARAM = 2
EXIT_POLICY = 3
CMD_TOPIC = "/mavros/setpoint_velocity/cmd_vel"
VELOCITY_TOPIC = "/mavros/local_position/velocity_local"
STATE_TOPIC = "/mavros/state"
ARMING_SERVICE = "/mavros/cmd/arming"
SET_MODE_SERVICE = "/mavros/set_mode"
DEFAULT_POLICY = "~/.ros/gate_td3/latest/actor.tflite"
CONTROLLERS = ("tflite", "pd")
TRIGGERS = ("pose", "timer")


class ParamError(ValueError):
    """A bad node parameter; the message names it."""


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


# -- parameters ------------------------------------------------------------------------------------


def _number(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ParamError("~%s must be a finite number, got %r" % (name, v))
    return float(v)


def _bool(name, v):
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "false"):
        return v.strip().lower() == "true"
    raise ParamError("~%s must be true or false, got %r" % (name, v))


def read_params(get):
    """Validated node settings from ``get(name, default)`` (private names without ``~``).

    :return: dict with ``controller``, ``policy``, ``pd_gains``, ``gate``, ``pose_topic``,
        ``velocity_topic``, ``rate``, ``trigger``, ``frame_id``, ``action_repeat`` (None = from
        the policy metadata), ``flight`` (a dict of :class:`FlightParams` keys).
    :raises ParamError: naming the bad parameter.
    """
    out = {}
    controller = get("controller", "tflite")
    if controller not in CONTROLLERS:
        raise ParamError("~controller must be one of %s, got %r" % ("|".join(CONTROLLERS),
                                                                    controller))
    out["controller"] = controller
    policy = get("policy", "") or DEFAULT_POLICY
    if not isinstance(policy, str):
        raise ParamError("~policy must be a path, got %r" % (policy,))
    out["policy"] = os.path.abspath(os.path.expanduser(policy))
    gains = get("pd_gains", {}) or {}
    if not isinstance(gains, dict):
        raise ParamError("~pd_gains must be a mapping of PD gains, got %r" % (gains,))
    out["pd_gains"] = gains
    try:
        out["gate"] = GatePose(*(_number("gate_" + k, get("gate_" + k, 0.0))
                                 for k in ("x", "y", "z", "yaw")))
    except ValueError as e:
        raise ParamError(str(e))
    body = get("body", "drone")
    if not isinstance(body, str) or not body:
        raise ParamError("~body must be a non-empty name, got %r" % (body,))
    out["pose_topic"] = get("pose_topic", "") or "/vrpn_client_node/%s/pose" % body
    out["velocity_topic"] = get("velocity_topic", "") or VELOCITY_TOPIC
    rate = _number("rate", get("rate", 1.0 / spec.TS_S))
    if not 1.0 <= rate <= 500.0:
        raise ParamError("~rate must be in [1, 500] Hz, got %r" % rate)
    out["rate"] = rate
    trigger = get("trigger", "pose")
    if trigger not in TRIGGERS:
        raise ParamError("~trigger must be one of %s, got %r" % ("|".join(TRIGGERS), trigger))
    out["trigger"] = trigger
    out["frame_id"] = get("frame_id", "map") or "map"
    repeat = get("action_repeat", 0)
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 0:
        raise ParamError("~action_repeat must be an integer >= 0 (0 = from actor.json), got %r"
                         % (repeat,))
    out["action_repeat"] = repeat or None
    defaults = FlightParams().to_dict()
    flight = {}
    for key, default in defaults.items():
        if key == "action_repeat":
            continue
        v = get(key, default)
        if isinstance(default, bool):
            v = _bool(key, v)
        elif isinstance(default, float):
            v = _number(key, v)
        if key == "geofence_world" and v in ("", [], None):
            v = None
        flight[key] = v
    try:
        FlightParams(**flight)
    except (TypeError, ValueError) as e:
        raise ParamError("flight parameter: %s" % e)
    out["flight"] = flight
    return out


def make_controller(settings):
    """``(controller callable, action_repeat, description)``.

    :raises gate_policy.tflite_policy.PolicyLoadError: missing or corrupt policy files.
    """
    if settings["controller"] == "pd":
        from .pd import PDController, PDGains

        try:
            gains = PDGains.from_dict(settings["pd_gains"])
        except (TypeError, ValueError) as e:
            raise ParamError("~pd_gains: %s" % e)
        return PDController(gains), settings["action_repeat"] or 1, "PD %s" % gains.to_dict()
    from .tflite_policy import TFLitePolicy

    policy = TFLitePolicy(settings["policy"])
    repeat = settings["action_repeat"]
    if repeat is None:
        try:
            repeat = action_repeat_from_metadata(policy.metadata)
        except ValueError as e:
            raise PolicyLoadError("%s: %s" % (policy.path_json, e))
    # the actor must agree with the node on the action scale (spec.ACTION_SCALE)
    if not np.allclose(policy.action_scale, spec.ACTION_SCALE):
        raise PolicyLoadError("policy %s was exported with action_scale %s, this node flies %s"
                              % (policy.path, policy.action_scale.tolist(),
                                 spec.ACTION_SCALE.tolist()))
    return policy, repeat, "TFLite %s (sha256 %s..., %s)" % (policy.path, policy.sha256[:12],
                                                             policy.interpreter_module)


# -- the node --------------------------------------------------------------------------------------


class PolicyNode(object):
    """ROS wiring around :class:`FlightCore` (create after ``rospy.init_node``)."""

    def __init__(self, settings, controller, action_repeat):
        self.settings = settings
        flight = dict(settings["flight"], action_repeat=int(action_repeat))
        self.core = FlightCore(controller, settings["gate"], FlightParams(**flight))
        self.period = 1.0 / settings["rate"]
        self._lock = threading.Lock()
        self._next_due = None
        self._last_state = None
        self._last_state_pub = 0.0
        self._last_latency_pub = time.monotonic()
        self.latency = Latency()
        self._requests = queue.Queue(maxsize=16)
        self._stopping = False
        self.setpoints = 0

    def start(self):
        import warnings

        import rospy
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from mavros_msgs.msg import State
        from std_msgs.msg import Empty, Float64MultiArray, String

        self._rospy = rospy
        self._String, self._Array = String, Float64MultiArray
        self._cmd_msg = TwistStamped()
        self._obs_msg, self._gcmd_msg = Float64MultiArray(), Float64MultiArray()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)  # queue_size=None: synchronous
            self._cmd_pub = rospy.Publisher(CMD_TOPIC, TwistStamped, queue_size=None,
                                            tcp_nodelay=True)
        self._state_pub = rospy.Publisher("~state", String, queue_size=10, latch=True)
        self._obs_pub = rospy.Publisher("~observation", Float64MultiArray, queue_size=10,
                                        tcp_nodelay=True)
        self._gcmd_pub = rospy.Publisher("~command", Float64MultiArray, queue_size=10,
                                         tcp_nodelay=True)
        self._lat_pub = rospy.Publisher("~latency", Float64MultiArray, queue_size=1, latch=True)
        self._worker = threading.Thread(target=self._request_worker, name="fcu_requests")
        self._worker.daemon = True
        self._worker.start()
        s = self.settings
        self._subs = [
            rospy.Subscriber(s["pose_topic"], PoseStamped, self._on_pose, queue_size=1,
                             tcp_nodelay=True),
            rospy.Subscriber(s["velocity_topic"], TwistStamped, self._on_velocity, queue_size=1,
                             tcp_nodelay=True),
            rospy.Subscriber(STATE_TOPIC, State, self._on_fcu_state, queue_size=10,
                             tcp_nodelay=True),
            rospy.Subscriber("~estop", Empty, self._on_estop, queue_size=10, tcp_nodelay=True),
        ]
        timer_period = self.period if s["trigger"] == "timer" else self.period / 2.0
        self._timer = rospy.Timer(rospy.Duration(timer_period), self._on_timer)
        rospy.on_shutdown(self._on_shutdown)
        return self

    # -- callbacks ---------------------------------------------------------------------------------
    def _on_pose(self, msg):
        t0 = time.perf_counter()
        t = time.monotonic()
        from gate_sim.ros_conversions import pose_to_numpy

        position, yaw = pose_to_numpy(msg)
        with self._lock:
            self.core.on_pose(t, position, yaw)
            if self.settings["trigger"] == "pose" and (self._next_due is None
                                                       or t >= self._next_due):
                self._tick_locked(t, t0)

    def _on_velocity(self, msg):
        from gate_sim.ros_conversions import twist_to_numpy

        v, rate = twist_to_numpy(msg)
        with self._lock:
            self.core.on_velocity(time.monotonic(), v, rate)

    def _on_fcu_state(self, msg):
        with self._lock:
            self.core.on_fcu_state(time.monotonic(), msg.connected, msg.armed, msg.mode)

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
        from gate_sim.ros_conversions import command_to_twist_stamped

        try:
            out = self.core.step(t)
        except Exception as e:  # a bug must not stop the stream: zero, and say so
            rospy.logerr_throttle(1.0, "gate_policy: step failed (%s: %s); zero setpoint"
                                  % (type(e).__name__, e))
            command_to_twist_stamped(np.zeros(4), rospy.Time.now(), self.settings["frame_id"],
                                     self._cmd_msg)
            self._cmd_pub.publish(self._cmd_msg)
            return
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
        for req in out.requests:
            try:
                self._requests.put_nowait(req)
            except queue.Full:
                rospy.logwarn_throttle(1.0, "gate_policy: FCU request queue full, %s dropped"
                                       % (req,))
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
        if out.state != self._last_state or t - self._last_state_pub >= 0.5:
            self._state_pub.publish(self._String(data=out.state))
            self._last_state, self._last_state_pub = out.state, t

    def _publish_latency(self, t):
        if t - self._last_latency_pub >= 2.0 and self.latency.values:
            self._last_latency_pub = t
            self._lat_pub.publish(self._Array(data=self.latency.summary_ms()))

    # -- FCU requests (worker thread) -------------------------------------------------------------
    def _request_worker(self):
        rospy = self._rospy
        from mavros_msgs.srv import CommandBool, SetMode

        proxies = {"arm": (ARMING_SERVICE, CommandBool), "mode": (SET_MODE_SERVICE, SetMode)}
        cache = {}
        while not rospy.is_shutdown() and not self._stopping:
            try:
                kind, value = self._requests.get(timeout=0.2)
            except queue.Empty:
                continue
            name, srv_type = proxies[kind]
            try:
                if kind not in cache:
                    rospy.wait_for_service(name, timeout=1.0)
                    cache[kind] = rospy.ServiceProxy(name, srv_type)
                if kind == "arm":
                    resp = cache[kind](value=bool(value))
                    rospy.loginfo("gate_policy: %s(%s) -> success=%s result=%d", name, value,
                                  resp.success, resp.result)
                else:
                    resp = cache[kind](base_mode=0, custom_mode=str(value))
                    rospy.loginfo("gate_policy: %s(%s) -> mode_sent=%s", name, value,
                                  resp.mode_sent)
            except (rospy.ROSException, rospy.ServiceException) as e:
                cache.pop(kind, None)
                rospy.logwarn("gate_policy: %s(%s) failed: %s", name, value, e)

    def _on_shutdown(self):
        with self._lock:
            if self._stopping:
                return
            # one last zero setpoint: PX4's offboard-loss failsafe takes it from here
            try:
                from gate_sim.ros_conversions import command_to_twist_stamped

                command_to_twist_stamped(np.zeros(4), self._rospy.Time.now(),
                                         self.settings["frame_id"], self._cmd_msg)
                self._cmd_pub.publish(self._cmd_msg)
            except Exception:  # shutting down: the publisher may be gone already
                pass
            self._stopping = True
        s = self.latency.summary_ms()
        if s[3]:
            self._rospy.loginfo("gate_policy: pose-in to setpoint-out latency p50 %.3f ms, p99 "
                                "%.3f ms, max %.3f ms over %d setpoints", s[0], s[1], s[2], s[3])


def main(argv=None):
    """Entry point of ``nodes/gate_policy_node``; returns the exit status."""
    import rospy

    rospy.init_node(NODE_NAME, argv=sys.argv if argv is None else argv)
    try:
        settings = read_params(lambda name, default: rospy.get_param("~" + name, default))
        controller, repeat, description = make_controller(settings)
    except ParamError as e:
        rospy.logfatal("gate_policy: bad parameter: %s", e)
        return EXIT_BAD_PARAM
    except PolicyLoadError as e:
        rospy.logfatal("gate_policy: cannot load the policy, refusing to fly (nothing was "
                       "armed or switched): %s", e)
        return EXIT_POLICY
    node = PolicyNode(settings, controller, repeat).start()
    g = settings["gate"]
    p = node.core.params
    rospy.loginfo(
        "gate_policy: %s, action_repeat %d; gate (%.3f, %.3f, %.3f) m yaw %.3f rad; pose %s, "
        "velocity %s; %.1f Hz setpoints (%s-triggered); auto_offboard %s, auto_arm %s",
        description, p.action_repeat, g.x, g.y, g.z, g.yaw, settings["pose_topic"],
        "pose_diff" if p.velocity_source == "pose_diff" else settings["velocity_topic"],
        settings["rate"], settings["trigger"], p.auto_offboard, p.auto_arm)
    rospy.spin()
    return 0
