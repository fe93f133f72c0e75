"""The gate_sim node in lockstep mode: a :class:`gate_sim.course_env.GateCourseEnv` episode behind
ROS topics for training through :mod:`gate_td3.bridge_env` (``/use_sim_time`` true).

Each command advances sim time by one Ts, steps the env and publishes ``/clock``, pose and
velocity (one new stamp); a non-finite command counts as zero. An episode end publishes
``~outcome`` and holds the final state until ``~reset``. Parameters: :mod:`gate_sim.ros.sim_params`.

An episode is a course in its own frame plus the pose of that frame in the world (the origin):
the single gate ``~gate_*`` is the paper's one-gate course in the gate frame
(:func:`gate_sim.course.paper_course`, :data:`~gate_sim.course.PAPER_RULES`) with the gate pose
as origin; a race course (``~course``, or a reset whose ``course`` field names one; docs/course.md
"ROS") is in the world frame. The published pose is the origin's transform of the env's state,
a world command is turned through the origin into the target gate's normalised action; states in
the reset service and the outcome are the course frame's (the gate frame, or the world).

``~drones`` N > 1 (:class:`VecLockstepNode`): N drones in lockstep over one vectorised env, each
with these topics in its namespace ``drone_<i>``; one drone (the default) is :class:`LockstepNode`
on the names above.

The simulator model of an episode is the node's own (``~stochastic``, ``~sim_config``), or the
one its reset names (the ``sim_config`` field: SimConfig keys over the node's own; the trainer
sends its own there on every reset, gate_td3.backends), so a bridge trains on the model it asks
for.
"""
from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np

from ..core import frames, spec
from ..core.course_file import CourseError, course_from_dict, course_to_yaml
from ..core.course_rules import COURSE_RULES, PAPER_RULES
from ..core.course_source import parse_course_arg
from ..core.sim_config import SimConfig
from ..envs.course_env import GateCourseEnv
from .interface import (
    CLOCK_TOPIC,
    CMD_TOPIC,
    EXIT_BAD_PARAM,
    SIM_NODE_NAME,
    VELOCITY_TOPIC,
    ParamError,
    drone_ns,
    in_ns,
    private_getter,
)
from .sim_params import NodeParams, read_params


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


class LockstepNode:
    """Lockstep gate_sim node over one :class:`GateCourseEnv` episode (see the module doc).

    Create it after ``rospy.init_node``; :meth:`start` advertises the topics and the service and
    begins the first episode (seeded with ``params.seed``).
    """

    def __init__(self, params: NodeParams):
        self.params = params
        self.gate = params.gate
        self.config = params.config
        self._papers = {}  # reset's sim_config text -> the single gate's course of that model
        self._envs = {}  # (rules, sim_config text) -> (GateCourseEnv, diagonal of the largest
        # volume it allows, m)
        self._sources = {}  # reset's course string -> CourseSource (parsed once)
        self._configs = {"": self.config}  # reset's sim_config text -> SimConfig (parsed once)
        self._config_key = ""  #: the sim_config text of the current episode(s) ("": the node's)
        self.env = None  #: the current episode's GateCourseEnv
        self._course = None  # the current episode's Course
        #: the pose of its frame in the world; whether the messages name it (not the single gate)
        self._origin, self._named = self.gate, False
        self._course_yaml = {}  # id(Course) -> (Course, YAML text) of fixed courses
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

        from ..msg import EpisodeOutcome
        from ..srv import Reset, ResetResponse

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
        self._outcome_pub = rospy.Publisher("~outcome", EpisodeOutcome, queue_size=10,
                                            tcp_nodelay=True)
        self._outcome_cls = EpisodeOutcome
        self._response_cls = ResetResponse
        with self._lock:
            self._begin(self.params.seed if self.params.seed >= 0 else None, None,
                        self.params.course_source)
        self._service = rospy.Service("~reset", Reset, self._on_reset)
        self._sub = rospy.Subscriber(CMD_TOPIC, TwistStamped, self._on_cmd, queue_size=10,
                                     tcp_nodelay=True)
        self._started = True
        task = ("course %s" % self.params.course if self.params.course else
                "gate at (%.3f, %.3f, %.3f) m yaw %.3f rad"
                % (self.gate.x, self.gate.y, self.gate.z, self.gate.yaw))
        rospy.loginfo(
            "gate_sim lockstep: body %s (pose %s), %s, %s, "
            "seed %d%s, Ts %.3f s", self.params.body, self.params.pose_topic, task,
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

        gate_state_to_msgs(self._state, self._origin, stamp, self.params.frame_id,
                           self._pose_msg, self._twist_msg)
        self._pose_pub.publish(self._pose_msg)
        self._vel_pub.publish(self._twist_msg)

    @property
    def sim_time_ns(self):
        return self._tick * self._ts_ns

    # -- episode logic (call with the lock held) -------------------------------------------------
    def course_source(self, text):
        """The :class:`gate_sim.course.CourseSource` of a reset's ``course`` field: "" is the
        node's own (``~course``; None for the single gate), else a shipped name, a course file,
        ``random:N`` or a course file's YAML text. :raises CourseError: a bad course."""
        text = (text or "").strip()
        if not text:
            return self.params.course_source
        src = self._sources.get(text)
        if src is None:
            if "\n" in text:  # a course file's text
                import yaml

                try:
                    data = yaml.safe_load(text)
                except yaml.YAMLError as e:
                    raise CourseError("<reset course text>: invalid YAML: %s" % e)
                src = parse_course_arg(course_from_dict(data, source="<reset course text>"))
            else:
                src = parse_course_arg(text)
            if len(self._sources) > 256:  # many different course texts: forget the old ones
                self._sources.clear()
            self._sources[text] = src
        return src

    def sim_config_of(self, text):
        """``(key, SimConfig)`` of a reset's ``sim_config`` field: "" is the node's own
        (``~stochastic``, ``~sim_config``), else a YAML (or JSON) mapping of SimConfig keys laid
        over it. :raises ValueError: a bad one (naming the key), or one whose ``ts_s`` is not
        the node's (its clock's period)."""
        key = (text or "").strip()
        config = self._configs.get(key)
        if config is None:
            import yaml

            try:
                data = yaml.safe_load(key)
            except yaml.YAMLError as e:
                raise ValueError("invalid YAML: %s" % e)
            if not isinstance(data, dict):
                raise ValueError("expected a mapping of gate_sim config keys, got %r" % (data,))
            try:
                config = SimConfig.from_dict(data, base=self.config)
            except TypeError as e:
                raise ValueError(str(e))
            if config.ts_s != self.config.ts_s:
                raise ValueError("ts_s %g s is not the node's %g s (its clock's period: set the "
                                 "node's ~sim_config)" % (config.ts_s, self.config.ts_s))
            if len(self._configs) > 16:  # many different models: forget all but the current
                cur = self._config_key
                self._configs = {k: v for k, v in self._configs.items() if k in ("", cur)}
                self._envs = {k: v for k, v in self._envs.items() if k[1] == cur}
                self._papers = {k: v for k, v in self._papers.items() if k == cur}
                if hasattr(self, "_vecs"):
                    self._vecs = {k: v for k, v in self._vecs.items() if k[1] == cur}
            self._configs[key] = config
        return key, config

    def paper_course(self, key):
        """The single gate's course (the paper's) under the model of sim_config text ``key``."""
        src = self._papers.get(key)
        if src is None:
            src = self._papers[key] = parse_course_arg("paper", config=self._configs[key])
        return src

    def _env_for(self, source, rules, key=""):
        """The env of ``rules`` and the model of sim_config text ``key``, (re)made when
        ``source`` has a larger flight volume than it allows."""
        env, extent = self._envs.get((rules, key), (None, 0.0))
        if env is None or source.max_extent_m > extent + 1e-9:
            env = GateCourseEnv(course=source, observation="gate", config=self._configs[key],
                                rules=rules)
            self._envs[(rules, key)] = (env, source.max_extent_m)
        return env

    def _yaml_of(self, course):
        hit = self._course_yaml.get(id(course))
        if hit is not None and hit[0] is course:
            return hit[1]
        text = course_to_yaml(course)
        if len(self._course_yaml) > 64:
            self._course_yaml.clear()
        self._course_yaml[id(course)] = (course, text)
        return text

    def _begin(self, seed, state, source=None, key=""):
        """A new episode of course ``source`` (None: the single gate) from ``state`` (course
        frame; None: the task's start) on the model of sim_config text ``key``
        (:meth:`sim_config_of`)."""
        # the single gate: the paper course in the gate frame, the gate pose its origin; a course:
        # in the world frame
        source, rules, self._origin, self._named = (
            (self.paper_course(key), PAPER_RULES, self.gate, False) if source is None else
            (source, COURSE_RULES, frames.GatePose(), True))
        self.env = env = self._env_for(source, rules, key)
        self._config_key = key
        opts = {"course": source}
        if state is not None:
            opts["state"] = state
        _, info = env.reset(seed=seed, options=opts)
        self._course = env.course
        self._state = env.state
        self._tau = np.asarray(info["tau"], dtype=np.float64)
        self._steps = 0
        self._return = 0.0
        self._holding = False
        self._publish_state(self._advance_clock())

    def _step(self, command_world):
        stamp = self._advance_clock()
        if not self._holding:
            env = self.env
            # the world command in the course frame, then in the target gate's (the env turns
            # it back)
            command = frames.world_command_to_gate(command_world, self._origin)
            action = spec.unscale_command(frames.world_command_to_gate(
                command, self._course.gate(env.target)))
            _, reward, terminated, truncated, info = env.step(action)
            self._state = env.state
            self._steps += 1
            self._return += reward
            if terminated or truncated:
                self._holding = True
                self.episodes += 1
                self._publish_state(stamp)
                self._publish_outcome(stamp, info)
                return
        self._publish_state(stamp)

    def _reset_config(self, req):
        """The sim_config key of reset request ``req`` (ServiceException for a bad one; call
        with the lock held)."""
        try:
            return self.sim_config_of(getattr(req, "sim_config", ""))[0]
        except ValueError as e:
            raise self._rospy.ServiceException("reset: sim_config: %s" % e)

    def _publish_outcome(self, stamp, info):
        m = self._outcome_cls()
        m.header.stamp = stamp
        m.header.frame_id = self.params.frame_id
        m.outcome = info["outcome"]
        m.steps = self._steps
        m.episode_return = self._return
        m.final_state = self._state.tolist()
        named = self._named  # the single gate: course "" and target 0
        m.course = self._course.name if named else ""
        m.target_gate = int(info["target"]) if named else 0
        m.gates_passed = int(info["gates_passed"])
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
        try:
            source = self.course_source(req.course)
        except CourseError as e:
            raise self._rospy.ServiceException("reset: course %r: %s" % (req.course, e))
        with self._lock:
            key = self._reset_config(req)
            self._begin(seed, state, source, key)
            out_state, tau = self._state.tolist(), self._tau.tolist()
            course, origin, named = self._course, self._origin, self._named
        gates = course.gate_array()  # in the world
        gates[:, 0:3] = frames.gate_to_world_position(gates[:, 0:3], origin)
        gates[:, 3] += origin.yaw
        return self._response_cls(state=out_state, tau=tau, course=course.name if named else "",
                                  course_yaml=self._yaml_of(course) if named else "",
                                  gates=gates.ravel().tolist())


class VecLockstepNode(LockstepNode):
    """``~drones`` = N > 1 drones in lockstep over one vectorised env
    (:class:`gate_sim.envs.course_vec_env.VecGateCourse`, the local backend's; ``autoreset``
    off: a finished drone holds its final state until its reset).

    Drone ``i`` has the single vehicle's topics in namespace ``drone_<i>``
    (:func:`gate_sim.ros.interface.drone_ns`, :func:`~gate_sim.ros.interface.in_ns`): its command
    on ``/drone_<i>/mavros/setpoint_velocity/cmd_vel``, its pose and velocity on
    ``/drone_<i>/vrpn_client_node/<body>/pose`` and ``/drone_<i>/mavros/local_position/
    velocity_local``, its episode ends on ``~drone_<i>/outcome`` and its reset
    ``~drone_<i>/reset``; ``~reset`` resets all drones (its answer is drone 0's). One publisher
    and one subscriber per drone and topic, messages made once, ``tcp_nodelay``.

    The clock advances once every drone's command of the period has arrived (a second command of
    a drone in the same period replaces its first); then all N step at once and all N poses and
    velocities go out with the new stamp. A period whose commands are still missing
    ``~drone_timeout`` s after its first one is reported, naming the drones (rosout error and
    ``~fault``, ``std_msgs/String``); the period waits on. A reset advances the clock and
    publishes the drones it reset.

    Seeds as the local backend's: a reset of all with seed ``s`` >= 0 (and the start-up, with
    ``~seed``) starts drone ``i``'s generator from ``s + i``; a drone's reset with seed ``s`` >= 0
    from ``s``; seed < 0 lets each generator go on (the same-step autoreset's episodes).
    """

    def __init__(self, params: NodeParams):
        super().__init__(params)
        self.n = n = int(params.drones)
        self.namespaces = [drone_ns(i) for i in range(n)]
        self._vecs = {}  # (rules, sim_config text) -> the vectorised env of that task and model
        self.vec = None  #: the current VecGateCourse (the single gate: VecGateFlight)
        self._cmds = [(0.0, 0.0, 0.0, 0.0)] * n  # the period's world commands (floats)
        self._have = np.zeros(n, dtype=bool)
        self._count = 0  # commands of the current period received
        self._first_t = None  # wall time of the period's first command
        self._reported = False
        self._actions = np.zeros((n, 4))
        self._stop = threading.Event()
        self.periods = 0  #: periods stepped
        self.repeated = 0  #: commands that replaced one of the same drone and period
        self.faults = []  #: texts of the missing-command reports

    # -- ROS wiring --------------------------------------------------------------------------------
    def start(self):
        import functools
        import warnings

        import rospy
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from ..msg import EpisodeOutcome
        from ..srv import Reset, ResetResponse

        self._rospy = rospy
        n = self.n
        self._clock_msg = Clock()
        self._pose_msgs = [PoseStamped() for _ in range(n)]
        self._twist_msgs = [TwistStamped() for _ in range(n)]
        self.cmd_topics = [in_ns(ns, CMD_TOPIC) for ns in self.namespaces]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)  # queue_size=None, as one drone's
            self._pose_pubs = [rospy.Publisher(in_ns(ns, self.params.pose_topic), PoseStamped,
                                               queue_size=None, tcp_nodelay=True)
                               for ns in self.namespaces]
            self._vel_pubs = [rospy.Publisher(in_ns(ns, VELOCITY_TOPIC), TwistStamped,
                                              queue_size=None, tcp_nodelay=True)
                              for ns in self.namespaces]
            self._clock_pub = (rospy.Publisher(CLOCK_TOPIC, Clock, queue_size=None)
                               if self.params.publish_clock else None)
        self._outcome_pubs = [rospy.Publisher(in_ns(ns, "~outcome"), EpisodeOutcome,
                                              queue_size=10, tcp_nodelay=True)
                              for ns in self.namespaces]
        self._fault_pub = rospy.Publisher("~fault", String, queue_size=10, latch=True)
        self._fault_cls = String
        from std_msgs.msg import Float64MultiArray

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)
            self._states_pub = rospy.Publisher("~states", Float64MultiArray, queue_size=None,
                                               tcp_nodelay=True)
        self._states_msg = Float64MultiArray()
        self._outcome_cls = EpisodeOutcome
        self._response_cls = ResetResponse
        with self._lock:
            self._begin_all(self.params.seed if self.params.seed >= 0 else None, None,
                            self.params.course_source)
        self._services = [rospy.Service("~reset", Reset, self._on_reset)] + [
            rospy.Service(in_ns(ns, "~reset"), Reset, functools.partial(self._on_reset_drone, i))
            for i, ns in enumerate(self.namespaces)]
        self._subs = [rospy.Subscriber(topic, TwistStamped, self._on_drone_cmd, callback_args=i,
                                       queue_size=10, tcp_nodelay=True)
                      for i, topic in enumerate(self.cmd_topics)]
        self._subs.append(rospy.Subscriber("~commands", Float64MultiArray, self._on_batch_cmd,
                                           queue_size=10, tcp_nodelay=True))
        self._watchdog = threading.Thread(target=self._watch, name="gate_sim_drones",
                                          daemon=True)
        self._watchdog.start()
        self._started = True
        task = ("course %s" % self.params.course if self.params.course else
                "gate at (%.3f, %.3f, %.3f) m yaw %.3f rad"
                % (self.gate.x, self.gate.y, self.gate.z, self.gate.yaw))
        rospy.loginfo(
            "gate_sim lockstep: %d drones (/drone_0 .. /drone_%d, pose %s), %s, %s, seed %d "
            "(drone i: seed + i)%s, Ts %.3f s", n, n - 1, self.params.pose_topic, task,
            "stochastic" if self.config.stochastic else "deterministic", self.params.seed,
            ", sim_config %s" % self.params.sim_config if self.params.sim_config else "",
            self.config.ts_s)
        return self

    def shutdown(self):
        if not self._started:
            return
        self._stop.set()
        for sub in self._subs:
            sub.unregister()
        for srv in self._services:
            srv.shutdown("gate_sim node shutting down")
        for pub in self._pose_pubs + self._vel_pubs + self._outcome_pubs + [
                self._clock_pub, self._fault_pub, self._states_pub]:
            if pub is not None:
                pub.unregister()
        self._started = False

    # -- episodes (call with the lock held) ------------------------------------------------------
    def _vec_for(self, source, key=""):
        """The vectorised env of the single gate (``source`` None) or of a course, on the model
        of sim_config text ``key``."""
        from ..envs.course_vec_env import VecGateCourse, VecGateFlight

        rules = PAPER_RULES if source is None else COURSE_RULES
        env = self._vecs.get((rules, key))
        if env is None:
            config = self._configs[key]
            env = (VecGateFlight(self.n, config=config, autoreset=False) if source is None
                   else VecGateCourse(self.n, course=source, observation="gate",
                                      config=config, autoreset=False))
            self._vecs[(rules, key)] = env
        return env

    def _task(self, source, key=""):
        """``(course source, origin, named)`` of a reset's course (None: the single gate)."""
        return ((self.paper_course(key), self.gate, False) if source is None else
                (source, frames.GatePose(), True))

    def _begin_all(self, seed, state, source=None, key=""):
        """New episodes for all drones (drone i seeded ``seed + i``; None: generators go on) of
        course ``source`` (None: the single gate), from ``state`` (course frame; None: the
        task's start), on the model of sim_config text ``key``."""
        src, self._origin, self._named = self._task(source, key)
        self.vec = env = self._vec_for(source, key)
        self._config_key = key
        opts = {"course": src}
        if state is not None:
            opts["state"] = np.tile(state, (self.n, 1))
        env.reset(seed=seed, options=opts)
        self._have[:] = False
        self._count, self._first_t, self._reported = 0, None, False
        self._publish_all(self._advance_clock())

    def _begin_drone(self, i, seed, state, source, key=""):
        """A new episode for drone ``i`` (seed None: its generator goes on). :raises CourseError:
        the course needs the other rules (single gate / course) than the drones fly now, or
        the sim_config text ``key`` names another model than theirs."""
        if (source is None) != (self.vec.rules is PAPER_RULES):
            raise CourseError("the drones fly %s: a reset of one drone cannot switch to %s; "
                              "reset all drones (%s/reset) with that course first"
                              % ("the single gate" if source is not None else "a course",
                                 "a course" if source is not None else "the single gate",
                                 self._rospy.get_name()))
        if key != self._config_key:
            raise CourseError("a reset of one drone cannot change the drones' simulator model "
                              "(sim_config); reset all drones (%s/reset) with that sim_config "
                              "first" % self._rospy.get_name())
        src = self._task(source, key)[0]
        self.vec.reset_drones([i], seeds=[seed], course=src,
                              states=None if state is None else state[None, :])
        if self._have[i]:  # a command of the old episode: not this one's
            self._have[i] = False
            self._count -= 1
        self._publish_drone(i, self._advance_clock())

    def _world_rows(self, idx=None):
        """World ``[x, y, z, qz, qw, vx, vy, vz, yaw_rate]`` (lists) of drones ``idx`` (None:
        all): :func:`gate_sim.ros.ros_conversions.gate_state_to_msgs`' transform for all at
        once."""
        S = self.vec.world_state if idx is None else self.vec.world_state[idx]
        o = self._origin
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        out = np.empty((S.shape[0], 9))
        out[:, 0] = c * S[:, 0] - s * S[:, 1] + o.x
        out[:, 1] = s * S[:, 0] + c * S[:, 1] + o.y
        out[:, 2] = S[:, 2] + o.z
        half = 0.5 * spec.wrap_angle(S[:, 3] + o.yaw)
        out[:, 3], out[:, 4] = np.sin(half), np.cos(half)
        out[:, 5] = c * S[:, 4] - s * S[:, 5]
        out[:, 6] = s * S[:, 4] + c * S[:, 5]
        out[:, 7], out[:, 8] = S[:, 6], S[:, 7]
        return out.tolist()

    def _publish_drone(self, i, stamp, row=None):
        """Drone ``i``'s pose and velocity at ``stamp`` (``row``: its :meth:`_world_rows`)."""
        x, y, z, qz, qw, vx, vy, vz, wz = self._world_rows([i])[0] if row is None else row
        frame_id = self.params.frame_id
        pose, twist = self._pose_msgs[i], self._twist_msgs[i]
        pose.header.stamp = stamp
        pose.header.frame_id = frame_id
        p, q = pose.pose.position, pose.pose.orientation
        p.x, p.y, p.z = x, y, z
        q.x, q.y, q.z, q.w = 0.0, 0.0, qz, qw
        twist.header.stamp = stamp
        twist.header.frame_id = frame_id
        lin, ang = twist.twist.linear, twist.twist.angular
        lin.x, lin.y, lin.z = vx, vy, vz
        ang.x, ang.y, ang.z = 0.0, 0.0, wz
        self._pose_pubs[i].publish(pose)
        self._vel_pubs[i].publish(twist)

    def _publish_all(self, stamp, first=()):
        """Every drone's pose and velocity at ``stamp`` (the drones ``first`` first)."""
        rows = self._world_rows()
        for i in first:
            self._publish_drone(i, stamp, rows[i])
        skip = set(first)
        for i, row in enumerate(rows):
            if i not in skip:
                self._publish_drone(i, stamp, row)

    def _step_all(self):
        """One period of every drone with the commands received (a finished drone holds); then
        ``~states`` (all drones at once) and every drone's pose and velocity."""
        self._have[:] = False
        self._count, self._first_t, self._reported = 0, None, False
        self.periods += 1
        stamp = self._advance_clock()
        env = self.vec
        done, info, courses = [], None, None
        if env.active.any():
            # the world commands in the course frame, then in each target gate's frame
            # (frames.world_command_to_gate twice, for all drones at once), normalised
            C = np.array(self._cmds, dtype=np.float64)
            o = self._origin
            c, s = math.cos(o.yaw), math.sin(o.yaw)
            x, y = c * C[:, 0] + s * C[:, 1], -s * C[:, 0] + c * C[:, 1]
            T = env.target_table
            tc, ts = T[4], T[5]
            act = self._actions
            act[:, 0], act[:, 1] = tc * x + ts * y, -ts * x + tc * y
            act[:, 2:4] = C[:, 2:4]
            act /= spec.ACTION_SCALE
            np.clip(act, -1.0, 1.0, out=act)
            act[~env.active] = 0.0
            courses = env.courses
            _, _, _, _, info = env.step(act)
            if "done_index" in info:
                done = info["done_index"].tolist()
        if self._states_pub.get_num_connections():
            m = self._states_msg
            m.data = [float(self._tick)] + env.world_state.ravel().tolist()
            self._states_pub.publish(m)
        self._publish_all(stamp, first=done)
        for i in done:
            self._publish_drone_outcome(i, stamp, info, courses[i])
            self.episodes += 1

    def _publish_drone_outcome(self, i, stamp, info, course):
        env = self.vec
        m = self._outcome_cls()
        m.header.stamp = stamp
        m.header.frame_id = self.params.frame_id
        m.outcome = env.rules.outcome_names[int(info["outcome"][i])]
        m.steps = int(env.steps[i])
        m.episode_return = float(env.episode_return[i])
        m.final_state = env.world_state[i].tolist()
        named = self._named  # the single gate: course "" and target 0
        m.course = course.name if named else ""
        m.target_gate = int(info["target"][i]) if named else 0
        m.gates_passed = int(info["gates_passed"][i])
        self._outcome_pubs[i].publish(m)

    # -- callbacks ---------------------------------------------------------------------------------
    def _on_drone_cmd(self, msg, i):
        tw = msg.twist
        v = tw.linear
        cmd = (v.x, v.y, v.z, tw.angular.z)
        fin = math.isfinite
        if not (fin(cmd[0]) and fin(cmd[1]) and fin(cmd[2]) and fin(cmd[3])):
            if self._nan_warn.ready():
                self._rospy.logwarn(
                    "gate_sim: non-finite command %s on %s treated as zero velocity "
                    "(%d more suppressed)", list(cmd), self.cmd_topics[i],
                    self._nan_warn.suppressed)
                self._nan_warn.suppressed = 0
            cmd = (0.0, 0.0, 0.0, 0.0)
        with self._lock:
            self.commands += 1
            self._cmds[i] = cmd
            if self._have[i]:
                self.repeated += 1
                return
            self._have[i] = True
            self._count += 1
            if self._count == 1:
                self._first_t = time.monotonic()
            if self._count == self.n:
                self._step_all()

    def _on_batch_cmd(self, msg):
        """``~commands``: every drone's world command of the period in one message (N x 4,
        row by row, as on the per-drone topics); the period then steps at once."""
        data = msg.data
        if len(data) != 4 * self.n:
            if self._nan_warn.ready():
                self._rospy.logwarn("gate_sim: ~commands needs %d values (%d drones x [vx, vy, "
                                    "vz, yaw_rate]), got %d: ignored", 4 * self.n, self.n,
                                    len(data))
            return
        rows = [tuple(data[k:k + 4]) for k in range(0, 4 * self.n, 4)]
        fin = math.isfinite
        for i, r in enumerate(rows):
            if not (fin(r[0]) and fin(r[1]) and fin(r[2]) and fin(r[3])):
                rows[i] = (0.0, 0.0, 0.0, 0.0)
                if self._nan_warn.ready():
                    self._rospy.logwarn("gate_sim: non-finite command %s of %s on ~commands "
                                        "treated as zero velocity", list(r), self.namespaces[i])
        with self._lock:
            self.commands += self.n
            self._cmds = rows
            self._have[:] = True
            self._count = self.n
            self._step_all()

    def missing_drones(self):
        """Indices of the drones whose command of the current period has not arrived (none
        while no period has begun)."""
        with self._lock:
            return [] if not self._count else np.flatnonzero(~self._have).tolist()

    def _watch(self):
        """Report a period still missing commands ``~drone_timeout`` s after its first."""
        limit = float(self.params.drone_timeout)
        while not self._stop.wait(min(0.1, limit / 4.0)):
            text = None
            with self._lock:
                if (self._count and not self._reported
                        and time.monotonic() - self._first_t > limit):
                    self._reported = True
                    missing = np.flatnonzero(~self._have).tolist()
                    text = ("gate_sim: no command from %s within %.1f s of the period's first "
                            "(%d of %d drones sent theirs; sim time %.3f s): the clock waits "
                            "(on %s)" % (
                                ", ".join(self.namespaces[i] for i in missing), limit,
                                self._count, self.n, self.sim_time_ns * 1e-9,
                                ", ".join(self.cmd_topics[i] for i in missing[:4])
                                + (" ..." if len(missing) > 4 else "")))
                    self.faults.append(text)
            if text is not None:
                self._rospy.logerr(text)
                self._fault_pub.publish(self._fault_cls(data=text))

    def _reset_request(self, req):
        """``(seed or None, state or None, course source)`` of a reset request (ServiceException
        for a bad one)."""
        state = None
        if req.use_state:
            state = np.asarray(req.state, dtype=np.float64)
            if state.shape != (spec.STATE_DIM,) or not np.isfinite(state).all():
                raise self._rospy.ServiceException(
                    "reset: state must be 8 finite values [x, y, z, yaw, vx, vy, vz, yaw_rate], "
                    "got %s" % state.tolist())
        try:
            source = self.course_source(req.course)
        except CourseError as e:
            raise self._rospy.ServiceException("reset: course %r: %s" % (req.course, e))
        return (int(req.seed) if req.seed >= 0 else None), state, source

    def _response(self, i):
        env = self.vec
        course, origin, named = env.courses[i], self._origin, self._named
        gates = course.gate_array()  # in the world
        gates[:, 0:3] = frames.gate_to_world_position(gates[:, 0:3], origin)
        gates[:, 3] += origin.yaw
        return self._response_cls(state=env.world_state[i].tolist(), tau=env.tau[i].tolist(),
                                  course=course.name if named else "",
                                  course_yaml=self._yaml_of(course) if named else "",
                                  gates=gates.ravel().tolist())

    def _on_reset(self, req):
        seed, state, source = self._reset_request(req)
        with self._lock:
            self._begin_all(seed, state, source, self._reset_config(req))
            return self._response(0)

    def _on_reset_drone(self, i, req):
        seed, state, source = self._reset_request(req)
        with self._lock:
            key = self._reset_config(req)
            try:
                self._begin_drone(i, seed, state, source, key)
            except CourseError as e:
                raise self._rospy.ServiceException("reset %s: %s" % (self.namespaces[i], e))
            return self._response(i)


def main(argv=None):
    """Run the lockstep node until shutdown (``nodes/gate_sim_node``, ``~mode: lockstep``);
    returns the exit status."""
    import rospy

    rospy.init_node(SIM_NODE_NAME, argv=sys.argv if argv is None else argv)
    try:
        params = read_params(private_getter())
    except ParamError as e:
        rospy.logfatal("gate_sim: %s", e)
        return EXIT_BAD_PARAM
    if params.mode != "lockstep":
        rospy.logfatal("gate_sim: ~mode is %r; this entry point runs lockstep only", params.mode)
        return EXIT_BAD_PARAM
    node = (LockstepNode(params) if params.drones == 1 else VecLockstepNode(params)).start()
    rospy.spin()
    node.shutdown()
    return 0
