"""The gate_sim ROS node: a thin ROS layer over :class:`gate_sim.env.GateFlightEnv`.

``rosrun gate_sim gate_sim_node`` (``nodes/gate_sim_node`` calls :func:`main`) dispatches on the
private parameter ``~mode``: ``lockstep`` runs :class:`GateSimNode` (this module), ``realtime``
runs :func:`gate_sim.realtime_node.main`; anything else is a fatal error.

Lockstep mode (training through :mod:`gate_td3.bridge_env`, with ``/use_sim_time`` true)
---------------------------------------------------------------------------------------------
Topics (the flight interface; all ``tcp_nodelay``, frame ``world`` = ENU, see
:mod:`gate_sim.ros_conversions`):

* subscribes ``/mavros/setpoint_velocity/cmd_vel`` (``geometry_msgs/TwistStamped``: linear =
  world ENU velocity command in m/s, ``angular.z`` = yaw rate command in rad/s);
* publishes ``/vrpn_client_node/<body>/pose`` (``geometry_msgs/PoseStamped``) and
  ``/mavros/local_position/velocity_local`` (``geometry_msgs/TwistStamped``), the two with the same
  ``header.stamp`` (sim time) so a client can pair them;
* publishes ``/clock`` (``rosgraph_msgs/Clock``, unless ``~publish_clock`` is false) and
  ``~outcome`` (``gate_sim/EpisodeOutcome``) when an episode ends;
* service ``~reset`` (``gate_sim/Reset``).

Each received command advances sim time by exactly one Ts and steps the core env once: world
command -> gate frame (:mod:`gate_sim.frames`) -> normalised action
(:func:`gate_sim.spec.unscale_command`, clipped to the trained limits) -> ``env.step``. Then
``/clock``, pose and velocity are published, all with the new sim time. A non-finite command is
treated as zero velocity (throttled warning). When the episode ends the node publishes
``~outcome`` and holds: later commands still advance sim time and republish the final state (so
a client never waits forever), until ``~reset`` starts the next episode (which also advances sim
time by one Ts and publishes the first pose/velocity). Every publication therefore has a new,
strictly increasing stamp, and ``header.seq`` increases per topic.

Parameters (private, defaults in ``config/gate_sim.yaml``): ``mode``, ``body``, ``gate_x``,
``gate_y``, ``gate_z``, ``gate_yaw`` (gate pose in the world, m and rad; default: at the origin
facing +x), ``stochastic`` (the paper's stochastic model), ``seed`` (of the node's generator, used
by the start-up episode and by resets with a negative seed; < 0: nondeterministic),
``sim_config`` (optional path of a gate_sim YAML, :meth:`SimConfig.from_yaml`; ``stochastic``
overrides its key of the same name), ``publish_clock`` (default true), ``frame_id`` (``world``).
An invalid value is fatal: the node logs which parameter is wrong and exits with status 2.
"""
from __future__ import annotations

import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from . import frames, spec
from .config import SimConfig
from .frames import GatePose

#: Topic names of the flight interface (shared with the bridge and the flight node).
CMD_TOPIC = "/mavros/setpoint_velocity/cmd_vel"
VELOCITY_TOPIC = "/mavros/local_position/velocity_local"
POSE_TOPIC_FMT = "/vrpn_client_node/%s/pose"
CLOCK_TOPIC = "/clock"
#: Default node name (so the service is ``/gate_sim/reset``).
NODE_NAME = "gate_sim"
MODES = ("lockstep", "realtime")
#: Exit status for a bad parameter or mode.
EXIT_BAD_PARAM = 2


def pose_topic(body):
    """``/vrpn_client_node/<body>/pose``."""
    return POSE_TOPIC_FMT % body


class ParamError(ValueError):
    """An invalid node parameter; the message names it (``~name``)."""


# -- parameters ------------------------------------------------------------------------------------


def _number(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError("~%s must be a number, got %r" % (name, value))
    v = float(value)
    if not math.isfinite(v):
        raise ParamError("~%s must be finite, got %r" % (name, value))
    return v


def _bool(name, value):
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "false"):
        return value.strip().lower() == "true"
    raise ParamError("~%s must be true or false, got %r" % (name, value))


def _int(name, value):
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ParamError("~%s must be an integer, got %r" % (name, value))
    return int(value)


@dataclass
class NodeParams:
    """Validated parameters of the gate_sim node (see the module doc)."""

    mode: str = "lockstep"
    body: str = "drone"
    gate: GatePose = field(default_factory=GatePose)
    stochastic: bool = False
    seed: int = 0
    sim_config: str = ""
    publish_clock: bool = True
    frame_id: str = "world"
    config: SimConfig = field(default_factory=SimConfig)

    @property
    def pose_topic(self):
        return pose_topic(self.body)


def read_params(get=None):
    """Read and validate the node's private parameters.

    :param get: ``get(name, default)`` for a private parameter name without ``~`` (default:
        ``rospy.get_param("~" + name, default)``); tests pass a dict's ``get``.
    :raises ParamError: naming the first bad parameter.
    """
    if get is None:
        import rospy

        def get(name, default):
            return rospy.get_param("~" + name, default)

    import rosgraph.names

    d = NodeParams()
    mode = get("mode", d.mode)
    if mode not in MODES:
        raise ParamError("~mode must be one of %s, got %r" % ("|".join(MODES), mode))
    body = get("body", d.body)
    if not isinstance(body, str) or not body or not rosgraph.names.is_legal_base_name(body):
        raise ParamError("~body must be a non-empty ROS base name (letters, digits, _), got %r" % (body,))
    gate = GatePose(*(_number("gate_" + k, get("gate_" + k, 0.0)) for k in ("x", "y", "z", "yaw")))
    stochastic = _bool("stochastic", get("stochastic", d.stochastic))
    seed = _int("seed", get("seed", d.seed))
    sim_config = get("sim_config", "")
    if sim_config is None:
        sim_config = ""
    if not isinstance(sim_config, str):
        raise ParamError("~sim_config must be a path (string), got %r" % (sim_config,))
    sim_config = os.path.expanduser(sim_config.strip())
    config = SimConfig()
    if sim_config:
        if not os.path.isfile(sim_config):
            raise ParamError("~sim_config: no such file %r" % sim_config)
        try:
            config = SimConfig.from_yaml(sim_config)
        except Exception as e:  # yaml errors, unknown keys, validation
            raise ParamError("~sim_config %r is not a valid gate_sim config: %s" % (sim_config, e))
    config = SimConfig.from_dict({"stochastic": stochastic}, base=config)
    publish_clock = _bool("publish_clock", get("publish_clock", d.publish_clock))
    frame_id = get("frame_id", d.frame_id)
    if not isinstance(frame_id, str) or not frame_id:
        raise ParamError("~frame_id must be a non-empty string, got %r" % (frame_id,))
    return NodeParams(mode, body, gate, stochastic, seed, sim_config, publish_clock, frame_id, config)


# -- the node --------------------------------------------------------------------------------------


class _Throttle:
    """At most one call per ``period_s`` wall seconds (sim time may stand still)."""

    def __init__(self, period_s):
        self.period_s = period_s
        self._next = 0.0
        self.suppressed = 0

    def ready(self):
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.period_s
            return True
        self.suppressed += 1
        return False


class GateSimNode:
    """Lockstep gate_sim node over one :class:`GateFlightEnv` (see the module doc).

    Create it after ``rospy.init_node``; :meth:`start` advertises the topics and the service and
    begins the first episode (seeded with ``params.seed``).
    """

    def __init__(self, params: NodeParams):
        from .env import GateFlightEnv

        self.params = params
        self.gate = params.gate
        self.config = params.config
        self.env = GateFlightEnv(config=self.config)
        self._lock = threading.Lock()
        self._ts_ns = int(round(self.config.ts_s * 1e9))
        self._tick = 0  # sim time = tick * Ts
        self._holding = True
        self._state = np.zeros(spec.STATE_DIM)
        self._steps = 0
        self._return = 0.0
        self._tau = np.zeros(4)
        self._nan_warn = _Throttle(2.0)
        self.commands = 0  #: commands received (also while holding)
        self.episodes = 0  #: episodes finished
        self._started = False

    # -- ROS wiring --------------------------------------------------------------------------------
    def start(self):
        import warnings

        import rospy
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from rosgraph_msgs.msg import Clock

        from .msg import EpisodeOutcome
        from .srv import Reset, ResetResponse

        self._rospy = rospy
        self._clock_msg = Clock()
        self._pose_msg = PoseStamped()
        self._twist_msg = TwistStamped()
        with warnings.catch_warnings():
            # queue_size=None: synchronous publishing from the callback thread, the lowest
            # latency for lockstep (rospy warns about it)
            warnings.simplefilter("ignore", SyntaxWarning)
            self._pose_pub = rospy.Publisher(self.params.pose_topic, PoseStamped, queue_size=None,
                                             tcp_nodelay=True)
            self._vel_pub = rospy.Publisher(VELOCITY_TOPIC, TwistStamped, queue_size=None,
                                            tcp_nodelay=True)
            # /clock without tcp_nodelay: Nagle batches it, so its subscribers (every node of a
            # sim-time graph, this one included) wake up far less often than once per step;
            # nobody pairs on /clock (pose and velocity carry the stamps)
            self._clock_pub = (rospy.Publisher(CLOCK_TOPIC, Clock, queue_size=None)
                               if self.params.publish_clock else None)
        self._outcome_pub = rospy.Publisher("~outcome", EpisodeOutcome, queue_size=10, tcp_nodelay=True)
        self._outcome_cls = EpisodeOutcome
        self._response_cls = ResetResponse
        with self._lock:
            self._begin(self.params.seed if self.params.seed >= 0 else None, None)
        self._service = rospy.Service("~reset", Reset, self._on_reset)
        self._sub = rospy.Subscriber(CMD_TOPIC, TwistStamped, self._on_cmd, queue_size=10,
                                     tcp_nodelay=True)
        self._started = True
        rospy.loginfo(
            "gate_sim lockstep: body %s (pose %s), gate at (%.3f, %.3f, %.3f) m yaw %.3f rad, %s, "
            "seed %d%s, Ts %.3f s", self.params.body, self.params.pose_topic, self.gate.x,
            self.gate.y, self.gate.z, self.gate.yaw,
            "stochastic" if self.config.stochastic else "deterministic", self.params.seed,
            ", sim_config %s" % self.params.sim_config if self.params.sim_config else "",
            self.config.ts_s)
        return self

    def shutdown(self):
        if not self._started:
            return
        self._sub.unregister()
        self._service.shutdown("gate_sim node shutting down")
        for pub in (self._pose_pub, self._vel_pub, self._clock_pub, self._outcome_pub):
            if pub is not None:
                pub.unregister()
        self._started = False

    # -- time and publishing -----------------------------------------------------------------------
    def _advance_clock(self):
        self._tick += 1
        secs, nsecs = divmod(self._tick * self._ts_ns, 1000000000)
        stamp = self._rospy.Time(secs, nsecs)
        if self._clock_pub is not None:
            self._clock_msg.clock = stamp
            self._clock_pub.publish(self._clock_msg)
        return stamp

    def _publish_state(self, stamp):
        from .ros_conversions import gate_state_to_msgs

        gate_state_to_msgs(self._state, self.gate, stamp, self.params.frame_id,
                           self._pose_msg, self._twist_msg)
        self._pose_pub.publish(self._pose_msg)
        self._vel_pub.publish(self._twist_msg)

    @property
    def sim_time_ns(self):
        return self._tick * self._ts_ns

    # -- episode logic (call with the lock held) -------------------------------------------------
    def _begin(self, seed, state):
        opts = None if state is None else {"state": state}
        _, info = self.env.reset(seed=seed, options=opts)
        self._state = self.env.state
        self._tau = np.asarray(info["tau"], dtype=np.float64)
        self._steps = 0
        self._return = 0.0
        self._holding = False
        self._publish_state(self._advance_clock())

    def _step(self, command_world):
        stamp = self._advance_clock()
        if not self._holding:
            action = spec.unscale_command(frames.world_command_to_gate(command_world, self.gate))
            _, reward, terminated, truncated, info = self.env.step(action)
            self._state = self.env.state
            self._steps += 1
            self._return += reward
            if terminated or truncated:
                self._holding = True
                self.episodes += 1
                self._publish_state(stamp)
                self._publish_outcome(stamp, info["outcome"])
                return
        self._publish_state(stamp)

    def _publish_outcome(self, stamp, outcome):
        m = self._outcome_cls()
        m.header.stamp = stamp
        m.header.frame_id = self.params.frame_id
        m.outcome = outcome
        m.steps = self._steps
        m.episode_return = self._return
        m.final_state = self._state.tolist()
        self._outcome_pub.publish(m)

    # -- callbacks ---------------------------------------------------------------------------------
    def _on_cmd(self, msg):
        from .ros_conversions import twist_to_command

        cmd = twist_to_command(msg)
        if not np.isfinite(cmd).all():
            if self._nan_warn.ready():
                self._rospy.logwarn(
                    "gate_sim: non-finite command %s on %s treated as zero velocity "
                    "(%d more suppressed)", cmd.tolist(), CMD_TOPIC, self._nan_warn.suppressed)
                self._nan_warn.suppressed = 0
            cmd = np.zeros(4)
        with self._lock:
            self.commands += 1
            self._step(cmd)

    def _on_reset(self, req):
        state = None
        if req.use_state:
            state = np.asarray(req.state, dtype=np.float64)
            if state.shape != (spec.STATE_DIM,) or not np.isfinite(state).all():
                raise self._rospy.ServiceException(
                    "reset: state must be 8 finite values [x, y, z, yaw, vx, vy, vz, yaw_rate], "
                    "got %s" % state.tolist())
        seed = int(req.seed) if req.seed >= 0 else None
        with self._lock:
            self._begin(seed, state)
            out_state, tau = self._state.tolist(), self._tau.tolist()
        return self._response_cls(state=out_state, tau=tau)


# -- entry points ------------------------------------------------------------------------------------


def _fatal(msg):
    try:
        import rospy

        if rospy.core.is_initialized():
            rospy.logfatal(msg)
            return
    except ImportError:
        pass
    print("[gate_sim_node] FATAL: %s" % msg, file=sys.stderr, flush=True)


def read_mode(argv=None, node_name=NODE_NAME):
    """``~mode`` before ``rospy.init_node`` (the realtime node initialises itself).

    Looks at a ``_mode:=...`` argument, then the parameter server (the node's resolved name from
    ``__name:=``/``__ns:=``/``ROS_NAMESPACE``). Default ``lockstep``.
    :raises RuntimeError: if the master cannot be reached.
    """
    import rosgraph
    import rosgraph.names

    argv = sys.argv if argv is None else argv
    for arg in argv[1:]:
        if arg.startswith("_mode:="):
            return arg.split(":=", 1)[1]
    mappings = rosgraph.names.load_mappings(argv)
    name = mappings.get("__name", node_name)
    full = rosgraph.names.ns_join(rosgraph.names.get_ros_namespace(argv=argv), name)
    master = rosgraph.Master(full)
    try:
        key = rosgraph.names.ns_join(full, "mode")
        return master.getParam(key) if master.hasParam(key) else "lockstep"
    except Exception as e:  # socket errors, master errors
        raise RuntimeError("cannot read %s/mode from the ROS master at %s: %s"
                           % (full, rosgraph.get_master_uri(), e))


def run_lockstep(argv=None):
    """Start the lockstep node and spin until shutdown; returns the exit status."""
    import rospy

    rospy.init_node(NODE_NAME, argv=argv)
    try:
        params = read_params()
    except ParamError as e:
        rospy.logfatal("gate_sim: %s", e)
        return EXIT_BAD_PARAM
    if params.mode != "lockstep":
        rospy.logfatal("gate_sim: ~mode is %r; this entry point runs lockstep only", params.mode)
        return EXIT_BAD_PARAM
    node = GateSimNode(params).start()
    rospy.spin()
    node.shutdown()
    return 0


def main(argv=None):
    """Entry point of ``nodes/gate_sim_node``: dispatch on ``~mode``; returns the exit status."""
    argv = sys.argv if argv is None else argv
    try:
        mode = read_mode(argv)
    except RuntimeError as e:
        _fatal(str(e))
        return 1
    if mode == "lockstep":
        return run_lockstep(argv)
    if mode == "realtime":
        try:
            from gate_sim.realtime_node import main as realtime_main
        except ImportError as e:
            if getattr(e, "name", None) in ("gate_sim.realtime_node",):
                _fatal("~mode realtime: gate_sim.realtime_node is not available in this workspace "
                       "(%s); use ~mode lockstep" % e)
                return EXIT_BAD_PARAM
            raise
        status = realtime_main(argv)
        return 0 if status is None else status
    _fatal("~mode must be one of %s, got %r" % ("|".join(MODES), mode))
    return EXIT_BAD_PARAM
