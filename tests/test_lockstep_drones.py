"""Issue 22: N drones in one lockstep gate_sim node (``~drones``, gate_sim.ros.lockstep_node's
VecLockstepNode) and the training bridge over them (gate_td3.bridge_env.GateBridgeVecEnv), wired
in one process without a ROS master (the messages go through their wire format, as
tests/parity/parity_lib.wire hands them over; tests/test_lockstep_drones_ros.py does it through
ROS):

* ``~drones`` is read and validated (1..64, an integer; empty is the default 1);
* the topic names: drone i's are the single vehicle's below ``/drone_<i>``
  (gate_sim.ros.interface.drone_ns / in_ns), one drone keeps today's;
* parity: for the same master seed, drone i through the node and bridge equals drone i of the
  local backend's vectorised env (gate_td3.backends.local_backend: seed + i), on the single gate
  and on courses (8, 12 and 16 inputs), for 1, 4 and 32 drones: outcomes, done indices and info
  identical, states within 1e-9, observations within 1e-6, with same-step autoreset and action
  repeat;
* VecGateCourse.reset_drones is the same-step autoreset's episode start, and seed s + i for
  drone i gives reset(seed=s);
* the node's clock waits for all N commands; a missing one is reported naming the drone; a
  per-drone reset cannot switch between the single gate and a course, a reset of all can.
"""
import functools

import numpy as np
import pytest
from workspace import require

# a missing workspace fails, not skips, this module (tests/workspace.py)
rospy = require("rospy")
require("gate_sim.srv")  # the generated messages of the built devel space

from parity.parity_lib import Pub, ros_modules, wire  # noqa: E402

from gate_sim.core import spec  # noqa: E402
from gate_sim.envs.course_vec_env import VecGateCourse, VecGateFlight  # noqa: E402
from gate_sim.ros import interface  # noqa: E402
from gate_sim.ros.interface import ParamError  # noqa: E402
from gate_sim.ros.sim_params import read_params  # noqa: E402
from gate_td3.backends import local_backend  # noqa: E402
from gate_td3.bridge_env import GateBridgeVecEnv  # noqa: E402
from gate_td3.config import TrainConfig  # noqa: E402


class _Log:
    def __init__(self):
        self.errors, self.warnings = [], []

    def logerr(self, fmt, *args):
        self.errors.append(fmt % args if args else fmt)

    def logwarn(self, fmt, *args):
        self.warnings.append(fmt % args if args else fmt)


class _NoSubscriber(Pub):
    def get_num_connections(self):
        return 0


def wire_drones(params, drones, course=None, observation="gate", config=None, batched=False,
                send_config=False):
    """A lockstep node of ``drones`` drones and a GateBridgeVecEnv over them, talking through
    in-memory publishers (one per drone and topic, as the node's start() makes them; with
    ``batched`` the bridge's batched option: ``~commands`` and ``~states``; with
    ``send_config`` the bridge sends ``config`` with every reset, as the trainer's does)."""
    if drones == 1:  # the one-drone node, as today (parity_lib.wire)
        node, bridge = wire(params, course, observation, config)
        vec = GateBridgeVecEnv(1, connect=False, config=bridge.config, send_config=send_config,
                               **({} if course is None else
                                  {"course": course, "observation": observation}))
        bridge.config_request = vec.envs[0].config_request
        vec.envs = [bridge]
        return node, vec
    rospy, PoseStamped, TwistStamped, EpisodeOutcome, ResetRequest_, ResetResponse = \
        ros_modules()
    from std_msgs.msg import Float64MultiArray, String

    from gate_sim.ros.lockstep_node import VecLockstepNode

    p = dict(params, drones=drones)
    node = VecLockstepNode(read_params(p.get))
    node._rospy = rospy
    node._clock_pub = None
    node._pose_msgs = [PoseStamped() for _ in range(drones)]
    node._twist_msgs = [TwistStamped() for _ in range(drones)]
    node.cmd_topics = [interface.in_ns(ns, interface.CMD_TOPIC) for ns in node.namespaces]
    node._outcome_cls, node._response_cls, node._fault_cls = (EpisodeOutcome, ResetResponse,
                                                              String)
    node._fault_pub = Pub()
    kw = {} if course is None else {"course": course, "observation": observation}
    g = node.gate
    vec = GateBridgeVecEnv(drones, connect=False, gate_x=g.x, gate_y=g.y, gate_z=g.z,
                           gate_yaw=g.yaw, config=config or node.config, timeout_s=5.0,
                           batched=batched, send_config=send_config, **kw)
    node._states_msg = Float64MultiArray()
    node._states_pub = Pub(vec._on_states) if batched else _NoSubscriber()
    if batched:
        vec._batch_pub, vec._batch_msg = Pub(node._on_batch_cmd), Float64MultiArray()
    node._pose_pubs = [Pub(e._on_pose) for e in vec.envs]
    node._vel_pubs = [Pub(e._on_vel) for e in vec.envs]
    node._outcome_pubs = [Pub(e._on_outcome) for e in vec.envs]
    for i, e in enumerate(vec.envs):
        e._cmd_msg, e._req_cls = TwistStamped(), ResetRequest_
        e._cmd_pub = Pub(functools.partial(lambda i, m: node._on_drone_cmd(m, i), i))
        e._call_reset = functools.partial(node._on_reset_drone, i)
        e._connected = True
    vec._call_all = node._on_reset
    with node._lock:
        node._begin_all(node.params.seed, None, node.params.course_source)
    return node, vec


def _clear(node):
    pubs = ([node._pose_pub, node._vel_pub, node._outcome_pub] if hasattr(node, "_pose_pub")
            else node._pose_pubs + node._vel_pubs + node._outcome_pubs)
    for p in pubs:
        p.sent.clear()


def policy(obs, rng, k):
    """A noisy PD toward the target gate, sometimes off into the frame or the floor."""
    o = np.asarray(obs, dtype=np.float64)
    x, y, z, yaw, vx, vy, vz, wz = o[:, :8].T
    cmd = np.stack([np.full(len(o), 1.6), -1.5 * y - 0.3 * vy, -1.5 * z - 0.3 * vz,
                    -2.0 * yaw - 0.2 * wz], axis=1)
    a = spec.unscale_command(cmd) + rng.normal(0.0, 0.25, (len(o), 4))
    wild = (np.arange(len(o)) + k // 150) % 2 == 1
    a[wild, 1] = 1.0  # these drones veer off for a while: crashes, out of bounds
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def local_twin(drones, course, observation, stochastic, seed, sim=None):
    """The local backend's vectorised env of the same task (gate_td3.backends.local_backend)
    and its TrainConfig (``sim``: its simulator overrides)."""
    cfg = TrainConfig(num_envs=drones, stochastic=stochastic, course=course or "",
                      observation=observation if course else "gate", seed=seed, sim=sim or {})
    return local_backend(cfg), cfg


def compare_with_local(ros, local, seed, steps, repeat, after_step=None):
    """Step ``ros`` and ``local`` with the same actions (from the local observations) from
    ``reset(seed)``; assert drone i of one is drone i of the other. Returns ``(episode ends,
    outcome codes seen)``."""
    assert ros.num_envs == local.num_envs and ros.obs_dim == local.obs_dim
    o_l, _ = local.reset(seed=seed)
    o_r, _ = ros.reset(seed=seed)
    assert o_r.dtype == np.float32 and o_r.shape == o_l.shape
    np.testing.assert_allclose(o_r, o_l, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ros.world_state, local.world_state, rtol=0, atol=1e-9)
    rng = np.random.default_rng(3)
    ends, outcomes = 0, set()
    for k in range(steps):
        act = policy(o_l, rng, k)
        o_l, r_l, te_l, tr_l, i_l = local.step(act, repeat)
        o_r, r_r, te_r, tr_r, i_r = ros.step(act, repeat)
        where = "step %d" % k
        np.testing.assert_array_equal(i_r["outcome"], i_l["outcome"], where)
        np.testing.assert_array_equal(te_r, te_l, where)
        np.testing.assert_array_equal(tr_r, tr_l, where)
        for key in ("target", "gates_passed", "passed"):
            np.testing.assert_array_equal(i_r[key], i_l[key], "%s %s" % (where, key))
        np.testing.assert_allclose(r_r, r_l, rtol=0, atol=1e-9, err_msg=where)
        np.testing.assert_allclose(o_r, o_l, rtol=0, atol=1e-6, err_msg=where)
        np.testing.assert_allclose(ros.world_state, local.world_state, rtol=0, atol=1e-9,
                                   err_msg=where)
        assert ("done_index" in i_r) == ("done_index" in i_l), where
        if "done_index" in i_l:
            idx = i_l["done_index"]
            np.testing.assert_array_equal(i_r["done_index"], idx, where)
            np.testing.assert_allclose(i_r["final_observation"][idx],
                                       i_l["final_observation"][idx], rtol=0, atol=1e-6)
            np.testing.assert_allclose(i_r["episode_return"][idx], i_l["episode_return"][idx],
                                       rtol=0, atol=1e-8)
            np.testing.assert_array_equal(i_r["episode_length"][idx],
                                          i_l["episode_length"][idx])
            ends += len(idx)
            outcomes.update(i_l["outcome"][idx].tolist())
        if after_step is not None:
            after_step()
    return ends, outcomes


#: the single gate of the parity runs (a yawed gate off the origin)
GATE = {"gate_x": 1.0, "gate_y": -0.5, "gate_z": 1.5, "gate_yaw": 0.4}


def run_parity(drones, course, observation, stochastic, steps, repeat, seed=11, batched=False):
    local, cfg = local_twin(drones, course, observation, stochastic, seed)
    params = {"stochastic": stochastic, "seed": 7}
    if course is None:
        params.update(GATE)
        node, ros = wire_drones(params, drones, batched=batched)
    else:
        node, ros = wire_drones(params, drones, course, observation, batched=batched)
    ends, outcomes = compare_with_local(ros, local, cfg.seed, steps, repeat,
                                        lambda: _clear(node))
    return node, ros, ends, outcomes


@pytest.mark.parametrize("drones", [1, 4, 32])
@pytest.mark.parametrize("repeat", [1, 3])
def test_single_gate_drone_i_through_ros_is_drone_i_of_the_local_backend(drones, repeat):
    steps = {1: 900, 4: 500, 32: 250}[drones] // repeat
    node, ros, ends, outcomes = run_parity(drones, None, "gate", True, steps, repeat)
    assert ends >= 2 and len(outcomes) >= 2, (ends, outcomes)
    if drones > 1:
        assert node.periods >= steps and node.repeated == 0 and not node.faults


@pytest.mark.parametrize("drones", [1, 4, 32])
@pytest.mark.parametrize("course,observation,repeat", [
    ("random:3", "gate+next", 1), ("slalom", "gate", 3), ("random:3", "gate+next+passed", 1)])
def test_course_drone_i_through_ros_is_drone_i_of_the_local_backend(drones, course,
                                                                    observation, repeat):
    steps = {1: 900, 4: 500, 32: 250}[drones] // repeat
    _, _, ends, outcomes = run_parity(drones, course, observation, True, steps, repeat)
    assert ends >= 1, (ends, outcomes)


@pytest.mark.parametrize("drones, course, observation, repeat", [
    (4, None, "gate", 1), (32, None, "gate", 3), (4, "random:3", "gate+next", 1),
    (32, "slalom", "gate", 1), (4, "random:3", "gate+next+passed", 1)])
def test_the_batched_option_is_drone_i_of_the_local_backend_too(drones, course, observation,
                                                                 repeat):
    """GateBridgeVecEnv(batched=True): one ~commands and one ~states message per period (the
    course-frame states as float64: the states are the local env's bits)."""
    steps = {4: 400, 32: 200 if course is None else 500}[drones] // repeat
    node, ros, ends, _ = run_parity(drones, course, observation, True, steps, repeat,
                                    batched=True)
    assert ends >= 1 and node.periods >= steps
    # the per-drone topics keep publishing in the batched option
    ros.step(np.zeros((drones, 4), np.float32))
    assert all(len(p.sent) >= 1 for p in node._pose_pubs + node._vel_pubs)


def test_deterministic_single_gate_parity_four_drones():
    run_parity(4, None, "gate", False, 300, 1)


# -- the vectorised env's per-drone reset ----------------------------------------------------------
@pytest.mark.parametrize("course", ["paper", "random:3"])
def test_reset_drones_is_the_same_step_autoreset_and_seed_plus_i_is_reset(course):
    def make(autoreset):
        if course == "paper":
            return VecGateFlight(6, stochastic=True, autoreset=autoreset)
        return VecGateCourse(6, course=course, stochastic=True, autoreset=autoreset)

    a, b = make(True), make(False)
    oa, _ = a.reset(seed=5)
    b.reset(seed=99)
    ob = b.reset_drones(range(6), seeds=[5 + i for i in range(6)])
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(a.world_state, b.world_state)
    rng = np.random.default_rng(0)
    ends = 0
    for k in range(500):
        act = rng.uniform(-1, 1, (6, 4))
        act[:, 0] = 0.6
        ra, rb = a.step(act), b.step(act)
        ob = rb[0]
        if "done_index" in rb[4]:
            idx = rb[4]["done_index"]
            ends += len(idx)
            assert not b.active[idx].any()
            ob = ob.copy()
            ob[idx] = b.reset_drones(idx)
            assert b.active.all()
        np.testing.assert_array_equal(ra[0], ob)
        np.testing.assert_array_equal(a.world_state, b.world_state)
        np.testing.assert_array_equal(ra[1], rb[1])
    assert ends >= 3
    with pytest.raises(ValueError, match="indices"):
        b.reset_drones([6])


# -- parameters and names --------------------------------------------------------------------------
@pytest.mark.parametrize("value, expected", [(None, 1), ("", 1), (1, 1), (4, 4), (64, 64),
                                             (4.0, 4)])
def test_drones_param(value, expected):
    p = {} if value is None else {"drones": value}
    assert read_params(p.get).drones == expected


@pytest.mark.parametrize("value, why", [(0, ">= 1"), (-3, ">= 1"), (65, "<= 64"),
                                        ("four", "integer"), (2.5, "integer"), (True, "integer"),
                                        ("4", "integer")])
def test_bad_drones_param_names_it(value, why):
    with pytest.raises(ParamError, match=r"~drones.*%s" % why):
        read_params({"drones": value}.get)


def test_more_drones_need_lockstep():
    with pytest.raises(ParamError, match="~drones.*lockstep"):
        read_params({"drones": 2, "mode": "realtime"}.get)


def test_drone_names():
    assert interface.drone_ns(3) == "drone_3"
    assert interface.in_ns("drone_3", interface.CMD_TOPIC) == \
        "/drone_3/mavros/setpoint_velocity/cmd_vel"
    assert interface.in_ns("drone_0", interface.pose_topic("drone")) == \
        "/drone_0/vrpn_client_node/drone/pose"
    assert interface.in_ns("drone_1", "~reset") == "~drone_1/reset"
    for name in (interface.CMD_TOPIC, "~outcome"):
        assert interface.in_ns("", name) == name
    one = GateBridgeVecEnv(1, connect=False).envs[0]
    assert (one.cmd_topic, one.pose_topic, one.velocity_topic, one.reset_service,
            one.outcome_topic) == (interface.CMD_TOPIC, "/vrpn_client_node/drone/pose",
                                   interface.VELOCITY_TOPIC, "/gate_sim/reset",
                                   "/gate_sim/outcome")
    e = GateBridgeVecEnv(3, connect=False).envs[2]
    assert (e.cmd_topic, e.pose_topic, e.velocity_topic, e.reset_service, e.outcome_topic) == (
        "/drone_2/mavros/setpoint_velocity/cmd_vel", "/drone_2/vrpn_client_node/drone/pose",
        "/drone_2/mavros/local_position/velocity_local", "/gate_sim/drone_2/reset",
        "/gate_sim/drone_2/outcome")


# -- the node's lockstep, timeouts and resets ------------------------------------------------------
def test_the_clock_waits_for_every_drone_and_a_missing_one_is_named(monkeypatch):
    node, ros = wire_drones({"drone_timeout": 0.2}, 3)
    ros.reset(seed=0)
    log = _Log()
    monkeypatch.setattr(rospy, "logerr", log.logerr)
    tick = node._tick
    ros.envs[0]._send(np.zeros(4, np.float32))
    ros.envs[2]._send(np.zeros(4, np.float32))
    assert node._tick == tick and node.missing_drones() == [1]
    import threading
    import time

    node._stop.clear()
    t = threading.Thread(target=node._watch, daemon=True)
    t.start()
    time.sleep(0.6)
    node._stop.set()
    t.join()
    assert len(node.faults) == 1 and log.errors == node.faults
    assert "drone_1" in node.faults[0] and "drone_0" not in node.faults[0]
    assert "/drone_1/mavros/setpoint_velocity/cmd_vel" in node.faults[0]
    assert node._fault_pub.sent[0].data == node.faults[0]
    ros.envs[1]._send(np.zeros(4, np.float32))  # the period completes
    assert node._tick == tick + 1 and node.missing_drones() == []
    for e in ros.envs:
        e._finish_step()


def test_a_drone_reset_cannot_switch_rules_a_reset_of_all_can():
    # the node flies the single gate (no ~course), the bridge a course: one drone's reset refuses,
    # the bridge's reset (all drones first) switches, and drone i is the local env's drone i
    node, single = wire_drones({}, 2)
    assert node.vec.rules.outcome_names[1] == "success"
    ros = GateBridgeVecEnv(2, connect=False, course="slalom", observation="gate")
    for i, (e, old) in enumerate(zip(ros.envs, single.envs)):
        for k in ("_cmd_msg", "_req_cls", "_cmd_pub", "_call_reset", "_connected"):
            setattr(e, k, getattr(old, k))
        node._pose_pubs[i].deliver = e._on_pose
        node._vel_pubs[i].deliver = e._on_vel
        node._outcome_pubs[i].deliver = e._on_outcome
    req = ros.envs[0]._req_cls()
    req.seed, req.course = -1, ros.envs[0]._course_request
    with pytest.raises(rospy.ServiceException, match="drone_0.*reset all drones"):
        node._on_reset_drone(0, req)
    req.course = "no_such_course"
    with pytest.raises(rospy.ServiceException, match="no_such_course"):
        node._on_reset_drone(1, req)
    ros._call_all = node._on_reset
    obs, _ = ros.reset(seed=4)
    assert node.vec.rules.outcome_names[1] == "finished"
    local = VecGateCourse(2, course="slalom", observation="gate", stochastic=False)
    o_l, _ = local.reset(seed=4)
    np.testing.assert_allclose(obs, o_l, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ros.world_state, local.world_state, rtol=0, atol=1e-9)


#: a trainer's simulator model unlike the node's own (the robust preset's randomisation, and the
#: plant mix with a fresh velocity estimate)
TRAINER_SIM = {"tau_low_s": [0.175, 0.175, 0.04, 0.04], "tau_high_s": [0.9, 0.9, 0.26, 0.26],
               "latency_steps_min": 0, "latency_steps_max": 3, "noise_scale": 1.5}
MIX_SIM = {"plant_randomize": True, "plant_accel_limit_range": [[2.5, 6.0]] * 4,
           "latency_steps_max": 2}


@pytest.mark.parametrize("drones, course, sim", [
    (1, None, TRAINER_SIM), (4, None, TRAINER_SIM), (4, "random:3", TRAINER_SIM),
    (4, "random:3", MIX_SIM), (1, "slalom", MIX_SIM)])
def test_the_trainers_sim_config_reaches_the_nodes_episodes(drones, course, sim):
    """Issue 22 item 4: the bridge sends the trainer's model with every reset (the reset's
    sim_config) and the node's episodes follow it: drone i is drone i of the local backend
    with that model, though the node's own (~stochastic false, no latency) differs."""
    from gate_td3.backends import sim_config

    local, cfg = local_twin(drones, course, "gate", True, 5, sim)
    params = {"stochastic": False, "seed": 7}
    if course is None:
        params.update(GATE)
    node, ros = wire_drones(params, drones, course, "gate", config=sim_config(cfg),
                            send_config=True)
    assert not node.config.stochastic and node.config.latency_steps_max == 0
    ends, _ = compare_with_local(ros, local, cfg.seed, 300, 3, lambda: _clear(node))
    assert ends >= 1
    flown = node._configs[node._config_key]
    assert flown.to_dict() == sim_config(cfg).to_dict()
    # the drawn response times and latencies are the trainer's, outside the node's own model
    taus = ros.envs[0]._tau if drones == 1 else node.vec.tau
    assert not np.allclose(taus, node.config.tau_nominal_s)


def test_without_the_trainers_model_the_node_flies_its_own():
    """The parity above can fail: a bridge that does not send its model (sim_config "") gets
    the node's own, and drone 0 leaves the local backend's with the trainer's model."""
    from gate_td3.backends import sim_config

    local, cfg = local_twin(4, None, "gate", True, 5, TRAINER_SIM)
    params = dict(GATE, stochastic=False, seed=7)
    node, ros = wire_drones(params, 4, config=sim_config(cfg), send_config=False)
    with pytest.raises(AssertionError):
        compare_with_local(ros, local, cfg.seed, 50, 3, lambda: _clear(node))
    assert node._config_key == ""


def test_a_bad_sim_config_in_a_reset_is_refused_naming_it():
    node, ros = wire_drones(dict(GATE, seed=7), 2)
    req = ros.envs[0]._req_cls()
    req.seed = 1
    for text, words in [("{no_such_key: 1}", "no_such_key"), ("[1, 2]", "mapping"),
                        ("{ts_s: 0.01}", "ts_s 0.01 s is not the node's 0.02 s"),
                        ("{noise_scale: -1}", "noise_scale"), ("{a: [", "invalid YAML")]:
        req.sim_config = text
        with pytest.raises(rospy.ServiceException, match="sim_config.*" + words):
            node._on_reset(req)
        with pytest.raises(rospy.ServiceException, match="sim_config.*" + words):
            node._on_reset_drone(1, req)
    assert node._config_key == ""  # nothing changed
    # a drone's reset cannot change the model the drones fly; a reset of all can
    req.sim_config = "{tau_scale: 1.5}"
    with pytest.raises(rospy.ServiceException, match="drone_1.*reset all drones"):
        node._on_reset_drone(1, req)
    node._on_reset(req)
    assert node.vec.config.tau_scale == 1.5
    node._on_reset_drone(1, req)
    req.sim_config = ""
    with pytest.raises(rospy.ServiceException, match="cannot change"):
        node._on_reset_drone(0, req)


def test_the_one_drone_bridge_checks_its_input():
    """The ros backend's env on a one-drone node (GateBridgeVecEnv(1)): step before reset, a
    bad action shape, non-finite actions and repeat < 1 are refused; a start state is kept."""
    node, ros = wire_drones(dict(GATE, seed=7), 1)
    with pytest.raises(RuntimeError, match="reset"):
        ros.step(np.zeros((1, 4)))
    st = np.array([[-4.0, 0.5, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0]])
    obs, _ = ros.reset(seed=0, options={"state": st})
    np.testing.assert_allclose(obs, st.astype(np.float32), atol=1e-6)
    for bad, words in [(np.zeros(4), "shape"), (np.full((1, 4), np.nan), "finite")]:
        with pytest.raises(ValueError, match=words):
            ros.step(bad)
    with pytest.raises(ValueError, match="repeat"):
        ros.step(np.zeros((1, 4)), repeat=0)


@pytest.mark.parametrize("drones", [1, 3])
def test_many_models_are_forgotten_but_the_current_one_flies_on(drones):
    """The node parses each reset's sim_config once and keeps at most 17; past that it forgets
    all but its own and the current one. A bridge's model reaches it as before."""
    from gate_sim.core.sim_config import SimConfig

    mine = SimConfig(stochastic=True, tau_scale=1.3)
    node, ros = wire_drones(dict(GATE, seed=7), drones, config=mine, send_config=True)
    req = ros.envs[0]._req_cls()
    for k in range(20):
        req.seed, req.sim_config = k, "{tau_scale: %g}" % (1.0 + 0.01 * k)
        node._on_reset(req)
        assert len(node._configs) <= 17
        assert node._configs[node._config_key].tau_scale == pytest.approx(1.0 + 0.01 * k)
    req.sim_config = "{course: 1}"  # not a key: refused, the current model kept
    with pytest.raises(rospy.ServiceException, match="course"):
        node._on_reset(req)
    assert node._configs[node._config_key].tau_scale == pytest.approx(1.19)
    ros.reset(seed=0)
    ros.step(np.zeros((drones, 4), np.float32), 3)
    assert node._configs[node._config_key].to_dict() == mine.to_dict()
    assert len(node._configs) <= 17
