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
"""
from __future__ import annotations

import sys
import threading
import time

import numpy as np

from ..core import frames, spec
from ..core.course_file import CourseError, course_from_dict, course_to_yaml
from ..core.course_rules import COURSE_RULES, PAPER_RULES
from ..core.course_source import parse_course_arg
from ..envs.course_env import GateCourseEnv
from .interface import (
    CLOCK_TOPIC,
    CMD_TOPIC,
    EXIT_BAD_PARAM,
    SIM_NODE_NAME,
    VELOCITY_TOPIC,
    ParamError,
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
        self._paper = parse_course_arg("paper", config=self.config)  # the single gate's course
        self._envs = {}  # rules -> (GateCourseEnv, diagonal of the largest volume it allows, m)
        self._sources = {}  # reset's course string -> CourseSource (parsed once)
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

    def _env_for(self, source, rules):
        """The env of ``rules``, (re)made when ``source`` has a larger flight volume than it
        allows."""
        env, extent = self._envs.get(rules, (None, 0.0))
        if env is None or source.max_extent_m > extent + 1e-9:
            env = GateCourseEnv(course=source, observation="gate", config=self.config,
                                rules=rules)
            self._envs[rules] = (env, source.max_extent_m)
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

    def _begin(self, seed, state, source=None):
        """A new episode of course ``source`` (None: the single gate) from ``state`` (course
        frame; None: the task's start)."""
        # the single gate: the paper course in the gate frame, the gate pose its origin; a course:
        # in the world frame
        source, rules, self._origin, self._named = (
            (self._paper, PAPER_RULES, self.gate, False) if source is None else
            (source, COURSE_RULES, frames.GatePose(), True))
        self.env = env = self._env_for(source, rules)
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
            self._begin(seed, state, source)
            out_state, tau = self._state.tolist(), self._tau.tolist()
            course, origin, named = self._course, self._origin, self._named
        gates = course.gate_array()  # in the world
        gates[:, 0:3] = frames.gate_to_world_position(gates[:, 0:3], origin)
        gates[:, 3] += origin.yaw
        return self._response_cls(state=out_state, tau=tau, course=course.name if named else "",
                                  course_yaml=self._yaml_of(course) if named else "",
                                  gates=gates.ravel().tolist())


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
    node = LockstepNode(params).start()
    rospy.spin()
    node.shutdown()
    return 0
