"""gate_sim.ros.realtime_sim without ROS: the realtime drone (RealtimeSim) behind the PX4 model.

The drone must fly exactly like GateFlightEnv (same start draw, tau, noise and latency for the same
seed) while under offboard control; it holds otherwise, keeps flying after an outcome (published
once), and never sinks below the floor.
"""
import numpy as np
import pytest
from flight_helpers import in_control
from workspace import require

from gate_sim.core import frames, spec
from gate_sim.core.frames import GatePose
from gate_sim.core.plant import NAMED_PLANTS
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.env import GateFlightEnv
from gate_sim.ros.px4_model import OFFBOARD, PX4Model
from gate_sim.ros.realtime_sim import RealtimeSim, start_state

GATE = GatePose(1.0, -2.0, 1.5, 0.6)
TS = spec.TS_S


@pytest.mark.parametrize("overrides", [
    {"stochastic": False}, {"stochastic": True},
    {"stochastic": True, "latency_steps_min": 1, "latency_steps_max": 3},
    dict(NAMED_PLANTS["second_order"], stochastic=True),  # the second plant (issue 20)
    dict(NAMED_PLANTS["mix"], stochastic=True, plant_first_order_prob=0.0),
])
def test_same_trajectory_as_the_env(overrides):
    cfg = SimConfig.from_dict(overrides)
    env = GateFlightEnv(config=cfg)
    obs, _ = env.reset(seed=7)
    state, key = start_state(cfg, GATE, seed=7)
    np.testing.assert_array_equal(state, env.state)
    sim = RealtimeSim(cfg, GATE, state, key)
    t = in_control(sim)
    rng = np.random.default_rng(1)
    for k in range(300):
        action = rng.uniform(-1, 1, 4)
        action[0] = abs(action[0]) * 0.3
        world_cmd = frames.gate_command_to_world(spec.scale_action(action), GATE)
        sim.px4.setpoint(world_cmd, t)
        outcome = sim.step(t)
        _, _, term, trunc, info = env.step(action)
        np.testing.assert_allclose(sim.state, env.state, atol=1e-9)
        t += TS
        if term or trunc:
            assert outcome == info["outcome"]
            break
        assert outcome is None


def test_holds_unless_armed_and_offboard():
    cfg = SimConfig()
    state, key = start_state(cfg, GATE, start=[-2.0, -5.0, 1.0, 0.6])
    sim = RealtimeSim(cfg, GATE, state, key)
    start = sim.state.copy()
    for i in range(100):  # disarmed, setpoints streaming: nothing moves
        sim.px4.setpoint((1.0, 0.0, 0.0, 0.0), i * TS)
        sim.step(i * TS)
    np.testing.assert_array_equal(sim.state, start)
    t = 100 * TS
    sim.px4.arm(True, t)  # armed in MANUAL: zero command, hovers
    for i in range(50):
        sim.px4.setpoint((1.0, 0.0, 0.0, 0.0), t)
        sim.step(t)
        t += TS
    np.testing.assert_allclose(sim.state, start, atol=1e-12)
    sim.px4.set_mode(OFFBOARD, t)
    for i in range(50):
        sim.px4.setpoint((1.0, 0.0, 0.0, 0.0), t)
        sim.step(t)
        t += TS
    vel_world = frames.gate_to_world_vector(sim.state[4:7], GATE)
    assert vel_world[0] > 0.8 and abs(vel_world[1]) < 1e-9
    # setpoints stop: after COM_OF_LOSS_T the model falls back to COM_OBL_RC_ACT (PX4's default:
    # Position mode) and brakes
    for i in range(150):
        sim.step(t)
        t += TS
    assert sim.px4.mode == "POSCTL"
    assert np.all(np.abs(sim.state[4:8]) < 0.01)


def test_keeps_flying_after_success_and_reports_once():
    cfg = SimConfig()
    state, key = start_state(cfg, GatePose(), start=[-1.0, 0.0, 0.0, 0.0])
    sim = RealtimeSim(cfg, GatePose(), state, key)
    t = in_control(sim)
    outcomes = []
    for i in range(150):
        sim.px4.setpoint((1.0, 0.0, 0.0, 0.0), t)
        o = sim.step(t)
        if o is not None:
            outcomes.append(o)
        t += TS
    assert outcomes == ["success"]
    assert sim.state[0] > 1.0  # flew on, through and past the gate
    assert sim.outcome == "success" and sim.control_steps == 150


def test_floor_clamp():
    cfg = SimConfig()
    gate = GatePose(0.0, 0.0, 1.5, 0.0)  # floor (gate-frame ground) at world z = 0
    state, key = start_state(cfg, gate, start=[-5.0, 0.0, 0.3, 0.0])
    sim = RealtimeSim(cfg, gate, state, key)
    t = in_control(sim)
    outcomes = []
    for i in range(200):
        sim.px4.setpoint((0.0, 0.0, -1.0, 0.0), t)
        o = sim.step(t)
        if o:
            outcomes.append(o)
        pos, _, _, _ = sim.world()
        assert pos[2] >= -1e-12
        t += TS
    assert outcomes == ["ground_crash"]
    assert sim.on_floor and sim.world()[0][2] == pytest.approx(0.0)
    # a custom floor
    state, key = start_state(cfg, gate, start=[-5.0, 0.0, 1.0, 0.0])
    sim = RealtimeSim(cfg, gate, state, key, floor_z=0.8)
    t = in_control(sim)
    for i in range(100):
        sim.px4.setpoint((0.0, 0.0, -1.0, 0.0), t)
        sim.step(t)
        t += TS
    assert sim.world()[0][2] == pytest.approx(0.8)


def test_start_pose_and_seeded_draw():
    cfg = SimConfig()
    s, _ = start_state(cfg, GATE, start=[0.0, 0.0, 1.0, 0.1])
    np.testing.assert_allclose(frames.gate_to_world_position(s[0:3], GATE), [0.0, 0.0, 1.0],
                               atol=1e-12)
    assert s[3] == pytest.approx(0.1 - GATE.yaw)
    assert np.all(s[4:] == 0)
    a, ka = start_state(cfg, GATE, seed=3)
    b, kb = start_state(cfg, GATE, seed=3)
    np.testing.assert_array_equal(a, b)
    assert ka == kb
    region = cfg.start
    assert np.all(a[0:4] >= region[:, 0]) and np.all(a[0:4] <= region[:, 1])
    with pytest.raises(ValueError, match="start"):
        start_state(cfg, GATE, start=[1.0, 2.0])
    with pytest.raises(ValueError, match="start"):
        start_state(cfg, GATE, start=[1.0, 2.0, float("nan"), 0.0])


def test_markers_and_px4_defaults():
    require("visualization_msgs")
    from gate_sim.ros.markers import marker_array

    arr = marker_array(GATE, spec.BOUNDS_M, "world", (np.array([0.0, 0.0, 1.0]), 0.3))
    ns = [(m.ns, m.id) for m in arr.markers]
    assert ns == [("gate", 0), ("gate", 1), ("gate", 2), ("gate", 3), ("bounds", 0),
                  ("drone", 0), ("drone", 1)]
    assert len(arr.markers[4].points) == 24  # 12 edges
    assert isinstance(PX4Model().mode, str)


# -- fault injection (issue 10: battery, PX4 local frame) ----------------------------------------


def test_battery_drains_only_while_armed():
    from gate_sim.ros.realtime_sim import BATTERY_EMPTY_V, BATTERY_FULL_V, SimBattery

    b = SimBattery()
    assert b.fraction == 1.0 and b.voltage == pytest.approx(BATTERY_FULL_V)
    assert b.update(100.0, armed=True) == 1.0  # default: never drains
    b = SimBattery(start=0.5, drain_per_s=0.1)
    assert b.update(2.0, armed=False) == 0.5
    assert b.update(2.0, armed=True) == pytest.approx(0.3)
    assert b.update(10.0, armed=True) == 0.0 and b.voltage == pytest.approx(BATTERY_EMPTY_V)
    for bad in ({"start": 1.5}, {"start": -0.1}, {"drain_per_s": -1.0},
                {"start": float("nan")}):
        with pytest.raises(ValueError, match="battery"):
            SimBattery(**bad)


def test_local_frame_rotates_pose_velocity_and_setpoints():
    from gate_sim.ros.realtime_sim import LocalFrame

    ident = LocalFrame()
    assert ident.identity
    p, y = ident.pose([1.0, 2.0, 3.0], 0.4)
    np.testing.assert_allclose(p, [1.0, 2.0, 3.0]) and y == pytest.approx(0.4)
    f = LocalFrame(yaw_rad=np.pi / 2, offset_m=[0.0, 0.0, 1.0])
    assert not f.identity
    p, y = f.pose([1.0, 0.0, 0.0], 0.2)
    np.testing.assert_allclose(p, [0.0, 1.0, 1.0], atol=1e-12)
    assert y == pytest.approx(0.2 + np.pi / 2)
    np.testing.assert_allclose(f.velocity([1.0, 0.0, 0.5]), [0.0, 1.0, 0.5], atol=1e-12)
    # a setpoint "forward along local +y" is world +x: the inverse of velocity()
    np.testing.assert_allclose(f.command_to_world([0.0, 1.0, 0.5, 0.3]), [1.0, 0.0, 0.5, 0.3],
                               atol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        LocalFrame(float("nan"))


def test_fault_injection_params():
    from gate_sim.ros.interface import ParamError
    from gate_sim.ros.sim_params import read_realtime_params

    d = read_realtime_params({}.get)
    assert (d.battery_start, d.battery_drain_per_s, d.px4_frame_yaw) == (1.0, 0.0, 0.0)
    assert d.px4_frame_offset == [0.0, 0.0, 0.0]
    r = read_realtime_params({"battery_start": 0.2, "battery_drain_per_s": 0.01,
                              "px4_frame_yaw": 0.3, "px4_frame_offset": "1, 2, 0"}.get)
    assert (r.battery_start, r.battery_drain_per_s, r.px4_frame_yaw) == (0.2, 0.01, 0.3)
    assert r.px4_frame_offset == [1.0, 2.0, 0.0]
    for bad, name in [({"battery_start": 2.0}, "battery_start"),
                      ({"battery_drain_per_s": -0.1}, "battery_drain_per_s"),
                      ({"px4_frame_yaw": 30.0}, "px4_frame_yaw"),
                      ({"px4_frame_offset": [1.0, 2.0]}, "px4_frame_offset"),
                      ({"px4_frame_offset": "a b c"}, "px4_frame_offset")]:
        with pytest.raises(ParamError, match=name):
            read_realtime_params(bad.get)


def test_gate_sim_yaml_has_the_fault_defaults():
    from pathlib import Path

    import yaml

    from gate_sim.ros.sim_params import read_realtime_params

    cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "src" / "gate_sim" / "config"
                          / "gate_sim.yaml").read_text())
    assert read_realtime_params(cfg.get) == read_realtime_params({}.get)


@pytest.mark.parametrize("action, mode", [(None, "POSCTL"), ("position", "POSCTL"),
                                          ("hold", "AUTO.LOITER"), ("land", "AUTO.LAND")])
def test_offboard_loss_takes_com_obl_rc_act(action, mode):
    """Issue 19: the PX4 stand-in's offboard-loss mode is COM_OBL_RC_ACT-like, PX4's default
    Position mode unless set; the vehicle holds still in each."""
    px4 = PX4Model() if action is None else PX4Model(offboard_loss_action=action)
    for i in range(60):
        px4.setpoint((1.0, 0.0, 0.0, 0.0), i * TS)
    assert px4.set_mode(OFFBOARD, 60 * TS) and px4.arm(True, 60 * TS)
    assert px4.command(61 * TS) == (1.0, 0.0, 0.0, 0.0)
    assert px4.update(60 * TS + px4.loss_timeout_s + 0.1) == mode
    assert px4.command(60 * TS + 2.0) == (0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="offboard_loss_action"):
        PX4Model(offboard_loss_action="rtl")
