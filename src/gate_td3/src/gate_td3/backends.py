"""Training backends: where the trainer's transitions come from (docs/training.md "Backends").

``make_backend(name, cfg)`` returns an object with the
:class:`gate_sim.envs.course_vec_env.VecGateFlight`
interface the trainer uses: ``local`` is a ``VecGateFlight`` of ``cfg.num_envs`` drones in this
process, or with ``cfg.course`` set a :class:`gate_sim.course_vec_env.VecGateCourse` (each drone
on its own course; observation layout ``cfg.observation``: 8, 12 or 16 values; the single gate
8 or 12, :class:`NextGateObs`); ``ros`` flies the gate_sim node's
``~drones`` through its topics as one :class:`gate_td3.bridge_env.GateBridgeVecEnv` (drone i
seeded seed + i, as the local backend's; one drone on the flight's un-namespaced names), the gate
pose and body from the node's parameters and the simulator model the trainer's, sent with every
reset.
"""
from __future__ import annotations

from gate_sim.core.sim_config import SimConfig

BACKENDS = ("local", "ros")


def sim_config(cfg):
    """The trainer's simulator config: ``cfg.sim`` overrides on ``SimConfig(stochastic=...)``."""
    return SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=cfg.stochastic))


def refuse_through_bridge(config, whose):
    """ValueError naming the setting when ``config`` (a SimConfig) asks for what the ROS bridge
    cannot train on: gates off their survey (the bridge observes the course the node reports,
    the real one) or an old velocity estimate (the node publishes the true state)."""
    if config.gate_survey is not None:
        raise ValueError(
            "ros backend: %s sim config sets gate_offsets (gates off their survey); the bridge "
            "observes the node's real course, so it cannot train on the surveyed one yet: train "
            "with --backend local, or without gate_offsets" % whose)
    if config.velocity_estimate_delay_steps:
        raise ValueError(
            "ros backend: %s sim config sets velocity_estimate_delay_steps; the node publishes "
            "the true velocity, so the bridge cannot give the old estimate yet: train with "
            "--backend local" % whose)


def check_backend(name, cfg):
    """ValueError naming the setting of ``cfg`` that backend ``name`` cannot train with, checked
    before anything is built (the trainer calls it before it makes the run folder): the ros
    backend and a start-region curriculum; the curriculum's own values (its first region clear
    of the gate: gate_td3.curriculum)."""
    from .curriculum import StartCurriculum

    StartCurriculum.of(cfg, sim_config(cfg).start)
    if name == "ros" and cfg.start_curriculum_decisions:
        raise ValueError(
            "ros backend: the trainer config sets start_curriculum_decisions (a start-region "
            "curriculum); the gate_sim node draws each drone's start from its own region, so the "
            "bridge cannot move it yet: train with --backend local, or with "
            "--set start_curriculum_decisions=0")


def bridge_timeout(value):
    """The trainer's ``~bridge_timeout`` (s): empty or unset is the bridge's default
    (:data:`gate_td3.bridge_env.DEFAULT_TIMEOUT_S`, 5 s); else a number > 0 (ValueError names
    the param)."""
    from .bridge_env import DEFAULT_TIMEOUT_S

    if value is None or (isinstance(value, str) and not value.strip()):
        return DEFAULT_TIMEOUT_S
    try:
        t = float(value)
    except (TypeError, ValueError):
        t = float("nan")
    if not t > 0 or t == float("inf"):
        raise ValueError("~bridge_timeout must be a number of seconds > 0 (or empty: %g s), got "
                         "%r" % (DEFAULT_TIMEOUT_S, value))
    return t

def bridge_batch(value):
    """The trainer's ``~bridge_batch``: the many-drone bridge's batched option (one command and
    one state message per period; gate_td3.bridge_env.GateBridgeVecEnv); unset or empty: off."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return False
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "false"):
        return value.strip().lower() == "true"
    raise ValueError("~bridge_batch must be true or false, got %r" % (value,))


def _ros_backend(cfg, node=None, timeout_s=None, batched=None):
    from .bridge_env import (
        DEFAULT_NODE,
        DEFAULT_TIMEOUT_S,
        GateBridgeVecEnv,
        ensure_ros_node,
        node_params_kwargs,
        wait_for_master,
    )

    node = DEFAULT_NODE if node is None else node
    check_backend("ros", cfg)

    if timeout_s is None:  # the trainer node's ~bridge_timeout (sim_train.launch sets it)
        rospy = ensure_ros_node()
        wait_for_master(DEFAULT_TIMEOUT_S)
        timeout_s = bridge_timeout(rospy.get_param("~bridge_timeout", ""))
    rospy = ensure_ros_node()
    node_course = rospy.get_param("/" + node.strip("/") + "/course", "") or ""
    if not cfg.course and str(node_course).strip():
        raise ValueError(
            "ros backend: the gate_sim node %s flies course %r (~course) but the trainer config "
            "has no course: give the same course to both (sim_train.launch course:=...) or to "
            "neither" % (node, node_course))
    drones = node_drones(node)
    if batched is None:  # the trainer node's ~bridge_batch (sim_train.launch sets it)
        batched = bridge_batch(rospy.get_param("~bridge_batch", ""))
    task = {"course": cfg.course, "observation": cfg.observation} if cfg.course else {}
    # the trainer's simulator model reaches the node: every reset sends it (the reset's
    # sim_config), so training flies the model the trainer evaluates on
    mine = sim_config(cfg)
    refuse_through_bridge(mine, "the trainer's")
    kw = node_params_kwargs(node, timeout_s)
    if kw["config"].ts_s != mine.ts_s:
        raise ValueError(
            "ros backend: the trainer's sim config sets ts_s %g s, the gate_sim node's clock runs "
            "at %g s: the period cannot change per reset; give both the same (sim_train.launch "
            "sim_config:=FILE)" % (mine.ts_s, kw["config"].ts_s))
    kw.update(config=mine, send_config=True, **task)
    # the vectorised bridge over the node's drones (namespaced; one: the flight's names)
    env = GateBridgeVecEnv(drones, node=node, timeout_s=timeout_s, batched=batched, **kw)
    return single_gate_obs(env, cfg)


def node_drones(node):
    """The gate_sim node's ``~drones`` (validated as the node does; unset or empty: 1)."""
    import rospy

    from gate_sim.ros.interface import MAX_DRONES, integer

    value = rospy.get_param("/" + node.strip("/") + "/drones", 1)
    return integer("drones", 1 if value == "" else value, minimum=1, maximum=MAX_DRONES)


def single_gate_obs(env, cfg):
    """``env`` (a single-gate vectorised env, or any env on a course) as the trainer takes it:
    on the single gate ``"gate+next"`` through :class:`NextGateObs`; ``"gate+next+passed"``
    refused there (the passed gate is a course's; TrainConfig refuses it too)."""
    if cfg.course or cfg.observation == "gate":
        return env
    if cfg.observation != "gate+next":
        raise ValueError("observation %r needs a course (the passed gate is the course's): the "
                         "single gate gives 'gate' or 'gate+next'" % (cfg.observation,))
    return NextGateObs(env)


class NextGateObs:
    """A single-gate vectorised env whose observations carry the virtual next gate (12 values,
    :func:`gate_policy.controllers.adapt_observation`): a 12-input actor trained on the single
    gate (``observation: gate+next`` without a course). Everything else passes through."""

    def __init__(self, env):
        self.env = env
        self.num_envs = env.num_envs
        self.obs_dim = 12

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, seed=None, options=None):
        from gate_policy.controllers import adapt_observation

        obs, info = self.env.reset(seed=seed, options=options)
        return adapt_observation(obs, "gate+next"), info

    def step(self, actions, repeat=1):
        from gate_policy.controllers import adapt_observation

        obs, rew, term, trunc, info = self.env.step(actions, repeat)
        if "final_observation" in info:
            info["final_observation"] = adapt_observation(info["final_observation"], "gate+next")
        return adapt_observation(obs, "gate+next"), rew, term, trunc, info


def local_backend(cfg):
    """The in-process vectorised env of ``cfg``: courses (``cfg.course``) or the single gate.

    :raises gate_sim.core.course_file.CourseError: a bad course (named), before anything runs.
    """
    source = cfg.course_source()
    if source is not None:
        from gate_sim.envs.course_vec_env import VecGateCourse

        return VecGateCourse(cfg.num_envs, course=source, observation=cfg.observation,
                             config=sim_config(cfg))
    from gate_sim.envs.course_vec_env import VecGateFlight

    return single_gate_obs(VecGateFlight(cfg.num_envs, config=sim_config(cfg)), cfg)


def make_backend(name, cfg, **kwargs):
    """Backend ``name`` (``local`` or ``ros``) for the trainer config ``cfg``.

    :param kwargs: ``ros`` only: ``node`` (default ``/gate_sim``), ``batched`` (default: the
        private ROS parameter ``~bridge_batch``, else off) and ``timeout_s`` (default: the
        private ROS parameter ``~bridge_timeout``, else 5 s).
    :raises ValueError: for an unknown name.
    """
    if name == "local":
        return local_backend(cfg)
    if name == "ros":
        return _ros_backend(cfg, **kwargs)
    raise ValueError("unknown backend %r (known: %s)" % (name, ", ".join(BACKENDS)))
