"""Training backends and the ROS-free parts of the ROS bridge (no master needed).

* ``make_backend``: ``local`` is a VecGateFlight; an unknown name is a ValueError naming it.
* ``BridgeVecEnv`` over a single env reproduces ``VecGateFlight(1)`` exactly (action repeat,
  early stop at episode end, same-step autoreset, the info keys the trainer reads).
* The gate_sim node's parameter validation and the message conversions.
The topic-level behaviour (node, bridge, timeouts, training launch) is in tests/ros/*.test.
"""
import math

import numpy as np
import pytest

from gate_sim.core import frames, spec
from gate_sim.core.frames import GatePose
from gate_sim.core.reward import OUTCOMES
from gate_sim.envs.course_vec_env import VecGateFlight
from gate_sim.envs.env import GateFlightEnv
from gate_td3.backends import BridgeVecEnv, make_backend
from gate_td3.config import make_config


def test_make_backend_local_is_vec_env():
    cfg = make_config("default", overrides={"num_envs": 3, "stochastic": False,
                                            "sim": {"max_episode_steps": 123}})
    env = make_backend("local", cfg)
    assert isinstance(env, VecGateFlight)
    assert env.num_envs == 3
    assert env.config.stochastic is False
    assert env.config.max_episode_steps == 123
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 8)


def test_make_backend_local_stochastic_flag():
    cfg = make_config("default", overrides={"num_envs": 1, "stochastic": True})
    assert make_backend("local", cfg).config.stochastic is True


def test_make_backend_unknown_name():
    cfg = make_config("default")
    with pytest.raises(ValueError, match="gazebo"):
        make_backend("gazebo", cfg)


@pytest.mark.parametrize("stochastic", [False, True])
@pytest.mark.parametrize("repeat", [1, 5])
def test_bridge_vec_env_matches_vec_gate_flight(stochastic, repeat):
    """Same seed and actions: the adapter over one env equals VecGateFlight(1), autoresets
    included."""
    overrides = {"max_episode_steps": 300}
    venv = VecGateFlight(1, stochastic=stochastic, **overrides)
    bvec = BridgeVecEnv(GateFlightEnv(stochastic=stochastic, **overrides))
    o1, _ = venv.reset(seed=7)
    o2, _ = bvec.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    ends = 0
    outcomes = set()
    for k in range(1500 // repeat):
        # steer toward the gate with noise, so episodes end in different ways
        a = np.clip(np.array([[0.6, -o1[0, 1], -2.0 * o1[0, 2], -1.5 * o1[0, 3]]])
                    + rng.normal(0.0, 0.6, (1, 4)), -1.0, 1.0)
        o1, r1, t1, u1, i1 = venv.step(a, repeat)
        o2, r2, t2, u2, i2 = bvec.step(a, repeat)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-12)
        assert r2.shape == (1,) and o2.shape == (1, 8) and o2.dtype == np.float32
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(u1, u2)
        assert t2.dtype == bool and u2.dtype == bool
        np.testing.assert_array_equal(i1["outcome"], i2["outcome"])
        assert ("done_index" in i1) == ("done_index" in i2)
        if "done_index" in i1:
            ends += 1
            outcomes.add(int(i2["outcome"][0]))
            np.testing.assert_array_equal(i1["done_index"], i2["done_index"])
            np.testing.assert_array_equal(i1["final_observation"], i2["final_observation"])
            np.testing.assert_allclose(i1["episode_return"], i2["episode_return"], atol=1e-9)
            np.testing.assert_array_equal(i1["episode_length"], i2["episode_length"])
    assert ends >= 2, "the test should cover autoresets"


def test_bridge_vec_env_checks_input():
    bvec = BridgeVecEnv(GateFlightEnv())
    with pytest.raises(RuntimeError, match="reset"):
        bvec.step(np.zeros((1, 4)))
    bvec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        bvec.step(np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        bvec.step(np.full((1, 4), np.nan))
    with pytest.raises(ValueError, match="repeat"):
        bvec.step(np.zeros((1, 4)), repeat=0)


def test_bridge_vec_env_reset_with_state():
    bvec = BridgeVecEnv(GateFlightEnv())
    st = np.array([[-4.0, 0.5, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0]])
    obs, _ = bvec.reset(seed=0, options={"state": st})
    np.testing.assert_allclose(obs, st.astype(np.float32))


# -- gate_sim node parameters --------------------------------------------------------------------

def _params(**kw):
    from gate_sim.ros.sim_params import read_params

    return read_params(lambda name, default: kw.get(name, default))


def test_node_params_defaults():
    p = _params()
    assert p.mode == "lockstep" and p.body == "drone" and p.seed == 0
    assert p.gate == GatePose() and p.stochastic is False and p.publish_clock is True
    assert p.pose_topic == "/vrpn_client_node/drone/pose"


def test_node_params_values_and_sim_config(tmp_path):
    path = tmp_path / "sim.yaml"
    path.write_text("gate_sim:\n  max_episode_steps: 99\n  stochastic: false\n")
    p = _params(body="cf2", gate_x=1, gate_y=-2.5, gate_z=0.5, gate_yaw=math.pi / 2,
                stochastic=True, seed=12, sim_config=str(path))
    assert p.gate == GatePose(1.0, -2.5, 0.5, math.pi / 2)
    assert p.config.max_episode_steps == 99
    assert p.config.stochastic is True  # ~stochastic wins over the file


@pytest.mark.parametrize("name, value", [
    ("mode", "fast"), ("body", ""), ("body", "a/b"), ("gate_x", "one"), ("gate_yaw", float("nan")),
    ("gate_z", True), ("stochastic", "maybe"), ("seed", 1.5), ("sim_config", "/no/such/file.yaml"),
])
def test_node_params_errors_name_the_param(name, value):
    from gate_sim.ros.interface import ParamError

    with pytest.raises(ParamError, match="~" + name):
        _params(**{name: value})


def test_node_params_bad_sim_config_content(tmp_path):
    from gate_sim.ros.interface import ParamError

    path = tmp_path / "bad.yaml"
    path.write_text("no_such_key: 1\n")
    with pytest.raises(ParamError, match="~sim_config.*no_such_key"):
        _params(sim_config=str(path))


# -- message conversions -------------------------------------------------------------------------

def test_conversions_round_trip():
    from gate_sim.ros import ros_conversions as rc

    gate = GatePose(1.0, 2.0, 0.5, 2.0)
    state = np.array([-3.0, 0.4, -0.2, 0.7, 1.2, -0.3, 0.1, 0.25])
    pose, twist = rc.gate_state_to_msgs(state, gate, stamp=123456789012, frame_id="world")
    assert pose.header.frame_id == twist.header.frame_id == "world"
    assert pose.header.stamp == twist.header.stamp
    assert rc.stamp_nsec(pose) == 123456789012
    np.testing.assert_allclose(rc.msgs_to_gate_state(pose, twist, gate), state, atol=1e-12)
    p, yaw = rc.pose_to_numpy(pose)
    np.testing.assert_allclose(p, frames.gate_to_world_position(state[:3], gate), atol=1e-12)
    assert yaw == pytest.approx(float(frames.gate_to_world_yaw(state[3], gate)), abs=1e-12)
    v, wz = rc.twist_to_numpy(twist.twist)  # bare Twist works too
    assert wz == state[7]
    cmd = rc.command_to_twist_stamped([1.0, -2.0, 0.5, 0.3], stamp=1.5)
    np.testing.assert_array_equal(rc.twist_to_command(cmd), [1.0, -2.0, 0.5, 0.3])
    assert cmd.header.stamp.secs == 1 and cmd.header.stamp.nsecs == 500000000
    with pytest.raises(ValueError):
        rc.command_to_twist_stamped([1.0, 2.0])


def test_world_command_path_matches_scale_action():
    """bridge: action -> scale -> world; node: world -> gate -> unscale; back to the action."""
    gate = GatePose(0.0, 0.0, 0.0, -1.1)
    a = np.array([0.3, -1.0, 0.9, 0.5])
    world = frames.gate_command_to_world(spec.scale_action(a), gate)
    back = spec.unscale_command(frames.world_command_to_gate(world, gate))
    np.testing.assert_allclose(back, a, atol=1e-15)


def test_outcome_names_are_codes():
    assert OUTCOMES.index("success") == 1 and OUTCOMES.index("timeout") == 5


@pytest.mark.parametrize("overrides, words", [({"gate_offsets": True}, "gate_offsets"),
                                              ({"velocity_estimate_delay_steps": 1},
                                               "velocity_estimate_delay_steps")])
def test_the_ros_backend_refuses_what_the_bridge_cannot_train_on(overrides, words):
    """Gates off their survey and the old velocity estimate do not reach the bridge's
    observation: the ros backend stops before training, naming the setting (issue 20/22)."""
    from gate_sim.core.sim_config import SimConfig
    from gate_td3.backends import refuse_through_bridge

    refuse_through_bridge(SimConfig(), "the trainer's")  # the default passes
    with pytest.raises(ValueError, match=words):
        refuse_through_bridge(SimConfig(**overrides), "the trainer's")
