"""Shared by ``record.py`` (writes the parity fixtures) and ``test_parity.py`` (replays them).

The configurations (:func:`configs`), the action policy (:class:`Policy`: depends only on the
float32 observations and its own seeded generators), the episode runners (public interfaces
only: ``gymnasium.make``, ``VecGateFlight`` / ``VecGateCourse``, the lockstep node and the
training bridge wired in memory by :func:`wire`), the fixture layout and the comparison with a
readable diff (:func:`compare`).

Fixture keys (one ``<config>.npz`` per configuration):

* ``x_*``: compared exactly (same dtype, shape and values): sha256 of the float32 observation
  stream, sha256 of the per-step discrete stream, outcome codes, lengths, integer info, strings,
  final observations of the vectorised envs, the full episodes' observations and actions;
* ``f_*``: float64, compared with ``rtol = atol = 1e-12``: returns, final states, tau, rewards;
* ``d_*``: one tag byte per ``TAG_BLOCK`` (4) observations of each episode (diagnosis only:
  where an episode first differs);
* ``full<j>_*``: the :data:`N_FULL` full episodes (``full<j>_f_*`` float, the rest exact);
* ``m_*``: description (outcome names, the replay's module files), not compared.

Per-episode keys have the episode as their first axis; ``xg_*`` / ``fg_*`` are whole-run values.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import os

import numpy as np

SEED0 = 1000  #: episode i of a configuration is seeded with SEED0 + i
N_EPISODES = 200
N_FULL = 3  #: full episodes stored per configuration
SALT = 0x5EED9A7  #: the policy's generators: default_rng([SALT, stream, seed])
RTOL = ATOL = 1e-12

#: Outcome codes of the fixtures (the single gate's "success" and a course's "finished").
OUTCOME_NAMES = ("none", "success", "finished", "gate_crash", "ground_crash", "out_of_bounds",
                 "timeout", "missing")
#: The vectorised envs' integer codes, by env.
VEC_CODES = {
    "flight": ("none", "success", "gate_crash", "ground_crash", "out_of_bounds", "timeout"),
    "course": ("none", "finished", "gate_crash", "ground_crash", "out_of_bounds", "timeout"),
}
#: The policy's own action scaling (SI full scale per normalised unit), not the simulator's
#: (``gate_sim.core.spec``), so that a change there changes the trajectories instead of the policy.
_SCALE = np.array([2.0, 2.0, 1.0, math.pi / 2.0])


#: Course arguments of the recorded configurations, as they are spelt today. The fixtures were
#: recorded (before issue 20) when ``random:N`` drew issue 11's generator ranges; since issue 20
#: those are ``random:N:v1`` (:data:`gate_sim.core.course_source.LEGACY`, the same courses bit
#: for bit) and ``random:N`` draws the wide ranges. The configurations (and meta.json) keep the
#: recorded spelling; the replays fly :func:`course_arg` of it, and :func:`compare` reads a
#: recorded course label (``info["course"]``, :data:`COURSE_LABEL_KEYS`) through this map too.
COURSE_ARGS = {"random:5": "random:5:v1"}
#: Fixture keys holding course labels (``info["course"]``, the node's outcome ``course``).
COURSE_LABEL_KEYS = frozenset({"x_reset_course", "x_node_course"})


def course_arg(course):
    """The course argument a configuration's ``course`` is flown with (:data:`COURSE_ARGS`)."""
    return COURSE_ARGS.get(course, course)


def outcome_code(name):
    return OUTCOME_NAMES.index(name) if name in OUTCOME_NAMES else OUTCOME_NAMES.index("missing")


# -- configurations ----------------------------------------------------------------------------
def _cfg(name, runner, env, stochastic, course=None, observation="gate", repeat=1, **kw):
    d = {"name": name, "runner": runner, "env": env, "stochastic": bool(stochastic),
         "course": course, "observation": observation, "repeat": int(repeat),
         "episodes": N_EPISODES}
    d.update(kw)
    return d


def _tagname(course, observation, stochastic):
    c = {"random:5": "random5"}.get(course, course)
    return "%s_%s_%s" % (c, "next" if observation == "gate+next" else "gate",
                         "sto" if stochastic else "det")


def configs():
    """Every recorded configuration (a list of dicts; ``name`` is the fixture's file name)."""
    out = []
    # single envs, gymnasium.make
    for sto in (False, True):
        out.append(_cfg("flight_%s" % ("sto" if sto else "det"), "single", "flight", sto))
    for course in ("single", "hairpin", "slalom"):
        for obs in ("gate", "gate+next"):
            for sto in (False, True):
                out.append(_cfg("course_" + _tagname(course, obs, sto), "single", "course", sto,
                                course, obs))
    out.append(_cfg("course_" + _tagname("random:5", "gate+next", True), "single", "course",
                    True, "random:5", "gate+next"))
    # the single env with each action held for 5 periods
    out.append(_cfg("flight_sto_hold5", "single", "flight", True, repeat=5))
    # vectorised, autoreset=False, one drone per episode (drone i seeded SEED0 + i)
    for sto in (False, True):
        for rep in (1, 5):
            out.append(_cfg("vecflight_%s_rep%d" % ("sto" if sto else "det", rep), "vec",
                            "flight", sto, repeat=rep))
    for course, obs, sto, rep in (("single", "gate", False, 1), ("single", "gate+next", True, 5),
                                  ("hairpin", "gate+next", True, 1), ("hairpin", "gate", False, 5),
                                  ("slalom", "gate", True, 1), ("slalom", "gate+next", False, 5),
                                  ("random:5", "gate+next", True, 1),
                                  ("random:5", "gate", True, 5)):
        out.append(_cfg("veccourse_%s_rep%d" % (_tagname(course, obs, sto), rep), "vec",
                        "course", sto, course, obs, repeat=rep))
    # vectorised, autoreset=True, a fixed number of step calls
    out.append(_cfg("vecflight_sto_autoreset", "autoreset", "flight", True, n=32, steps=1800))
    out.append(_cfg("veccourse_random5_next_sto_autoreset", "autoreset", "course", True,
                    "random:5", "gate+next", n=48, steps=1800))
    # the lockstep node + the training bridge, in memory
    out.append(_cfg("ros_flight_sto", "ros", "flight", True))
    out.append(_cfg("ros_hairpin_next_sto", "ros", "course", True, "hairpin", "gate+next"))
    return out


def config_by_name(name):
    for c in configs():
        if c["name"] == name:
            return c
    raise KeyError(name)


# -- the action policy -------------------------------------------------------------------------
# columns of the per-episode parameters
(_V, _KY, _DY, _KZ, _DZ, _KYAW, _YAIM, _ZAIM, _YOFF, _ZOFF, _SWITCH, _SIGMA, _HOVER,
 _XHOLD, _KNEXT) = range(15)
#: per-episode modes: aim at the opening all the way, or aim and then (after a random number
#: of periods) at the frame of the target gate, below the floor or far to the side
_MODE_P = np.array([0.1, 0.35, 0.23, 0.32])
#: when a failing mode turns away from the opening: within the first 40 periods (at the first
#: gate), or for one episode in four within 40..400 periods (on a course, at a later gate)
_SWITCH_EARLY, _SWITCH_LATE = (0.0, 40.0), (40.0, 400.0)
#: the two episodes in 200 that hover (timeouts): from the start, and after 160 periods (on a
#: course after passing the first gate: the timeout counts from the last pass)
_HOVER_SEEDS = {137: 0.0, 61: 160.0}


def episode_params(seed):
    """The policy's parameters for one episode, from ``default_rng([SALT, 0, seed])`` (a fixed
    number of draws whatever the mode)."""
    rng = np.random.default_rng([SALT, 0, int(seed)])
    mode = int(rng.choice(len(_MODE_P), p=_MODE_P))
    v = rng.uniform(1.3, 2.0)
    ky, kz = rng.uniform(0.8, 2.2, 2)
    dy, dz = rng.uniform(0.05, 0.5, 2)
    kyaw = rng.uniform(0.5, 3.0)
    sigma = rng.uniform(0.02, 0.3)
    yaim, zaim = rng.normal(0.0, 0.1, 2)
    xhold = -rng.uniform(1.5, 3.0)
    knext = rng.uniform(0.0, 0.6)
    sign = rng.choice([-1.0, 1.0])
    u1, u2, u3, u4 = rng.uniform(0.0, 1.0, 4)
    yoff, zoff, switch, hover = yaim, zaim, 1e9, 0.0
    if mode == 0:  # all the way: fast
        v = 1.7 + 0.3 * u2
    elif mode == 1:  # the frame of the gate
        if u1 < 0.6:
            yoff = sign * (0.55 + 0.45 * u2)
        else:
            zoff = sign * (0.35 + 0.35 * u2)
    elif mode == 2:  # below the floor
        zoff = -(3.0 + 2.0 * u2)
    elif mode == 3:  # far to the side
        yoff = sign * (6.5 + 3.0 * u2)
    if mode != 0:
        lo, hi = _SWITCH_LATE if u4 < 0.25 else _SWITCH_EARLY
        switch = np.floor(lo + u3 * (hi - lo))
    if int(seed) % 200 in _HOVER_SEEDS:
        v, yoff, zoff, hover, sigma = 2.0, yaim, zaim, 1.0, 0.05
        switch = _HOVER_SEEDS[int(seed) % 200]
    return np.array([v, ky, dy, kz, dz, kyaw, yaim, zaim, yoff, zoff, switch, sigma, hover,
                     xhold, knext])


class Policy:
    """A clipped proportional controller toward the target gate on ``obs[:, 0:8]`` (the target
    gate's frame; with 12 values also the next gate's yaw), one row per episode: per-episode
    gains, aim point, failure mode and noise level (:func:`episode_params`), a per-row count of
    periods (``repeat`` per decision), Gaussian action noise from its own generator.

    One row (the single envs) runs in plain Python floats (numpy on 1-element arrays would cost
    more than the simulator's step); several rows in numpy. Each path is deterministic; a
    configuration always takes the same one."""

    def __init__(self, seeds, noise_key, repeat=1):
        self.P = np.stack([episode_params(s) for s in seeds])
        self.k = np.zeros(len(self.P))
        self.repeat = float(repeat)
        self.rng = np.random.default_rng([SALT, 1] + [int(k) for k in noise_key])
        self._row = self.P[0].tolist() if len(self.P) == 1 else None

    def new_episode(self, rows, seeds):
        for r, s in zip(rows, seeds):
            self.P[r] = episode_params(s)
            self.k[r] = 0.0

    def act(self, obs):
        """(N, D) float32 observations -> (N, 4) float32 normalised actions."""
        o = np.asarray(obs)
        if o.dtype != np.float32:
            raise TypeError("observations must be float32, got %s" % o.dtype)
        if self._row is not None:
            return self._act1(o)
        o = o.astype(np.float64)
        x, y, z, yaw, vx, vy, vz, wz = o[:, :8].T
        P = self.P
        late = self.k >= P[:, _SWITCH]
        self.k += self.repeat
        ey = y - np.where(late, P[:, _YOFF], P[:, _YAIM])
        ez = z - np.where(late, P[:, _ZOFF], P[:, _ZAIM])
        cone = np.clip(1.6 - np.hypot(ey, ez) / (0.35 * np.abs(x) + 0.25), 0.3, 1.0)
        fwd = P[:, _V] * np.where(x < 0.0, cone, 1.0)
        hold = -0.8 * (x - P[:, _XHOLD]) - 0.3 * vx
        yaw_to = 0.0
        if o.shape[1] >= 12:  # turn toward the next gate when close to the target
            yaw_to = np.where(x > -1.5, P[:, _KNEXT] * o[:, 11], 0.0)
        cmd = np.stack([np.where((P[:, _HOVER] > 0.0) & late, hold, fwd),
                        -P[:, _KY] * ey - P[:, _DY] * vy,
                        -P[:, _KZ] * ez - P[:, _DZ] * vz,
                        -P[:, _KYAW] * (yaw - yaw_to) - 0.2 * wz], axis=1)
        a = cmd / _SCALE + P[:, _SIGMA, None] * self.rng.standard_normal(cmd.shape)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def _act1(self, o):
        """:meth:`act` for one row, in Python floats."""
        p = self._row
        ob = o.reshape(-1).tolist()
        x, y, z, yaw, vx, vy, vz, wz = ob[:8]
        late = self.k[0] >= p[_SWITCH]
        self.k[0] += self.repeat
        ey = y - (p[_YOFF] if late else p[_YAIM])
        ez = z - (p[_ZOFF] if late else p[_ZAIM])
        cone = min(max(1.6 - math.hypot(ey, ez) / (0.35 * abs(x) + 0.25), 0.3), 1.0)
        fwd = p[_V] * (cone if x < 0.0 else 1.0)
        if p[_HOVER] > 0.0 and late:
            fwd = -0.8 * (x - p[_XHOLD]) - 0.3 * vx
        yaw_to = p[_KNEXT] * ob[11] if len(ob) >= 12 and x > -1.5 else 0.0
        cmd = (fwd, -p[_KY] * ey - p[_DY] * vy, -p[_KZ] * ez - p[_DZ] * vz,
               -p[_KYAW] * (yaw - yaw_to) - 0.2 * wz)
        noise = self.rng.standard_normal(4).tolist()
        a = [min(max(c / sc + p[_SIGMA] * n, -1.0), 1.0)
             for c, sc, n in zip(cmd, _SCALE_L, noise)]
        return np.array([a], dtype=np.float32)


_SCALE_L = _SCALE.tolist()


# -- hashing -----------------------------------------------------------------------------------
_MULT = (np.random.default_rng([SALT, 9]).integers(1, 2 ** 63, 16, dtype=np.uint64)
         | np.uint64(1))


def tags(obs, flags=None):
    """One byte per row of (N, D) float32 observations (and optional (N,) int flags): where a
    stream first differs (diagnosis only; the sha256 of the stream is what is compared)."""
    u = np.ascontiguousarray(obs, dtype=np.float32).view(np.uint32).astype(np.uint64)
    h = (u * _MULT[:u.shape[1]]).sum(axis=1)
    if flags is not None:
        h = h + np.asarray(flags, dtype=np.uint64) * _MULT[15]
    h ^= h >> np.uint64(29)
    h *= _MULT[14]
    h ^= h >> np.uint64(32)
    return (h & np.uint64(0xFF)).astype(np.uint8)


TAG_BLOCK = 4  #: observations per stored tag byte


def fold(t):
    """Per-observation tags -> one byte per :data:`TAG_BLOCK` observations (what is stored)."""
    t = np.asarray(t, dtype=np.uint8)
    pad = (-len(t)) % TAG_BLOCK
    v = np.concatenate([t, np.zeros(pad, np.uint8)]).reshape(-1, TAG_BLOCK).astype(np.uint64)
    h = (v * _MULT[:TAG_BLOCK]).sum(axis=1)
    h ^= h >> np.uint64(31)
    h *= _MULT[13]
    return ((h >> np.uint64(40)) & np.uint64(0xFF)).astype(np.uint8)


def _digest(h):
    return np.frombuffer(h.digest(), dtype=np.uint8)


def hexdigest(row):
    return bytes(np.asarray(row, dtype=np.uint8)).hex()


def _check_obs(obs, dim=None):
    if not isinstance(obs, np.ndarray) or obs.dtype != np.float32:
        raise TypeError("observation must be a float32 ndarray, got %s %s"
                        % (type(obs).__name__, getattr(obs, "dtype", "")))
    if dim is not None and obs.shape[-1] != dim:
        raise ValueError("observation has %d values, the first one %d" % (obs.shape[-1], dim))
    return obs


def _step_record(term, trunc, info, ints):
    """The discrete values of one step for the steps stream (the info keys are recorded
    apart, so that a changed key set does not read as changed values)."""
    vals = [int(bool(term)), int(bool(trunc))] + [int(info.get(k, -999)) for k in ints]
    return np.array(vals, dtype=np.int64).tobytes()


def _keyset(info):
    return ",".join(sorted(info))


# -- in-memory ROS wiring (also tests/test_course_ros_bridge.py) -------------------------------
def attach_generated_msgs():
    """Let ``gate_sim.msg`` / ``gate_sim.srv`` come from the catkin devel space when
    ``gate_sim`` itself comes from a source tree put first on ``sys.path`` (e.g. a git worktree
    of an older commit, which has no generated messages): the devel space's ``gate_sim`` folder
    is appended to ``gate_sim.__path__``, so the Python modules stay the source tree's. Nothing
    changes when the messages are importable already or no devel space is on ``sys.path``."""
    import importlib.util
    import sys

    import gate_sim

    if importlib.util.find_spec("gate_sim.srv") is not None:
        return
    for p in sys.path:
        d = os.path.join(p or os.curdir, "gate_sim")
        if os.path.isfile(os.path.join(d, "srv", "__init__.py")) and d not in gate_sim.__path__:
            gate_sim.__path__.append(d)
            return


def module_files():
    """Where the modules the replays use come from (``{name: file}``)."""
    import importlib

    out = {}
    for name in ("gate_sim", "gate_sim.envs.env", "gate_sim.envs.course_env",
                 "gate_sim.course_vec_env", "gate_sim.lockstep_node", "gate_td3.bridge_env",
                 "gate_sim.msg", "gate_sim.srv"):
        try:
            out[name] = importlib.import_module(name).__file__
        except ImportError as e:
            out[name] = "<not importable: %s>" % e
    return out


class RosMissing(ImportError):
    """rospy, the ROS messages or the workspace's generated gate_sim.msg / gate_sim.srv are not
    importable."""


def ros_modules():
    """``(rospy, PoseStamped, TwistStamped, EpisodeOutcome, ResetRequest, ResetResponse)``;
    :class:`RosMissing` with what to do when the workspace is not sourced."""
    try:
        import rospy
        from geometry_msgs.msg import PoseStamped, TwistStamped

        from gate_sim.msg import EpisodeOutcome
        from gate_sim.srv import ResetRequest, ResetResponse
    except ImportError as e:
        raise RosMissing(
            "the ROS configurations need rospy and the built gate_sim.msg / gate_sim.srv (%s): "
            "build the workspace (make bootstrap) and run inside `source scripts/env.sh`" % e)
    return rospy, PoseStamped, TwistStamped, EpisodeOutcome, ResetRequest, ResetResponse


class Pub:
    """A publisher that hands a copy of each message to ``deliver`` (and keeps it). The copy
    goes through the message's own wire format (``serialize`` / ``deserialize``), as over
    ROS."""

    def __init__(self, deliver=None):
        self.deliver = deliver
        self.sent = []

    def publish(self, msg):
        buf = io.BytesIO()
        msg.serialize(buf)
        m = type(msg)()
        m.deserialize(buf.getvalue())
        self.sent.append(m)
        if self.deliver is not None:
            self.deliver(m)

    def get_num_connections(self):
        return 1


def wire(params, course=None, observation="gate", config=None):
    """A LockstepNode and a GateBridgeEnv talking through in-memory publishers (no ROS master;
    the node's messages are handed over as copies)."""
    rospy, PoseStamped, TwistStamped, EpisodeOutcome, ResetRequest, ResetResponse = ros_modules()
    from gate_sim.ros.lockstep_node import LockstepNode
    from gate_sim.ros.sim_params import read_params
    from gate_td3.bridge_env import GateBridgeEnv

    node = LockstepNode(read_params(params.get))
    node._rospy = rospy
    node._clock_pub = None
    node._pose_msg, node._twist_msg = PoseStamped(), TwistStamped()
    node._outcome_cls, node._response_cls = EpisodeOutcome, ResetResponse
    kw = {} if course is None else {"course": course, "observation": observation}
    g = node.gate
    bridge = GateBridgeEnv(g.x, g.y, g.z, g.yaw, connect=False, config=config or node.config,
                           timeout_s=5.0, **kw)
    node._pose_pub = Pub(bridge._on_pose)
    node._vel_pub = Pub(bridge._on_vel)
    node._outcome_pub = Pub(bridge._on_outcome)
    bridge._cmd_msg, bridge._req_cls = TwistStamped(), ResetRequest
    bridge._cmd_pub = Pub(node._on_cmd)
    bridge._call_reset = node._on_reset
    bridge._connected = True
    with node._lock:
        node._begin(node.params.seed, None, node.params.course_source)
    return node, bridge


#: the single-gate lockstep node's parameters (a yawed gate off the origin)
ROS_FLIGHT_PARAMS = {"stochastic": True, "gate_x": 1.0, "gate_y": -0.5, "gate_z": 1.5,
                     "gate_yaw": 0.4, "seed": 7}
ROS_COURSE_PARAMS = {"stochastic": True, "seed": 7}


attach_generated_msgs()


# -- single-drone runners ----------------------------------------------------------------------
# per config env: (reset ints, reset floats (name, size), reset strs, step ints, final floats)
_INFO = {
    "flight": (("latency_steps",), (("tau", 4),), (), (), (("tau", 4),)),
    "course": (("target", "gates_passed", "n_gates", "latency_steps"), (("tau", 4),),
               ("course",), ("target", "gates_passed", "passed"), ()),
    "ros_flight": (("node_seed",), (("tau", 4),), (), (), (("tau", 4),)),
    "ros_course": (("node_seed", "target", "gates_passed", "n_gates"), (("tau", 4),),
                   ("course",), ("target", "gates_passed", "passed"), (("tau", 4),)),
}


def _floats(info, name, size):
    v = info.get(name)
    if v is None:
        return np.full(size, np.nan)
    return np.asarray(v, dtype=np.float64).reshape(size)


def run_episode(env, seed, kind, repeat=1, final_state=None, keep=False):
    """One seeded episode of a gymnasium-style env driven by :class:`Policy` (each action held
    for ``repeat`` periods). Returns a dict of the episode's recorded values."""
    r_ints, r_floats, r_strs, s_ints, f_floats = _INFO[kind]
    pol = Policy([seed], (2, seed), repeat)
    obs, info = env.reset(seed=int(seed))
    _check_obs(obs)
    dim = obs.shape[-1]
    h_obs, h_steps = hashlib.sha256(obs.tobytes()), hashlib.sha256()
    tag_rows = [obs]
    flags = [0]
    ep = {"reset_keys": ",".join(sorted(info))}
    for k in r_ints:
        ep["reset_" + k] = int(info.get(k, -999))
    for k, n in r_floats:
        ep["reset_" + k] = _floats(info, k, n)
    for k in r_strs:
        ep["reset_" + k] = str(info.get(k, "<missing>"))
    full = {"obs": [obs.copy()], "act": [], "rew": [], "term": [], "trunc": [], "info": [],
            "keys": []}
    ret, periods, decisions, done = 0.0, 0, 0, False
    step_keys = set()
    while not done:
        act = pol.act(obs[None, :])[0]
        decisions += 1
        for _ in range(int(repeat)):
            obs, r, term, trunc, info = env.step(act)
            _check_obs(obs, dim)
            periods += 1
            ret += float(r)
            h_obs.update(obs.tobytes())
            h_steps.update(_step_record(term, trunc, info, s_ints))
            if not (term or trunc):
                step_keys.add(_keyset(info))
            tag_rows.append(obs)
            flags.append(int(bool(term)) + 2 * int(bool(trunc)))
            if keep:
                full["obs"].append(obs.copy())
                full["act"].append(act.copy())
                full["rew"].append(float(r))
                full["term"].append(bool(term))
                full["trunc"].append(bool(trunc))
                full["info"].append([int(info.get(k, -999)) for k in s_ints])
                full["keys"].append(_keyset(info))
            if term or trunc:
                done = True
                break
            if periods > 100000:
                raise RuntimeError("episode %d did not end" % seed)
    ep.update(obs_sha=_digest(h_obs), steps_sha=_digest(h_steps),
              outcome=outcome_code(info.get("outcome", "missing")), length=periods,
              decisions=decisions, ret=ret, final_state=np.asarray(final_state(), np.float64),
              final_keys=_keyset(info), step_keys="|".join(sorted(step_keys)),
              tags=tags(np.stack(tag_rows), flags))
    for k, n in f_floats:
        ep["final_" + k] = _floats(info, k, n)
    if keep:
        ep["full"] = {
            "x_obs": np.stack(full["obs"]), "x_act": np.array(full["act"], np.float32),
            "f_rew": np.array(full["rew"], np.float64),
            "x_term": np.array(full["term"], bool), "x_trunc": np.array(full["trunc"], bool),
            "x_info": np.array(full["info"], np.int64).reshape(len(full["info"]), len(s_ints)),
            "x_keys": np.array(full["keys"], dtype="U"),
            "x_outcome": np.array(info.get("outcome", "missing")),
            "m_info_names": np.array(s_ints, dtype="U32").reshape(-1)}
    return ep


def make_single_env(cfg):
    import gymnasium

    import gate_sim

    if cfg["env"] == "flight":
        env = gymnasium.make(gate_sim.ENV_ID, stochastic=cfg["stochastic"])
        return env, (lambda: env.unwrapped.state)
    env = gymnasium.make(gate_sim.COURSE_ENV_ID, course=course_arg(cfg["course"]),
                         observation=cfg["observation"], stochastic=cfg["stochastic"])
    return env, (lambda: env.unwrapped.world_state)


def make_ros_env(cfg):
    """``(node, bridge, final_state)`` wired in memory."""
    if cfg["env"] == "flight":
        node, bridge = wire(dict(ROS_FLIGHT_PARAMS))
        return node, bridge, (lambda: bridge.state)
    node, bridge = wire(dict(ROS_COURSE_PARAMS), course_arg(cfg["course"]), cfg["observation"])
    return node, bridge, (lambda: bridge.world_state)


def _pack_episodes(eps, full_idx):
    """Per-episode dicts -> fixture arrays."""
    out = {}
    skip = {"tags", "full"}
    for key in eps[0]:
        if key in skip:
            continue
        vals = [e[key] for e in eps]
        v0 = vals[0]
        if key in ("obs_sha", "steps_sha"):
            out["x_" + key] = np.stack(vals).astype(np.uint8)
        elif isinstance(v0, str):
            out["x_" + key] = np.array(vals, dtype="U")
        elif isinstance(v0, (int, np.integer)) and not isinstance(v0, bool):
            out["x_" + key] = np.array(vals, dtype=np.int64)
        else:
            out["f_" + key] = np.array(vals, dtype=np.float64)
    t = [e["tags"] for e in eps]
    t = [fold(a) for a in t]
    out["d_tags"] = np.concatenate(t)
    out["d_tag_off"] = np.cumsum([0] + [len(a) for a in t]).astype(np.int64)
    out["x_full_index"] = np.array(full_idx, dtype=np.int64)
    for j, i in enumerate(full_idx):
        for k, v in eps[i]["full"].items():
            out["full%d_%s" % (j, k)] = v
    return out


def choose_full(outcomes, lengths, n=N_FULL):
    """The episodes stored in full: the shortest episode of each of the most common outcomes
    (no timeouts: too long), then the shortest others."""
    outcomes, lengths = np.asarray(outcomes), np.asarray(lengths)
    timeout = outcome_code("timeout")
    chosen = []
    codes, counts = np.unique(outcomes[outcomes != timeout], return_counts=True)
    for c in codes[np.argsort(-counts, kind="stable")]:
        idx = np.flatnonzero(outcomes == c)
        chosen.append(int(idx[np.argmin(lengths[idx])]))
        if len(chosen) == n:
            break
    for i in np.argsort(lengths, kind="stable"):
        if len(chosen) == n:
            break
        if int(i) not in chosen:
            chosen.append(int(i))
    return sorted(chosen)


def _episode_loop(cfg, make, full_idx, on_end=None):
    """Run the config's episodes; ``full_idx`` None: choose after a first pass (recording)."""
    env, final_state = make()
    seeds = [SEED0 + i for i in range(cfg["episodes"])]
    kind = cfg["env"] if cfg["runner"] == "single" else "ros_" + cfg["env"]
    keep = set() if full_idx is None else set(full_idx)
    eps = []
    for i, s in enumerate(seeds):
        eps.append(run_episode(env, s, kind, cfg["repeat"], final_state, keep=i in keep))
        if on_end is not None:
            on_end(eps[-1])
    if full_idx is None:  # recording: pick the full episodes, run those again
        full_idx = choose_full([e["outcome"] for e in eps], [e["length"] for e in eps])
        env, final_state = make()
        for i in full_idx:
            again = run_episode(env, seeds[i], kind, cfg["repeat"], final_state, keep=True)
            eps[i]["full"] = again["full"]
            if on_end is not None:
                on_end(again, replay=True)
    return eps, list(full_idx)


def run_single(cfg, full_idx=None):
    eps, full_idx = _episode_loop(cfg, lambda: make_single_env(cfg), full_idx)
    out = _pack_episodes(eps, full_idx)
    out["x_seed"] = np.array([SEED0 + i for i in range(len(eps))], np.int64)
    return out


def run_ros(cfg, full_idx=None):
    state = {}

    def make():
        node, bridge, final_state = make_ros_env(cfg)
        state["node"], state["bridge"] = node, bridge
        return bridge, final_state

    def on_end(ep, replay=False):
        node, bridge = state["node"], state["bridge"]
        sent = node._outcome_pub.sent
        if len(sent) != 1:
            raise AssertionError("the node published %d outcomes in an episode, not 1"
                                 % len(sent))
        m = sent[0]
        ep.update(node_outcome=outcome_code(m.outcome), node_steps=int(m.steps),
                  node_target_gate=int(m.target_gate), node_gates_passed=int(m.gates_passed),
                  node_course=str(m.course), node_return=float(m.episode_return),
                  node_final_state=np.asarray(m.final_state, np.float64),
                  disagreements=int(bridge.disagreements))
        for p in (node._outcome_pub, node._pose_pub, node._vel_pub, bridge._cmd_pub):
            p.sent.clear()  # memory

    eps, full_idx = _episode_loop(cfg, make, full_idx, on_end)
    out = _pack_episodes(eps, full_idx)
    out["x_seed"] = np.array([SEED0 + i for i in range(len(eps))], np.int64)
    return out


# -- vectorised runners ------------------------------------------------------------------------
def make_vec_env(cfg, n, autoreset):
    if cfg["env"] == "flight":
        from gate_sim.envs.course_vec_env import VecGateFlight

        return VecGateFlight(n, stochastic=cfg["stochastic"], autoreset=autoreset)
    from gate_sim.envs.course_vec_env import VecGateCourse

    return VecGateCourse(n, course=course_arg(cfg["course"]), observation=cfg["observation"],
                         stochastic=cfg["stochastic"], autoreset=autoreset)


def _vec_state(env, cfg):
    return np.array(env.state if cfg["env"] == "flight" else env.world_state, dtype=np.float64)


def _vec_ints(info, cfg, n):
    """(n, 3) target, gates_passed, passed of a course step (zeros for the single gate)."""
    if cfg["env"] == "flight":
        return np.zeros((n, 3), np.int64)
    return np.stack([np.asarray(info[k], np.int64) for k in ("target", "gates_passed",
                                                             "passed")], axis=1)


def run_vec(cfg, full_idx=None):
    """``autoreset=False``: drone i is episode i (seed SEED0 + i); runs until every drone ended."""
    n, rep = cfg["episodes"], cfg["repeat"]
    codes = VEC_CODES[cfg["env"]]
    env = make_vec_env(cfg, n, autoreset=False)
    obs, _ = env.reset(seed=SEED0)
    _check_obs(obs)
    pol = Policy([SEED0 + i for i in range(n)], (3, SEED0), rep)
    stream, acts, rews, flags, ints, codes_k = [obs.copy()], [], [], [], [], []
    end = np.full(n, -1, np.int64)
    rec = {k: np.zeros(n, np.int64) for k in ("code", "length", "target", "gates_passed")}
    ret = np.zeros(n)
    final_obs = np.zeros_like(obs)
    h_batch = hashlib.sha256(obs.tobytes())
    keysets = set()
    k = 0
    while (end < 0).any():
        act = pol.act(obs)
        obs, r, term, trunc, info = env.step(act, repeat=rep)
        _check_obs(obs, stream[0].shape[1])
        k += 1
        stream.append(obs.copy())
        acts.append(act)
        rews.append(np.asarray(r, np.float64).copy())
        flags.append(np.asarray(term, np.int64) + 2 * np.asarray(trunc, np.int64))
        ints.append(_vec_ints(info, cfg, n))
        codes_k.append(np.asarray(info["outcome"], np.int64))
        keysets.add(_keyset(info))
        for a in (obs, np.asarray(term, bool), np.asarray(trunc, bool),
                  np.asarray(info["outcome"], np.int8)):
            h_batch.update(np.ascontiguousarray(a).tobytes())
        if "done_index" in info:
            idx = np.asarray(info["done_index"], np.int64)
            h_batch.update(idx.tobytes())
            if (end[idx] >= 0).any():
                raise AssertionError("a frozen drone ended again: %s" % idx[end[idx] >= 0])
            end[idx] = k
            rec["code"][idx] = np.asarray(info["outcome"], np.int64)[idx]
            rec["length"][idx] = np.asarray(info["episode_length"], np.int64)[idx]
            ret[idx] = np.asarray(info["episode_return"], np.float64)[idx]
            final_obs[idx] = info["final_observation"][idx]
            it = _vec_ints(info, cfg, n)
            rec["target"][idx], rec["gates_passed"][idx] = it[idx, 0], it[idx, 1]
        if k > 100000:
            raise RuntimeError("the vectorised episodes did not end")
    S = np.stack(stream)  # (K+1, n, D)
    F, INTS, C = np.stack(flags), np.stack(ints), np.stack(codes_k)
    R = np.stack(rews)
    out = {"x_seed": SEED0 + np.arange(n, dtype=np.int64), "x_calls": end,
           "x_vec_code": rec["code"],
           "x_outcome": np.array([outcome_code(codes[c]) if 0 <= c < len(codes) else
                                  outcome_code("missing") for c in rec["code"]], np.int64),
           "x_length": rec["length"], "x_target": rec["target"],
           "x_gates_passed": rec["gates_passed"], "x_final_observation": final_obs,
           "f_ret": ret, "f_ret_summed": np.array([R[:end[i], i].sum() for i in range(n)]),
           "f_final_state": _vec_state(env, cfg),
           "xg_batch_sha": _digest(h_batch), "fg_reward_per_call": R.sum(axis=1),
           "xg_info_keys": np.array(sorted(keysets), dtype="U")}
    obs_sha, steps_sha, tg = [], [], []
    for i in range(n):
        e = end[i]
        obs_sha.append(_digest(hashlib.sha256(np.ascontiguousarray(S[:e + 1, i]).tobytes())))
        steps_sha.append(_digest(hashlib.sha256(np.ascontiguousarray(
            np.concatenate([F[:e, i, None], C[:e, i, None], INTS[:e, i]], axis=1)).tobytes())))
        tg.append(tags(S[:e + 1, i], np.concatenate([[0], F[:e, i]])))
    out["x_obs_sha"], out["x_steps_sha"] = np.stack(obs_sha), np.stack(steps_sha)
    tg = [fold(a) for a in tg]
    out["d_tags"] = np.concatenate(tg)
    out["d_tag_off"] = np.cumsum([0] + [len(a) for a in tg]).astype(np.int64)
    if full_idx is None:
        full_idx = choose_full(out["x_outcome"], out["x_length"])
    out["x_full_index"] = np.array(full_idx, np.int64)
    for j, i in enumerate(full_idx):
        e = end[i]
        out.update({
            "full%d_x_obs" % j: S[:e + 1, i].copy(),
            "full%d_x_act" % j: np.stack([a[i] for a in acts[:e]]),
            "full%d_f_rew" % j: R[:e, i].copy(),
            "full%d_x_term" % j: (F[:e, i] & 1).astype(bool),
            "full%d_x_trunc" % j: (F[:e, i] & 2).astype(bool),
            "full%d_x_info" % j: np.concatenate([C[:e, i, None], INTS[:e, i]], axis=1),
            "full%d_m_info_names" % j: np.array(["outcome", "target", "gates_passed",
                                                 "passed"]),
        })
    return out


def run_autoreset(cfg, full_idx=None):
    """``autoreset=True``, ``cfg["steps"]`` step calls of ``cfg["n"]`` drones; drone i's k-th
    episode gets the policy parameters of seed ``(SEED0 + i) * 1000 + k``. The full episodes are
    drone 0's first three, in one trace."""
    n, steps = cfg["n"], cfg["steps"]
    env = make_vec_env(cfg, n, autoreset=True)
    obs, _ = env.reset(seed=SEED0)
    _check_obs(obs)
    count = np.zeros(n, np.int64)
    pol = Policy([(SEED0 + i) * 1000 for i in range(n)], (4, SEED0), cfg["repeat"])
    h = hashlib.sha256(obs.tobytes())
    keysets = set()
    tg = [tags(obs[:1])]
    rew_sum = np.zeros(steps)
    ret_drone = np.zeros(n)
    ends = []  # (call, drone, vec code, length, target, gates_passed)
    end_ret, end_obs = [], []
    trace = {"obs": [obs[0].copy()], "act": [], "rew": [], "flags": [], "info": [],
             "final_obs": []}
    trace_done = 0
    for k in range(1, steps + 1):
        act = pol.act(obs)
        obs, r, term, trunc, info = env.step(act, repeat=cfg["repeat"])
        _check_obs(obs, trace["obs"][0].shape[0])
        r = np.asarray(r, np.float64)
        rew_sum[k - 1] = r.sum()
        ret_drone += r
        flg = np.asarray(term, np.int64) + 2 * np.asarray(trunc, np.int64)
        it = _vec_ints(info, cfg, n)
        code = np.asarray(info["outcome"], np.int64)
        parts = [obs, flg, code, it]
        if "done_index" in info:
            idx = np.asarray(info["done_index"], np.int64)
            lengths = np.asarray(info["episode_length"], np.int64)[idx]
            fo = np.asarray(info["final_observation"])[idx]
            parts += [idx, lengths, fo]
            for j, i in enumerate(idx):
                ends.append([k, i, code[i], lengths[j], it[i, 0], it[i, 1]])
                end_ret.append(float(np.asarray(info["episode_return"])[i]))
                end_obs.append(fo[j])
            count[idx] += 1
            pol.new_episode(idx, [(SEED0 + i) * 1000 + int(count[i]) for i in idx])
        keysets.add(_keyset(info))
        for p in parts:
            h.update(np.ascontiguousarray(p).tobytes())
        tg.append(tags(obs[:1], flg[:1] + 4 * (k % 61)))
        if trace_done < N_FULL:
            trace["act"].append(act[0].copy())
            trace["rew"].append(r[0])
            trace["flags"].append(flg[0])
            trace["info"].append([code[0]] + list(it[0]))
            trace["obs"].append(obs[0].copy())  # after an end: the next episode's reset obs
            if flg[0] != 0:
                trace["final_obs"].append(np.array(info["final_observation"][0]))
                trace_done += 1
    E = np.array(ends, np.int64).reshape(-1, 6)
    codes = VEC_CODES[cfg["env"]]
    tg = fold(np.concatenate(tg))
    out = {"xg_stream_sha": _digest(h), "xg_info_keys": np.array(sorted(keysets), dtype="U"),
           "d_tags": tg,
           "d_tag_off": np.array([0, len(tg)], np.int64),
           "x_end_call": E[:, 0], "x_end_drone": E[:, 1], "x_vec_code": E[:, 2],
           "x_outcome": np.array([outcome_code(codes[c]) for c in E[:, 2]], np.int64),
           "x_length": E[:, 3], "x_target": E[:, 4], "x_gates_passed": E[:, 5],
           "x_final_observation": np.array(end_obs, np.float32),
           "f_ret": np.array(end_ret), "fg_reward_per_call": rew_sum,
           "fg_return_per_drone": ret_drone, "fg_final_state": _vec_state(env, cfg),
           "x_full_index": np.array([0], np.int64),
           "full0_x_obs": np.array(trace["obs"], np.float32),
           "full0_x_act": np.array(trace["act"], np.float32),
           "full0_x_final_obs": np.array(trace["final_obs"], np.float32),
           "full0_f_rew": np.array(trace["rew"], np.float64),
           "full0_x_term": (np.array(trace["flags"]) & 1).astype(bool),
           "full0_x_trunc": (np.array(trace["flags"]) & 2).astype(bool),
           "full0_x_info": np.array(trace["info"], np.int64),
           "full0_m_info_names": np.array(["outcome", "target", "gates_passed", "passed"])}
    return out


RUNNERS = {"single": run_single, "ros": run_ros, "vec": run_vec, "autoreset": run_autoreset}


def run_config(cfg, full_idx=None):
    """The configuration's fixture arrays (``full_idx``: which episodes to store in full; None
    chooses them, as when recording)."""
    out = RUNNERS[cfg["runner"]](cfg, full_idx)
    out["m_outcome_names"] = np.array(OUTCOME_NAMES)
    out["m_modules"] = np.array(json.dumps(module_files()))
    return out


def replay(name, full_idx=None):
    """:func:`run_config` by configuration name (the test's worker processes call this)."""
    return run_config(config_by_name(name), full_idx)


def histogram(arrays):
    codes = arrays["x_outcome"]
    return {OUTCOME_NAMES[c]: int((codes == c).sum()) for c in np.unique(codes)}


# -- comparison --------------------------------------------------------------------------------
def _fmt(v, limit=12):
    a = np.asarray(v)
    if a.dtype == np.uint8 and a.ndim >= 1 and a.shape[-1] == 32:
        return hexdigest(a)[:16] + "..."
    if a.ndim == 0:
        return repr(a.item())
    if a.size > limit:
        return np.array2string(a.ravel()[:limit], precision=17, separator=", ") + " ..."
    return np.array2string(a, precision=17, separator=", ", max_line_width=160)


#: Info keys the code may have added since recording (every recorded key must still be there;
#: any other change of a key set fails). Issue 17 ("one task") added, and docs/course.md says:
#: ``tau`` to GateCourse-v0's last step (as GateFlight-v0's), ``target``, ``gates_passed`` and
#: ``passed`` to VecGateFlight's steps (as VecGateCourse's).
ADDED_INFO_KEYS = frozenset({"tau", "target", "gates_passed", "passed"})


def _keyset_of(text):
    return frozenset(k for part in str(text).split("|") for k in part.split(",") if k)


def _keys_added_only(a, b):
    """Every recorded key set (string ``"k1,k2"``, ``|`` between alternatives) is contained
    in the replay's: element by element, or (a whole run's sorted key sets) one for one."""
    ra, rb = [_keyset_of(t) for t in a.ravel()], [_keyset_of(t) for t in b.ravel()]
    if len(ra) != len(rb):
        return False

    def fits(x, y):
        return x <= y and y - x <= ADDED_INFO_KEYS

    if all(fits(x, y) for x, y in zip(ra, rb)):
        return True
    left = list(rb)
    for x in ra:
        hit = next((y for y in left if fits(x, y)), None)
        if hit is None:
            return False
        left.remove(hit)
    return True


def _differs(key, a, b):
    """None if equal under the key's rule, else a short reason."""
    a, b = np.asarray(a), np.asarray(b)
    if key in COURSE_LABEL_KEYS and a.dtype.kind == "U":  # recorded labels, spelt today
        a = np.array([course_arg(v) for v in a.ravel().tolist()], dtype="U").reshape(a.shape)
    if key.endswith("_keys") and a.dtype.kind == "U" and b.dtype.kind == "U":
        return None if _keys_added_only(a, b) else (
            "info keys removed or changed (only %s may be added)" % sorted(ADDED_INFO_KEYS))
    if a.shape != b.shape:
        return "shape %s != %s" % (a.shape, b.shape)
    if key.startswith(("f_", "fg_")) or "_f_" in key:
        if not np.allclose(a, b, rtol=RTOL, atol=ATOL, equal_nan=True):
            return "float values differ (rtol=atol=%g)" % RTOL
        return None
    if a.dtype.kind == "U" and b.dtype.kind == "U":  # the width of a str dtype is no matter
        return None if np.array_equal(a, b) else "values differ"
    if a.dtype != b.dtype:
        return "dtype %s != %s" % (a.dtype, b.dtype)
    if not np.array_equal(a, b):
        return "values differ"
    return None


def _per_episode(key):
    return key.startswith(("x_", "f_")) and key not in ("x_full_index",)


def compare(cfg, ref, new):
    """Mismatches between a fixture ``ref`` and a replay ``new`` (dicts of arrays): a list of
    text blocks, empty when they agree."""
    problems = []
    compared = [k for k in ref if k.startswith(("x_", "f_", "xg_", "fg_"))]
    missing = sorted(set(compared) - set(new))
    if missing:
        problems.append("keys missing in the replay: %s" % missing)
    bad = {}
    for k in compared:
        if k in new:
            why = _differs(k, ref[k], new[k])
            if why:
                bad[k] = why
    if bad:
        lines = ["%s: %s" % (k, w) for k, w in sorted(bad.items())]
        problems.append("differing fields:\n  " + "\n  ".join(lines))
        problems.append(_first_episode_diff(cfg, ref, new, bad))
    problems += _full_diffs(cfg, ref, new)
    return problems


_CONTEXT = ("x_seed", "x_end_drone", "x_end_call", "x_outcome", "x_length")


def _first_episode_diff(cfg, ref, new, bad):
    """The first episode in which a per-episode field differs: its differing fields (and a
    little context), then where its observations first differ."""
    lines = []
    glob = sorted(k for k in bad if not _per_episode(k) or np.ndim(ref[k]) == 0)
    for k in glob:
        if k not in new:
            continue
        if k.endswith("_keys"):  # key sets: name them
            a, b = set(np.asarray(ref[k]).tolist()), set(np.asarray(new[k]).tolist())
            lines.append("whole run %s: only recorded %s; only now %s"
                         % (k, sorted(a - b), sorted(b - a)))
        else:
            lines.append("whole run %s: expected %s, actual %s" % (k, _fmt(ref[k]),
                                                                   _fmt(new[k])))
    keys = [k for k in bad if k not in glob and k in new and np.ndim(new[k]) >= 1]
    if not keys:
        if cfg["runner"] == "autoreset" and "xg_stream_sha" in bad:
            lines.append(_locate(cfg, ref, new, 0))
        return "\n".join(lines)
    n = min(min(len(ref[k]), len(new[k])) for k in keys)
    first, which = None, []
    for i in range(n):
        which = [k for k in keys if _differs(k, ref[k][i], new[k][i])]
        if which:
            first = i
            break
    if first is None:
        lines.append("the per-episode fields agree over the first %d entries; their numbers "
                     "differ: %s" % (n, {k: (len(ref[k]), len(new[k])) for k in keys}))
        return "\n".join(lines)
    i = first
    lines.append("first differing %s: %d%s" % (
        "episode end (autoreset run)" if cfg["runner"] == "autoreset" else "episode", i,
        "" if "x_seed" not in ref else " (seed %d)" % int(ref["x_seed"][i])))
    show = [k for k in _CONTEXT if k in ref and k in new and k not in which] + sorted(which)
    for k in show:
        if len(ref[k]) <= i or len(new[k]) <= i:
            continue
        mark = "  <-- differs" if k in which else ""
        lines.append("  %-24s expected %s" % (k, _fmt(ref[k][i])))
        lines.append("  %-24s actual   %s%s" % ("", _fmt(new[k][i]), mark))
    others = sorted(set(bad) - set(which) - set(glob))
    if others:
        lines.append("  (differing in other episodes too: %s)" % ", ".join(others))
    if "x_obs_sha" in which or cfg["runner"] == "autoreset":
        lines.append(_locate(cfg, ref, new, i))
    else:
        lines.append("  its observations agree (same sha256 of the whole stream)")
    return "\n".join(lines)


def _tags_of(arr, i):
    off = arr["d_tag_off"]
    if i + 1 >= len(off):
        return None
    return arr["d_tags"][off[i]:off[i + 1]]


def _locate(cfg, ref, new, i):
    """Where episode ``i`` first differs, by the stored tags (one per :data:`TAG_BLOCK`
    observations); the replay's values there (and the fixture's for a full episode)."""
    a, b = _tags_of(ref, i), _tags_of(new, i)
    if cfg["runner"] == "autoreset":
        k = _first_mismatch(a, b)
        if k is None:
            return "  drone 0's stream agrees (another drone differs)"
        return ("  drone 0's stream first differs within step calls %d..%d (0 = the reset)"
                % (k * TAG_BLOCK, k * TAG_BLOCK + TAG_BLOCK - 1))
    if a is None or b is None:
        return "  (no per-step tags)"
    k = _first_mismatch(a, b)
    if k is None:
        return "  the observation tags agree over the whole episode (discrete info differs?)"
    lo, hi = k * TAG_BLOCK, k * TAG_BLOCK + TAG_BLOCK - 1
    text = ["  first differing observation: within steps %d..%d (0 = the reset observation; "
            "the fixture keeps one tag per %d)" % (lo, hi, TAG_BLOCK)]
    try:
        rerun = run_config(cfg, full_idx=[i]) if cfg["runner"] == "vec" else \
            rerun_episode(cfg, i)
    except Exception as e:  # the diff must not hide the mismatch
        return "\n".join(text + ["  (re-running the episode failed: %r)" % e])
    obs, act, rew = rerun["full0_x_obs"], rerun["full0_x_act"], rerun["full0_f_rew"]
    full = [int(j) for j in np.asarray(ref["x_full_index"])]
    pos = full.index(i) if i in full else None
    text.append("  the replay there (observation after step s; action and reward of step s):")
    for st in range(max(lo - 1, 0), min(hi, len(obs) - 1) + 1):
        line = "    step %4d obs %s" % (st, _fmt(obs[st], 16))
        if st >= 1:
            line += "\n              act %s reward %r" % (_fmt(act[st - 1]), float(rew[st - 1]))
        text.append(line)
        if pos is not None and st < len(ref["full%d_x_obs" % pos]):
            text.append("    expected obs %s" % _fmt(ref["full%d_x_obs" % pos][st], 16))
    if pos is None:
        text.append("  (the fixture has this episode only as hashes and tags; the full "
                    "episodes %s are diffed step by step below)" % full)
    return "\n".join(text)


def rerun_episode(cfg, i):
    """Episode ``i`` of a single / ros configuration again, recorded in full (``full0_*``)."""
    if cfg["runner"] == "single":
        env, final_state = make_single_env(cfg)
        kind = cfg["env"]
    else:
        _, env, final_state = make_ros_env(cfg)
        kind = "ros_" + cfg["env"]
    ep = run_episode(env, SEED0 + i, kind, cfg["repeat"], final_state, keep=True)
    return {"full0_" + k: v for k, v in ep["full"].items()}


def _first_mismatch(a, b):
    n = min(len(a), len(b))
    d = np.flatnonzero(np.asarray(a[:n]) != np.asarray(b[:n]))
    if d.size:
        return int(d[0])
    return None if len(a) == len(b) else n


def _full_diffs(cfg, ref, new):
    """Step-by-step diff of each stored full episode against the replay's."""
    out = []
    idx = list(np.asarray(ref.get("x_full_index", [])))
    for j, i in enumerate(idx):
        pre = "full%d_" % j
        keys = sorted(k[len(pre):] for k in ref if k.startswith(pre) and "_m_" not in "_" + k)
        first, why = None, []
        for k in keys:
            if k.startswith("m_"):
                continue
            a, b = ref[pre + k], new.get(pre + k)
            if b is None:
                why.append("%s missing in the replay" % k)
                continue
            a, b = np.asarray(a), np.asarray(b)
            if a.ndim == 0 or b.ndim == 0:
                if _differs(k, a, b):
                    why.append("%s: expected %s, actual %s" % (k, _fmt(a), _fmt(b)))
                continue
            n = min(len(a), len(b))
            d = np.flatnonzero([bool(_differs(k, a[r], b[r])) for r in range(n)])
            s = int(d[0]) if d.size else (None if len(a) == len(b) else n)
            if s is not None:
                why.append("%s first differs at row %d (lengths %d / %d)" % (k, s, len(a), len(b)))
                first = s if first is None else min(first, s)
        if not why:
            continue
        label = ("drone 0's first %d episodes" % N_FULL if cfg["runner"] == "autoreset"
                 else "episode %d (seed %d)" % (i, SEED0 + i))
        lines = ["full %s differs: %s" % (label, "; ".join(why))]
        if first is not None:
            lines.append("  at row %d (obs row 0 is the reset observation; act / rew / info row "
                         "s is step s+1):" % first)
            for k in keys:
                if k.startswith("m_") or (k != "x_obs" and not any(
                        w.startswith(k + " ") for w in why)):
                    continue
                a, b = np.asarray(ref[pre + k]), np.asarray(new.get(pre + k, []))
                if a.ndim == 0:
                    continue
                for s in range(max(first - 1, 0), first + 2):
                    ea = _fmt(a[s], 16) if s < len(a) else "(ended)"
                    eb = _fmt(b[s], 16) if s < len(b) else "(ended)"
                    same = (s >= len(a) and s >= len(b)) or (
                        s < len(a) and s < len(b) and not _differs(k, a[s], b[s]))
                    mark = "" if same else "   <-- differs"
                    lines.append("  %-8s row %4d expected %s" % (k, s, ea))
                    lines.append("  %-8s          actual   %s%s" % ("", eb, mark))
        out.append("\n".join(lines))
    return out


# -- files -------------------------------------------------------------------------------------
def save(path, arrays):
    np.savez_compressed(path, **arrays)


def load(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
