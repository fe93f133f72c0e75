"""Training backends and the ROS-free parts of the ROS bridge (no master needed).

* ``make_backend``: ``local`` is a VecGateFlight; an unknown name is a ValueError naming it.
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
from gate_td3.backends import make_backend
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
