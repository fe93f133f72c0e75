"""Training through ROS: a gymnasium env over the lockstep gate_sim node's topics, the same
interface the flight node uses (:class:`GateBridgeEnv`; docs/training.md "Backends").

Nothing waits forever: a missing master, service or topic, or a node that does not answer within
``timeout_s``, raises :class:`BridgeTimeout` naming what is missing.

One task model (as the node's): a course in its own frame plus the pose of that frame in the
world (the origin). The single gate is the paper's one-gate course in the gate frame
(:func:`gate_sim.course.paper_course`, :data:`~gate_sim.course.PAPER_RULES`, no progress term)
with the gate pose as origin; a race course (``course=``, docs/course.md "ROS") is in the world
frame and each reset asks the node for it (the reset service's ``course`` field). The
observation (8, 12 or 16 values, ``observation=``: :func:`gate_sim.core.course_obs.observe_one` of
the course the node reports, so ``"gate+next+passed"``'s passed gate is that course's; for the
paper's course the gate-frame state),
reward, rules and timeout are :func:`gate_sim.course.period_one`'s on the pose turned into the
course frame; on a course ``info`` carries ``target``, ``gates_passed``, ``passed`` like
:class:`gate_sim.envs.course_env.GateCourseEnv`.
"""
from __future__ import annotations

import concurrent.futures
import math
import threading
import time

import gymnasium as gym
import numpy as np

from gate_sim.core import course_file, course_obs, course_rules, course_source, frames, spec
from gate_sim.core.episode import check_action, check_state
from gate_sim.core.frames import GatePose
from gate_sim.core.reward import NONE, apply_timeout, episode_end
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.env import observation_space
from gate_sim.ros.interface import (
    CMD_TOPIC,
    SIM_NODE_NAME,
    VELOCITY_TOPIC,
    WORLD_FRAME,
    in_ns,
    pose_topic,
)

#: Default name of the gate_sim node (its service is ``<node>/reset``).
DEFAULT_NODE = "/" + SIM_NODE_NAME
DEFAULT_TIMEOUT_S = 5.0


def course_period(course, prev_state, state, target, steps_since_pass, max_steps,
                  progress_weight=course_rules.PROGRESS_WEIGHT_PER_M,
                  rules=course_rules.COURSE_RULES):
    """One period of an episode from two course-frame states (8,), as
    :class:`gate_sim.course_vec_env.VecGateCourse` steps it (:func:`gate_sim.course.period_one`),
    then the timeout after ``max_steps`` periods without a pass.

    :return: ``(reward, outcome code, passed, steps_since_pass after the period)``.
    """
    return _period(course, prev_state, state, target, steps_since_pass, max_steps,
                   progress_weight, rules)[:4]


def _period(course, prev_state, state, target, steps_since_pass, max_steps, progress_weight,
            rules):
    """:func:`course_period`, plus the state's first five observation values in the frame of
    the target the period started with (:func:`gate_sim.core.course_rules.period_tables`)."""
    p = prev_state
    reward, outcome, passed, frame = course_rules.period_tables(
        course_rules.course_tables(course), float(p[0]), float(p[1]), float(p[2]), state,
        int(target),
        rules, progress_weight)
    since = 0 if passed else int(steps_since_pass) + 1
    return reward, int(apply_timeout(outcome, since, int(max_steps))), bool(passed), since, frame


def course_frame_state(world, origin):
    """A world state (8,) in the course frame whose pose in the world is ``origin``; the yaw is
    not wrapped (the course rules and observation wrap it), so an identity origin changes no
    bit."""
    s = np.empty(spec.STATE_DIM)
    s[0:3] = frames.world_to_gate_position(world[0:3], origin)
    s[3] = world[3] - origin.yaw
    s[4:7] = frames.world_to_gate_vector(world[4:7], origin)
    s[7] = world[7]
    return s


def world_state_from_frame(state, origin):
    """Inverse of :func:`course_frame_state`: a course-frame state (8,) in the world."""
    s = np.empty(spec.STATE_DIM)
    s[0:3] = frames.gate_to_world_position(state[0:3], origin)
    s[3] = state[3] + origin.yaw
    s[4:7] = frames.gate_to_world_vector(state[4:7], origin)
    s[7] = state[7]
    return s


def _executor():
    return concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="gate_bridge")


class BridgeTimeout(TimeoutError):
    """The gate_sim node, its service or one of its topics did not answer in time."""


class OutcomeMismatch(RuntimeError):
    """The bridge's Algorithm-1 outcome differs from the node's ``~outcome`` (``strict=True``)."""


def ensure_ros_node(name="gate_bridge"):
    """``rospy.init_node`` (anonymous, ``disable_signals=True``) unless already a node."""
    import rospy

    if not rospy.core.is_initialized():
        rospy.init_node(name, anonymous=True, disable_signals=True)
    return rospy


def wait_for_master(timeout_s):
    """Block up to ``timeout_s`` for the ROS master; :class:`BridgeTimeout` if unreachable."""
    import rosgraph

    deadline = time.monotonic() + timeout_s
    while True:
        if rosgraph.is_master_online():
            return
        if time.monotonic() >= deadline:
            raise BridgeTimeout("ROS master at %s not reachable within %.1f s (is roscore running?)"
                                % (rosgraph.get_master_uri(), timeout_s))
        time.sleep(0.05)


class GateBridgeEnv(gym.Env):
    """The gate task through a gate_sim node in lockstep mode (:mod:`gate_sim.ros.lockstep_node`).

    * ``step(action)``: the normalised action in the target gate's frame ->
      :func:`gate_sim.core.frames.action_to_world_command` (clipped, scaled, world ENU) -> one
      ``TwistStamped`` on ``CMD_TOPIC``; the answer is the next pose + velocity pair (same
      ``header.stamp``), turned into the float32 observation (the single gate: the gate-frame
      state).
    * Reward and outcome: :func:`course_period` on the course-frame states (the single gate:
      Algorithm 1); the node's ``~outcome`` is only cross-checked (:attr:`disagreements`; raised
      with ``strict=True``). Truncation after ``config.max_episode_steps`` without a pass;
      ``step`` after the end raises RuntimeError.
    * ``reset(seed=..., options={"state": [...]})`` calls ``<node>/reset`` with a seed drawn from
      ``np_random`` (``info["node_seed"]``: ``GateFlightEnv.reset(seed=...)`` gives the same
      episode). All waits use wall time (sim time stands still between commands).
    * ``rospy.init_node`` only if this process is not a node yet (:func:`ensure_ros_node`).

    :param gate_x, gate_y, gate_z, gate_yaw: gate pose in the world ENU frame (m, rad); must match
        the node's ``~gate_*`` parameters (:meth:`from_node_params` reads them).
    :param body: VRPN body name; the pose topic is ``/vrpn_client_node/<body>/pose``.
    :param node: the gate_sim node's name (``<node>/reset``, ``<node>/outcome``).
    :param config: :class:`SimConfig` of the episodes (bounds for the reward,
        ``max_episode_steps``); default ``SimConfig()``. With ``send_config`` every reset asks
        the node to fly it (the reset's ``sim_config``); else it should be the node's own.
    :param send_config: send ``config`` with every reset (the trainer does: its randomisation,
        latency and noise reach the node's episodes); False: the node's own model.
    :param timeout_s: wall seconds to wait for the master, service, topic connections and each
        answer of the node before raising :class:`BridgeTimeout`.
    :param strict: raise :class:`OutcomeMismatch` when the node's outcome disagrees.
    :param connect: connect in the constructor (fail fast); else at the first ``reset``.
    :param course: None (the single gate ``gate_*``), or the course of every episode: a
        :class:`gate_sim.course.Course`, a shipped name, a course file or ``"random:N"`` (the node
        draws a new random N-gate course from each reset's seed: reproducible). The gate pose is
        then unused; ``reset(options={"state": ...})`` takes a world state.
    :param observation: course mode: ``"gate"`` (8 values), ``"gate+next"`` (12) or
        ``"gate+next+passed"`` (16); the single gate: ``"gate"`` only.
    :param progress_weight: course mode: the reward's progress weight, 1/m.
    """

    metadata = {"render_modes": []}

    def __init__(self, gate_x=0.0, gate_y=0.0, gate_z=0.0, gate_yaw=0.0, body="drone",
                 node=DEFAULT_NODE, config=None, timeout_s=DEFAULT_TIMEOUT_S, strict=False,
                 connect=True, frame_id=WORLD_FRAME, course=None, observation="gate",
                 progress_weight=course_rules.PROGRESS_WEIGHT_PER_M, ns="",
                 per_drone_topics=True, send_config=False):
        #: the drone's namespace on a many-drone node (``drone_<i>``; "": the one drone's names)
        self.ns = str(ns)
        #: False: the many-drone bridge's batched option (no command, pose or velocity topic of
        #: this drone's own; :class:`GateBridgeVecEnv` sends and reads them for all drones)
        self.per_drone_topics = bool(per_drone_topics)
        self.gate = GatePose(float(gate_x), float(gate_y), float(gate_z), float(gate_yaw))
        self.body = str(body)
        self.node = "/" + str(node).strip("/")
        self.config = SimConfig() if config is None else config
        #: the reset's ``sim_config`` field: this config as one line of YAML, or "" (the
        #: node's own)
        self.config_request = config_text(self.config) if send_config else ""
        self.timeout_s = float(timeout_s)
        if not self.timeout_s > 0:
            raise ValueError("timeout_s must be > 0, got %r" % (timeout_s,))
        self.strict = bool(strict)
        self.frame_id = frame_id
        #: course mode: where each episode's course comes from (None: the single gate)
        self.course_source = None if course is None else course_source.parse_course_arg(course)
        self.layout = observation
        self.obs_names = course_obs.obs_layout_names(observation)
        if self.course_source is None and observation != "gate":
            raise ValueError("observation %r needs a course (the single-gate bridge gives the "
                             "paper's 8 values)" % (observation,))
        self.progress_weight = float(progress_weight)
        self.course = None  #: the current episode's Course (the single gate: the paper's)
        self.target = 0  #: the target gate's index
        self.gates_passed = 0
        self._since_pass = 0
        # the task. The single gate: the paper course in the gate frame (the gate pose is the
        # origin), Algorithm 1, its info keys; the node's answer "" is its single gate. A course:
        # in the world frame, asked for at each reset.
        src = self.course_source
        if src is None:
            paper = course_source.parse_course_arg("paper", config=self.config).fixed
            self.rules, self.origin = course_rules.PAPER_RULES, self.gate
            self._weight = self.rules.progress_weight
            self._course_request, self._courses, self._info_keys = "", {"": paper}, ()
            self.observation_space = observation_space(self.config)
        else:
            from gate_sim.envs.course_env import course_observation_space

            self.rules, self._weight = course_rules.COURSE_RULES, self.progress_weight
            self.origin = GatePose()  #: the course frame's pose in the world
            self._course_request = (course_file.course_to_yaml(src.fixed) if src.fixed is not None
                                    else src.label)
            self._courses = {}  # the node's course_yaml -> Course
            self._info_keys = ("target", "gates_passed", "n_gates", "course", "passed")
            self.observation_space = course_observation_space(len(self.obs_names),
                                                              src.max_extent_m)
        self._outcome_names = self.rules.outcome_names
        self.last_world = np.zeros(spec.STATE_DIM)  #: the last world state
        self._frame_state = np.zeros(spec.STATE_DIM)  # ... in the course frame
        self.action_space = gym.spaces.Box(-1.0, 1.0, (spec.ACTION_DIM,), np.float32)
        self.cmd_topic = in_ns(self.ns, CMD_TOPIC)
        self.pose_topic = in_ns(self.ns, pose_topic(self.body))
        self.velocity_topic = in_ns(self.ns, VELOCITY_TOPIC)
        private = self.node + ("/" + self.ns if self.ns else "")
        self.reset_service = private + "/reset"
        self.outcome_topic = private + "/outcome"
        self._max_steps = int(self.config.max_episode_steps)
        self._cond = threading.Condition()
        self._pose = self._vel = None
        self._pose_ns = self._vel_ns = -1
        self._last_ns = -1  # stamp of the last consumed pose/velocity pair
        # pose/velocity pairs (same stamp) received so far: counting arrivals rather than
        # comparing stamps keeps working when a restarted node starts its clock again at zero
        self._pairs = 0
        self._pose_cnt = self._vel_cnt = 0
        self._pair = None
        self._checked_ns = -1  # stamp up to which the bridge's outcomes are recorded
        self._steps = 0
        self._tau = np.zeros(4)
        self._needs_reset = True
        self._over = False
        self._connected = False
        self._pubs_subs = []
        self._executor = None
        self._proxy = None
        # outcome cross-check (node stamp ns -> outcome name)
        self._pending_bridge = {}
        self._pending_node = {}
        self.disagreements = 0
        #: float64 state of the last pair in the target gate's frame
        self.last_state = np.zeros(spec.STATE_DIM)
        if connect:
            self.connect()

    # -- construction from the node's parameters -------------------------------------------
    @classmethod
    def from_node_params(cls, node=DEFAULT_NODE, timeout_s=DEFAULT_TIMEOUT_S, **kwargs):
        """A bridge configured like the running gate_sim node ``node``: gate pose, body and its
        simulator config (``~stochastic``, ``~sim_config``), read from the parameter server;
        ``kwargs`` go over them."""
        kw = node_params_kwargs(node, timeout_s)
        kw.update(kwargs)
        return cls(node=node, timeout_s=timeout_s, **kw)

    # -- ROS plumbing --------------------------------------------------------------------------
    def connect(self):
        """Set up topics and the service; :class:`BridgeTimeout` if the node is not there."""
        if self._connected:
            return
        rospy = ensure_ros_node()
        from geometry_msgs.msg import PoseStamped, TwistStamped

        from gate_sim.msg import EpisodeOutcome
        from gate_sim.srv import Reset, ResetRequest

        deadline = time.monotonic() + self.timeout_s
        wait_for_master(self.timeout_s)
        if not self._pubs_subs and not self.per_drone_topics:
            self._req_cls, self._srv_cls = ResetRequest, Reset
            self._pubs_subs = [rospy.Subscriber(self.outcome_topic, EpisodeOutcome,
                                                self._on_outcome, queue_size=10,
                                                tcp_nodelay=True)]
        if not self._pubs_subs:
            self._cmd_msg = TwistStamped()
            self._req_cls = ResetRequest
            self._srv_cls = Reset
            self._cmd_pub = self._sync_pub(rospy, self.cmd_topic, TwistStamped)
            self._pubs_subs = [
                self._cmd_pub,
                rospy.Subscriber(self.pose_topic, PoseStamped, self._on_pose, queue_size=10,
                                 tcp_nodelay=True),
                rospy.Subscriber(self.velocity_topic, TwistStamped, self._on_vel, queue_size=10,
                                 tcp_nodelay=True),
                rospy.Subscriber(self.outcome_topic, EpisodeOutcome, self._on_outcome,
                                 queue_size=10, tcp_nodelay=True),
            ]
        try:
            rospy.wait_for_service(self.reset_service, max(deadline - time.monotonic(), 0.05))
        except rospy.ROSException:
            raise BridgeTimeout(
                "service %s not available within %.1f s (is the gate_sim node running as %s, in "
                "lockstep mode?)" % (self.reset_service, self.timeout_s, self.node))
        waits = [] if not self.per_drone_topics else [
            (self._pubs_subs[1], "topic %s (no publisher connected)" % self.pose_topic),
            (self._pubs_subs[2], "topic %s (no publisher connected)" % self.velocity_topic),
            (self._cmd_pub, "topic %s (the node did not subscribe)" % self.cmd_topic)]
        while True:
            missing = [what for h, what in waits if h.get_num_connections() < 1]
            if not missing:
                break
            if time.monotonic() >= deadline:
                raise BridgeTimeout("no connection within %.1f s: %s%s" % (
                    self.timeout_s, "; ".join(missing), self._publishers_hint()))
            time.sleep(0.005)
        self._proxy = rospy.ServiceProxy(self.reset_service, Reset, persistent=True)
        if self._executor is None:
            self._executor = _executor()
        self._connected = True

    @staticmethod
    def _sync_pub(rospy, topic, cls):
        import warnings

        with warnings.catch_warnings():
            # queue_size=None: publish synchronously from the caller (lowest latency in lockstep)
            warnings.simplefilter("ignore", SyntaxWarning)
            return rospy.Publisher(topic, cls, queue_size=None, tcp_nodelay=True)

    def _publishers_hint(self):
        try:
            import rosgraph

            pubs, _, _ = rosgraph.Master("/gate_bridge").getSystemState()
            poses = sorted(t for t, _ in pubs if t.startswith("/vrpn_client_node/"))
            if poses:
                return " (pose topics published now: %s)" % ", ".join(poses)
        except Exception:  # best effort only
            pass
        return ""

    def close(self):
        self._check_pending()
        for h in self._pubs_subs:
            try:
                h.unregister()
            except Exception:
                pass
        self._pubs_subs = []
        if self._proxy is not None:
            self._proxy.close()
            self._proxy = None
        if self._executor is not None:
            self._executor.shutdown(wait=False)
            self._executor = None
        self._connected = False
        with self._cond:  # outcomes still in flight cannot be checked any more
            self._pending_bridge.clear()
            self._pending_node.clear()

    # -- callbacks (rospy threads) -------------------------------------------------------------
    def _on_pose(self, msg):
        st = msg.header.stamp
        ns = st.secs * 1000000000 + st.nsecs
        with self._cond:
            self._pose, self._pose_ns = msg, ns
            self._pose_cnt += 1
            if ns == self._vel_ns:
                self._pairs += 1
                self._pair = (msg, self._vel, ns)
                self._cond.notify()

    def _on_vel(self, msg):
        st = msg.header.stamp
        ns = st.secs * 1000000000 + st.nsecs
        with self._cond:
            self._vel, self._vel_ns = msg, ns
            self._vel_cnt += 1
            if ns == self._pose_ns:
                self._pairs += 1
                self._pair = (self._pose, msg, ns)
                self._cond.notify()

    def _on_outcome(self, msg):
        st = msg.header.stamp
        ns = st.secs * 1000000000 + st.nsecs
        with self._cond:
            if ns in self._pending_bridge:
                self._compare(ns, self._pending_bridge.pop(ns)[0], msg.outcome)
            elif ns <= self._checked_ns:  # the bridge evaluated that step and saw no episode end
                self._compare(ns, self._outcome_names[NONE], msg.outcome)
            else:
                self._pending_node[ns] = (msg.outcome, time.monotonic())

    def _compare(self, ns, bridge, node):
        if bridge == node:
            return
        self.disagreements += 1
        text = ("gate_bridge: outcome mismatch at sim time %.3f s: bridge (Algorithm 1 on the "
                "observation) %r, node %r" % (ns * 1e-9, bridge, node))
        try:
            import rospy

            rospy.logerr(text)
        except Exception:
            pass
        if self.strict:
            self._mismatch = text

    def _check_pending(self):
        """Report bridge episode ends for which the node never sent an outcome (> 2 s ago)."""
        now = time.monotonic()
        with self._cond:
            for ns, (out, t) in list(self._pending_bridge.items()):
                if now - t > 2.0:
                    del self._pending_bridge[ns]
                    self._compare(ns, out, self._outcome_names[NONE])
        if self.strict and getattr(self, "_mismatch", None):
            text, self._mismatch = self._mismatch, None
            raise OutcomeMismatch(text)

    # -- waiting -----------------------------------------------------------------------------------
    def _mark(self):
        """Arrival counters before sending a request (for :meth:`_wait_pair`)."""
        with self._cond:
            return self._pairs, self._pose_cnt, self._vel_cnt

    def _wait_pair(self, mark, what):
        """The first pose/velocity pair completed after ``mark``: ``(world state, ns)``."""
        pose, vel, ns = self._wait_msgs(mark, what)
        return world_state_of(pose, vel), ns

    def _wait_msgs(self, mark, what):
        """:meth:`_wait_pair`'s messages: ``(pose, velocity, ns)``."""
        deadline = time.monotonic() + self.timeout_s
        with self._cond:
            while True:
                if self._pairs > mark[0]:
                    pose, vel, ns = self._pair
                    self._last_ns = ns
                    break
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    late = []
                    if self._pose_cnt <= mark[1]:
                        late.append(self.pose_topic)
                    if self._vel_cnt <= mark[2]:
                        late.append(self.velocity_topic)
                    raise BridgeTimeout(
                        "no new message on %s within %.1f s after %s (is the gate_sim node %s "
                        "alive and in lockstep mode?)"
                        % (" and ".join(late) or "pose/velocity (stamps do not pair)",
                           self.timeout_s, what, self.node))
                self._cond.wait(remaining)
        return pose, vel, ns

    def _record_outcome(self, ns, outcome):
        """Cross-check the bridge's outcome at stamp ``ns`` with the node's ``~outcome``."""
        with self._cond:
            node_out = None
            if self._pending_node:
                node_out = self._pending_node.pop(ns, None)
                for old in [k for k in self._pending_node if k < ns]:
                    del self._pending_node[old]  # steps other clients commanded
            names = self._outcome_names
            if node_out is not None:
                self._compare(ns, names[outcome], node_out[0])
            elif outcome != NONE:
                self._pending_bridge[ns] = (names[outcome], time.monotonic())
            self._checked_ns = ns

    def _call_reset(self, req):
        fut = self._executor.submit(self._proxy.call, req)
        try:
            return fut.result(timeout=self.timeout_s)
        except concurrent.futures.TimeoutError:
            # the worker may stay stuck in the call: start over with a fresh one next time
            self._executor.shutdown(wait=False)
            self._executor = _executor()
            self._proxy = None
            self._connected = False
            raise BridgeTimeout("service %s did not answer within %.1f s"
                                % (self.reset_service, self.timeout_s))

    # -- gymnasium API -----------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        state = (options or {}).get("state")
        if state is not None:
            state = check_state(state, 1)[0]
        self.connect()
        self._check_pending()
        return self._reset_node(int(self.np_random.integers(0, 2 ** 63 - 1)), state)

    def _reset_node(self, node_seed, state=None):
        """A new episode from the node's reset with seed ``node_seed`` (< 0: the node's generator
        goes on) and start ``state`` (checked; None: the task's); ``(obs, info)`` as
        :meth:`reset`."""
        req = self._req_cls()
        req.seed = int(node_seed)
        req.use_state = state is not None
        req.state = (state if state is not None else np.zeros(spec.STATE_DIM)).tolist()
        req.course = self._course_request
        req.sim_config = self.config_request
        mark = self._mark()
        try:
            resp = self._call_reset(req)
        except BridgeTimeout:
            raise
        except Exception as e:  # transport error (node restarted): reconnect once
            import rospy

            if isinstance(e, rospy.ServiceException) and "transport" not in str(e).lower():
                raise
            self._proxy = rospy.ServiceProxy(self.reset_service, self._srv_cls, persistent=True)
            resp = self._call_reset(req)
        if self.per_drone_topics:
            world, ns = self._wait_pair(mark, "calling %s" % self.reset_service)
            self._record_outcome(ns, NONE)
            frame_state = course_frame_state(world, self.origin)
        else:  # the batched option: the start state from the answer (the course frame)
            frame_state = np.asarray(resp.state, dtype=np.float64)
            world = world_state_from_frame(frame_state, self.origin)
        self._tau = np.asarray(resp.tau, dtype=np.float64)
        self._steps = 0
        self._needs_reset = False
        self._over = False
        self.course = self._course_of(resp)
        self.target = self.gates_passed = self._since_pass = 0
        self.last_world, self._frame_state = world, frame_state
        info = self._info()
        info.update(tau=self._tau.copy(), node_seed=req.seed)
        return self._observe().astype(np.float32), info

    def _course_of(self, resp):
        """The Course the node says it flies (its course_yaml, parsed once per text)."""
        text = resp.course_yaml
        c = self._courses.get(text)
        if c is None:
            if not text:
                raise RuntimeError(
                    "%s answered a course reset with the single gate: is the gate_sim node's "
                    "lockstep mode course-aware (rebuild the workspace)?" % self.reset_service)
            import yaml

            c = course_file.course_from_dict(yaml.safe_load(text),
                                            source="%s (%s)" % (resp.course, self.reset_service))
            if len(self._courses) > 64:  # keep the single gate's answer ""
                self._courses = {k: v for k, v in self._courses.items() if not k}
            self._courses[text] = c
        return c

    def _observe(self, frame=None):
        """The observation of the last state (float64; its first 8 values: :attr:`last_state`;
        ``frame``: its first five, if at hand)."""
        obs = course_obs.observe_one(self.course, self._frame_state, self.target, self.layout,
                                     frame)
        self.last_state = obs[:spec.STATE_DIM].copy()
        return obs

    def _info(self, **step):
        """``info``'s course entries (none for the single gate: the paper's info keys)."""
        values = dict(target=self.target, gates_passed=self.gates_passed,
                      n_gates=self.course.n_gates, course=self.course.name, **step)
        return {k: values[k] for k in self._info_keys if k in values}

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        if self._over:  # as GateFlightEnv (the node holds the final state until ~reset)
            raise RuntimeError("the episode has ended (terminated or truncated): "
                               "call reset() first")
        self._send(action)
        return self._finish_step()

    def _send(self, action):
        """The first half of :meth:`step`: publish the action's command (the answer is awaited by
        :meth:`_finish_step`)."""
        act = check_action(action)
        from gate_sim.ros.ros_conversions import command_to_twist_stamped

        # the action in the target gate's frame, turned into the course frame, then the world
        cmd = frames.gate_command_to_world(
            frames.action_to_world_command(act, self.course.gate(self.target)), self.origin)
        command_to_twist_stamped(cmd, max(self._last_ns, 0), self.frame_id, self._cmd_msg)
        self._step_mark = self._mark()
        self._cmd_pub.publish(self._cmd_msg)

    def _send_hold(self):
        """A zero command of a drone whose episode has ended (a many-drone node holds it, and
        needs every drone's command to advance the clock); :meth:`_wait_hold` takes the answer."""
        from gate_sim.ros.ros_conversions import command_to_twist_stamped

        command_to_twist_stamped(np.zeros(4), max(self._last_ns, 0), self.frame_id,
                                 self._cmd_msg)
        self._step_mark = self._mark()
        self._cmd_pub.publish(self._cmd_msg)

    def _publish_command(self, vx, vy, vz, yaw_rate):
        """:meth:`_send` of a world command already computed (Python floats; the many-drone
        bridge turns all drones' actions at once)."""
        from gate_sim.ros.ros_conversions import to_time

        m = self._cmd_msg
        m.header.stamp = to_time(max(self._last_ns, 0))
        m.header.frame_id = self.frame_id
        lin, ang = m.twist.linear, m.twist.angular
        lin.x, lin.y, lin.z = vx, vy, vz
        ang.x, ang.y, ang.z = 0.0, 0.0, yaw_rate
        self._step_mark = self._mark()
        self._cmd_pub.publish(m)

    def _wait_hold(self):
        self._wait_msgs(self._step_mark, "a command on %s" % self.cmd_topic)

    def _finish_step(self):
        """The second half of :meth:`step`: the node's answer, the period's reward and outcome."""
        world, ns = self._wait_pair(self._step_mark, "a command on %s" % self.cmd_topic)
        return self._after_pair(world, ns)

    def _after_pair(self, world, ns, frame_state=None):
        """:meth:`_finish_step` from the answer's world state (8,) at stamp ``ns`` (and its
        course-frame state, if at hand)."""
        prev = self._frame_state
        self.last_world = world
        self._frame_state = (course_frame_state(world, self.origin) if frame_state is None
                             else frame_state)
        reward, outcome, passed, self._since_pass, frame = _period(
            self.course, prev, self._frame_state, self.target, self._since_pass,
            self._max_steps, self._weight, self.rules)
        self._steps += 1
        self.target += int(passed)
        self.gates_passed += int(passed)
        obs = self._observe(None if passed else frame)  # a pass changes the target frame
        terminated, truncated = episode_end(outcome)
        info = self._info(passed=passed)
        if terminated or truncated:
            self._over = True
            info["outcome"] = self._outcome_names[outcome]
            info["tau"] = self._tau.copy()
        self._record_outcome(ns, outcome)
        if self.strict and getattr(self, "_mismatch", None):
            text, self._mismatch = self._mismatch, None
            raise OutcomeMismatch(text)
        return obs.astype(np.float32), reward, bool(terminated), bool(truncated), info

    @property
    def state(self):
        """Copy of the last float64 state received in the target gate's frame (the single gate:
        the gate-frame state)."""
        return self.last_state.copy()

    @property
    def world_state(self):
        """Copy of the last float64 world state received."""
        return self.last_world.copy()


def world_state_of(pose_msg, twist_msg):
    """Pose + velocity messages -> the world state ``[x, y, z, yaw, vx, vy, vz, yaw_rate]``."""
    from gate_sim.ros.ros_conversions import pose_to_numpy, twist_to_numpy

    position, yaw = pose_to_numpy(pose_msg)
    velocity, yaw_rate = twist_to_numpy(twist_msg)
    s = np.empty(spec.STATE_DIM)
    s[0:3], s[3], s[4:7], s[7] = position, yaw, velocity, yaw_rate
    return s


def config_text(config):
    """``config`` (a SimConfig) as the reset's ``sim_config`` field: every key, one line of YAML
    (``.inf`` where JSON has no word for it)."""
    import yaml

    return yaml.safe_dump(config.to_dict(), default_flow_style=True, sort_keys=True,
                          width=float("inf")).strip()


def node_params_kwargs(node=DEFAULT_NODE, timeout_s=DEFAULT_TIMEOUT_S):
    """Constructor keywords (gate pose, body, config) from the gate_sim node's parameters."""
    rospy = ensure_ros_node()
    wait_for_master(timeout_s)
    from gate_sim.ros.sim_params import read_params

    prefix = "/" + str(node).strip("/") + "/"
    p = read_params(lambda name, default: rospy.get_param(prefix + name, default))
    return {"gate_x": p.gate.x, "gate_y": p.gate.y, "gate_z": p.gate.z, "gate_yaw": p.gate.yaw,
            "body": p.body, "config": p.config, "frame_id": p.frame_id}


class GateBridgeVecEnv:
    """The N drones of a many-drone lockstep node (``~drones`` N,
    :class:`gate_sim.ros.lockstep_node.VecLockstepNode`) as one vectorised env with the local
    backend's interface (:class:`gate_sim.envs.course_vec_env.VecGateCourse`): ``reset(seed)``,
    ``step(actions (N, 4), repeat)`` with same-step autoreset, ``info["outcome"]``, ``target``,
    ``gates_passed``, ``passed``, and for finished drones ``final_observation``,
    ``episode_return``, ``episode_length``, ``done_index``.

    Drone ``i`` is a :class:`GateBridgeEnv` in namespace ``drone_<i>`` (its own topics, reset
    and outcome; N = 1: the one drone's names): each period publishes all N commands, then
    takes all N answers. A drone whose episode ends part-way through a held action sends zero
    commands for the rest of the call (the node holds it; every drone's command advances the
    clock), so each returned transition belongs to one episode.

    Seeds as the local backend's: ``reset(seed=s)`` starts drone ``i``'s generator in the node
    from ``s + i``; a same-step autoreset lets it go on. So for the same seed and actions drone
    ``i`` follows drone ``i`` of ``VecGateCourse(N, ...).reset(seed=s)`` (states to rounding of
    the frame transforms; the messages carry float64).

    :param drones: N, the node's ``~drones``.
    :param kwargs: :class:`GateBridgeEnv`'s (node, timeout_s, config, course, observation, ...).
    """

    def __init__(self, drones, node=DEFAULT_NODE, timeout_s=DEFAULT_TIMEOUT_S, connect=True,
                 batched=False, **kwargs):
        from gate_sim.ros.interface import drone_ns

        n = int(drones)
        if n < 1:
            raise ValueError("drones must be >= 1, got %r" % (drones,))
        if batched and n < 2:
            raise ValueError("batched needs a many-drone node (drones > 1)")
        self.num_envs = n
        #: the batched option: all commands in one ``<node>/commands`` message, all states from
        #: one ``<node>/states`` per period (the node's per-drone topics keep publishing)
        self.batched = bool(batched)
        self.envs = [GateBridgeEnv(node=node, timeout_s=timeout_s, connect=False,
                                   ns=drone_ns(i) if n > 1 else "",
                                   per_drone_topics=not self.batched, **kwargs)
                     for i in range(n)]
        e0 = self.envs[0]
        self.node, self.timeout_s = e0.node, e0.timeout_s
        self.config, self.rules = e0.config, e0.rules
        self.course_source = e0.course_source
        self.obs_names = e0.obs_names
        self.obs_dim = len(self.obs_names)
        self.observation_space = e0.observation_space
        self.action_space = e0.action_space
        #: the node's reset of all drones (N > 1)
        self.reset_all_service = self.node + "/reset"
        self._names = self.rules.outcome_names
        self._return = np.zeros(n)
        self._length = np.zeros(n, dtype=np.int64)
        self._needs_reset = True
        self._all_proxy = None
        self._fault_sub = None
        self._batch_pub = self._states_sub = None
        self._bcond = threading.Condition()
        self._states, self._states_cnt = None, 0
        self._ts_ns = int(round(self.config.ts_s * 1e9))
        #: the node's ``~fault`` reports (a period's missing commands, naming the drones)
        self.node_faults = []
        if connect:
            self.connect()

    def connect(self):
        for e in self.envs:
            e.connect()
        if self.num_envs > 1 and self._fault_sub is None:
            import rospy
            from std_msgs.msg import String

            self._fault_sub = rospy.Subscriber(self.node + "/fault", String, self._on_fault,
                                               queue_size=10)
        if self.batched and self._batch_pub is None:
            self._connect_batched()

    def _connect_batched(self):
        import warnings

        import rospy
        from std_msgs.msg import Float64MultiArray

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)  # queue_size=None: synchronous
            self._batch_pub = rospy.Publisher(self.node + "/commands", Float64MultiArray,
                                              queue_size=None, tcp_nodelay=True)
        self._batch_msg = Float64MultiArray()
        self._states_sub = rospy.Subscriber(self.node + "/states", Float64MultiArray,
                                            self._on_states, queue_size=10, tcp_nodelay=True)
        deadline = time.monotonic() + self.timeout_s
        while (self._batch_pub.get_num_connections() < 1
               or self._states_sub.get_num_connections() < 1):
            if time.monotonic() >= deadline:
                raise BridgeTimeout("no connection within %.1f s: %s/commands, %s/states (is the "
                                    "gate_sim node %s a many-drone lockstep node?)"
                                    % (self.timeout_s, self.node, self.node, self.node))
            time.sleep(0.005)

    def _on_states(self, msg):
        with self._bcond:
            self._states = msg.data
            self._states_cnt += 1
            self._bcond.notify()

    def _batched_period(self, cmd, live):
        """One period through ``<node>/commands`` and ``<node>/states``: ``(sim time ns, (N, 8)
        world states, (N, 8) course-frame states)``."""
        with self._bcond:
            mark = self._states_cnt
        cmd[~np.asarray(live)] = 0.0  # a finished drone holds
        self._batch_msg.data = cmd.ravel().tolist()
        self._batch_pub.publish(self._batch_msg)
        deadline = time.monotonic() + self.timeout_s
        with self._bcond:
            while self._states_cnt <= mark:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    what = ("no message on %s/states within %.1f s after %s/commands (is the "
                            "gate_sim node %s alive?)" % (self.node, self.timeout_s, self.node,
                                                         self.node))
                    if self.node_faults:
                        what += "; the node reports: %s" % self.node_faults[-1]
                    raise BridgeTimeout(what)
                self._bcond.wait(remaining)
            data = self._states
        frame = np.array(data[1:], dtype=np.float64).reshape(self.num_envs, spec.STATE_DIM)
        o = self.envs[0].origin
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        world = np.empty_like(frame)
        world[:, 0] = c * frame[:, 0] - s * frame[:, 1] + o.x
        world[:, 1] = s * frame[:, 0] + c * frame[:, 1] + o.y
        world[:, 2] = frame[:, 2] + o.z
        world[:, 3] = frame[:, 3] + o.yaw
        world[:, 4] = c * frame[:, 4] - s * frame[:, 5]
        world[:, 5] = s * frame[:, 4] + c * frame[:, 5]
        world[:, 6:8] = frame[:, 6:8]
        return int(data[0]) * self._ts_ns, world, frame

    def _on_fault(self, msg):
        self.node_faults.append(msg.data)

    def _named(self, i, error):
        """``error`` (a BridgeTimeout of drone ``i``) naming the drone and what the node
        reported (its ``~fault``: the drones whose command it misses)."""
        what = "drone %d of %d (%s): %s" % (i, self.num_envs, self.envs[i].ns or "no namespace",
                                           error)
        if self.node_faults:
            what += "; the node reports: %s" % self.node_faults[-1]
        return BridgeTimeout(what)

    def _reset_all(self, seed):
        """The node's reset of all drones (seed < 0: the generators go on): it switches the
        drones between the single gate and a course, which one drone's reset cannot."""
        e0 = self.envs[0]
        req = e0._req_cls()
        req.seed, req.use_state = int(seed), False
        req.state = np.zeros(spec.STATE_DIM).tolist()
        req.course = e0._course_request
        req.sim_config = e0.config_request
        marks = [e._mark() for e in self.envs]
        self._call_all(req)
        if self.batched:  # the drones' resets that follow give their states
            return
        for e, mark in zip(self.envs, marks):  # every drone's new pose and velocity
            e._wait_pair(mark, "calling %s" % self.reset_all_service)

    def _call_all(self, req):
        import rospy

        e0 = self.envs[0]
        if self._all_proxy is None:
            self._all_proxy = rospy.ServiceProxy(self.reset_all_service, e0._srv_cls,
                                                 persistent=True)
        fut = e0._executor.submit(self._all_proxy.call, req)
        try:
            return fut.result(timeout=self.timeout_s)
        except concurrent.futures.TimeoutError:
            self._all_proxy = None
            raise BridgeTimeout("service %s did not answer within %.1f s"
                                % (self.reset_all_service, self.timeout_s))

    def reset(self, seed=None, options=None):
        """All drones' new episodes: drone ``i`` seeded ``seed + i`` (None: the node's generators
        go on); ``options["state"]``: (N, 8) course-frame start states."""
        states = (options or {}).get("state")
        n = self.num_envs
        states = None if states is None else check_state(states, n)
        if seed is not None and int(seed) < 0:
            raise ValueError("seed must be >= 0 (or None), got %r" % (seed,))
        seeds = [-1] * n if seed is None else [int(seed) + i for i in range(n)]
        self.connect()
        for e in self.envs:
            e._check_pending()
        if n > 1:
            self._reset_all(-1 if seed is None else int(seed))
        obs = np.empty((n, self.obs_dim), dtype=np.float32)
        for i, e in enumerate(self.envs):
            obs[i] = e._reset_node(seeds[i], None if states is None else states[i])[0]
        self._return[:] = 0.0
        self._length[:] = 0
        self._needs_reset = False
        return obs, {}

    def step(self, actions, repeat=1):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        n, envs = self.num_envs, self.envs
        act = check_action(actions, n)
        if int(repeat) < 1:
            raise ValueError("repeat must be >= 1, got %r" % (repeat,))
        target0 = [e.target for e in envs]
        obs = np.empty((n, self.obs_dim), dtype=np.float32)
        total = np.zeros(n)
        outcome = np.zeros(n, dtype=np.int8)
        live = [True] * n
        names = self._names
        scaled = spec.scale_action(act)  # (N, 4) SI, the target gate's frame (clipped)
        o = envs[0].origin
        oc, os_ = math.cos(o.yaw), math.sin(o.yaw)  # course frame -> world

        def take(i, result):  # drone i's period: its observation, reward and end
            o_i, r, term, trunc, info = result
            obs[i] = o_i
            total[i] += r
            self._length[i] += 1
            if term or trunc:
                outcome[i] = names.index(info["outcome"])
                live[i] = False

        for k in range(int(repeat)):
            if k and not any(live):
                break
            # every drone's command: the target gate's frame -> the course frame -> the world
            # (frames.gate_command_to_world twice, for all drones at once)
            cs = np.array([course_rules.course_tables(e.course)[0][e.target][4:6] for e in envs])
            c, s = cs[:, 0], cs[:, 1]
            x, y = c * scaled[:, 0] - s * scaled[:, 1], s * scaled[:, 0] + c * scaled[:, 1]
            cmd = np.empty((n, 4))
            cmd[:, 0], cmd[:, 1] = oc * x - os_ * y, os_ * x + oc * y
            cmd[:, 2:4] = scaled[:, 2:4]
            if self.batched:
                ns, world, frame = self._batched_period(cmd, live)
                for i, e in enumerate(envs):
                    e._last_ns = ns
                    if live[i]:
                        take(i, e._after_pair(world[i], ns, frame[i]))
                continue
            for i, (e, row) in enumerate(zip(envs, cmd.tolist())):
                if live[i]:
                    e._publish_command(*row)
                else:
                    e._send_hold()
            # each answer as it comes (the node publishes drone 0 first): the bridge works on
            # drone i while the node still sends the others
            for i, e in enumerate(envs):
                try:
                    msg = e._wait_msgs(e._step_mark, "a command on %s" % e.cmd_topic)
                except BridgeTimeout as err:
                    raise self._named(i, err) from None
                if live[i]:
                    world, frame = self._state_of(msg, o, oc, os_)
                    take(i, e._after_pair(world, msg[2], frame))
        terminated, truncated = episode_end(outcome)
        self._return += total
        target = np.array([e.target for e in envs], dtype=np.int64)
        info = {"outcome": outcome, "target": target,
                "gates_passed": np.array([e.gates_passed for e in envs], dtype=np.int64),
                "passed": target - np.array(target0, dtype=np.int64)}
        if not all(live):
            idx = np.flatnonzero(outcome != NONE)
            info["final_observation"] = obs.copy()
            info["episode_return"] = self._return.copy()
            info["episode_length"] = self._length.copy()
            info["done_index"] = idx
            for i in idx.tolist():  # same-step autoreset: the drone's generator goes on
                obs[i] = envs[i]._reset_node(-1)[0]
            self._return[idx] = 0.0
            self._length[idx] = 0
        return obs, total, terminated, truncated, info

    @staticmethod
    def _state_of(msg, origin, oc, os_):
        """:meth:`_states` of one answer, in Python floats (the same operations)."""
        pose, vel, _ = msg
        p, q = pose.pose.position, pose.pose.orientation
        v, w = vel.twist.linear, vel.twist.angular
        x, y, z, vx, vy = p.x, p.y, p.z, v.x, v.y
        yaw = frames.quaternion_to_yaw(q.x, q.y, q.z, q.w)
        dx, dy = x - origin.x, y - origin.y
        world = np.array((x, y, z, yaw, vx, vy, v.z, w.z))
        frame = np.array((oc * dx + os_ * dy, -os_ * dx + oc * dy, z - origin.z,
                          yaw - origin.yaw, oc * vx + os_ * vy, -os_ * vx + oc * vy, v.z, w.z))
        return world, frame

    @staticmethod
    def _states(msgs, origin, oc, os_):
        """(N, 8) world states and (N, 8) course-frame states of the drones' answers (``(pose,
        velocity, ns)`` each; :func:`world_state_of` and :func:`course_frame_state` for all)."""
        rows = []
        for pose, vel, _ in msgs:
            p, q = pose.pose.position, pose.pose.orientation
            v, w = vel.twist.linear, vel.twist.angular
            rows.append((p.x, p.y, p.z, frames.quaternion_to_yaw(q.x, q.y, q.z, q.w),
                         v.x, v.y, v.z, w.z))
        world = np.array(rows, dtype=np.float64)
        frame = np.empty_like(world)
        dx, dy = world[:, 0] - origin.x, world[:, 1] - origin.y
        frame[:, 0], frame[:, 1] = oc * dx + os_ * dy, -os_ * dx + oc * dy
        frame[:, 2] = world[:, 2] - origin.z
        frame[:, 3] = world[:, 3] - origin.yaw
        vx, vy = world[:, 4], world[:, 5]
        frame[:, 4], frame[:, 5] = oc * vx + os_ * vy, -os_ * vx + oc * vy
        frame[:, 6:8] = world[:, 6:8]
        return world, frame

    @property
    def world_state(self):
        """(N, 8) the drones' last course-frame states, as :attr:`VecGateCourse.world_state`
        (world ENU on a course, the gate frame on the single gate)."""
        return np.stack([e._frame_state for e in self.envs])

    state = world_state

    def gate_state(self):
        """(N, 8) the drones' last states in their target gate's frame."""
        return np.stack([e.last_state for e in self.envs])

    def close(self):
        for e in self.envs:
            e.close()
        for h in (self._fault_sub, self._batch_pub, self._states_sub):
            if h is not None:
                h.unregister()
        self._fault_sub = self._batch_pub = self._states_sub = None
        if self._all_proxy is not None:
            self._all_proxy.close()
            self._all_proxy = None
