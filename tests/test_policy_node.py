"""The flight and step-test nodes without a ROS master: gate_policy.node_params (parameters, the
controller the node loads, its errors), the start-up description, the latency summary, and
gate_policy.step_test_node's parameters."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from gate_policy import node_params, policy_node, step_test_node
from gate_policy.flight import FlightParams
from gate_policy.tflite_policy import PolicyLoadError
from gate_sim.ros.interface import ParamError

ROOT = Path(__file__).resolve().parents[1]


def test_node_params_defaults_and_errors():
    s = node_params.read_params({}.get)
    assert s["controller"] == "tflite" and s["policy"].endswith(".ros/gate_td3/latest/actor.tflite")
    assert s["pose_topic"] == "/vrpn_client_node/drone/pose"
    assert s["velocity_topic"] == "/mavros/local_position/velocity_local"
    assert s["rate"] == 50.0 and s["trigger"] == "pose" and s["action_repeat"] is None
    assert s["frame_id"] == "map"
    assert FlightParams(**s["flight"]).auto_offboard is False
    s = node_params.read_params({"body": "quad7", "geofence_world": [], "auto_offboard": "true",
                                 "controller": "pd", "pd_gains": {"kp_x": 0.5}}.get)
    assert s["pose_topic"] == "/vrpn_client_node/quad7/pose"
    assert s["flight"]["geofence_world"] is None and s["flight"]["auto_offboard"] is True
    ctrl = node_params.load_node_controller(s)
    assert ctrl.kind == "pd" and ctrl.action_repeat == 1 and ctrl.policy.gains.kp_x == 0.5
    assert policy_node.describe(ctrl).startswith("PD {")
    for bad, word in [({"controller": "nn"}, "controller"), ({"rate": 0.0}, "rate"),
                      ({"trigger": "x"}, "trigger"), ({"stale_pose_s": -1.0}, "stale_pose_s"),
                      ({"gate_yaw": "a"}, "gate_yaw"), ({"action_repeat": -1}, "action_repeat"),
                      ({"velocity_source": "gps"}, "velocity_source"), ({"body": ""}, "body"),
                      ({"pd_gains": [1.0]}, "pd_gains"), ({"auto_arm": "yes"}, "auto_arm")]:
        with pytest.raises(ParamError, match=word):
            node_params.read_params(bad.get)
    with pytest.raises(ParamError, match="pd_gains"):
        node_params.load_node_controller(node_params.read_params(
            {"controller": "pd", "pd_gains": {"nope": 1.0}}.get))
    with pytest.raises(PolicyLoadError, match="not found"):
        node_params.load_node_controller(node_params.read_params(
            {"policy": "/nonexistent/actor.tflite"}.get))


def test_node_action_repeat_param_overrides_the_pd_default():
    s = node_params.read_params({"controller": "pd", "action_repeat": 3}.get)
    assert s["action_repeat"] == 3
    assert node_params.load_node_controller(s).action_repeat == 3


def test_latency_summary():
    lat = policy_node.Latency(n=100)
    assert lat.summary_ms() == [0.0, 0.0, 0.0, 0.0]
    for i in range(200):
        lat.add(i * 1e-5)
    p50, p99, mx, n = lat.summary_ms()
    assert n == 100 and lat.count == 200 and mx == pytest.approx(1.99)
    assert p50 == pytest.approx(1.495) and p99 < mx


def test_step_test_node_params():
    params, settings = step_test_node.read_params({}.get)
    assert params.axes == ("vx", "vy", "vz", "yaw_rate")
    assert settings == {"pose_topic": "/vrpn_client_node/drone/pose", "rate": 50.0,
                        "frame_id": "world", "exit_when_done": True}
    params, settings = step_test_node.read_params(
        {"axes": "vx", "step": [0.4, 0.4, 0.2, 0.4], "body": "quad", "exit_when_done": "false",
         "rate": 25}.get)
    assert params.axes == ("vx",) and params.step == (0.4, 0.4, 0.2, 0.4)
    assert settings["pose_topic"] == "/vrpn_client_node/quad/pose"
    assert settings["exit_when_done"] is False and settings["rate"] == 25.0
    for bad, word in [({"rate": 0.0}, "rate"), ({"axes": "vw"}, "axes"), ({"step": 5.0}, "step"),
                      ({"exit_when_done": "maybe"}, "exit_when_done"), ({"body": ""}, "body")]:
        with pytest.raises(ParamError, match=word):
            step_test_node.read_params(bad.get)


def test_config_yaml_is_the_node_defaults():
    """config/gate_policy.yaml names every parameter the node reads, with its built-in default."""
    cfg = yaml.safe_load((ROOT / "src" / "gate_policy" / "config" / "gate_policy.yaml").read_text())
    builtin, loaded = node_params.read_params({}.get), node_params.read_params(cfg.get)
    for key in builtin:
        if key != "flight":
            assert loaded[key] == builtin[key], key
    for key, value in builtin["flight"].items():
        assert key in cfg, key
        other = loaded["flight"][key]
        assert other == value or np.allclose(other, value), key
