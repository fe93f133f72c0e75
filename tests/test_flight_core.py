"""gate_policy.flight: the flight node's state machine and safety logic, without ROS.

The closed-loop tests fly the core against gate_sim.ros.px4_model.PX4Model (the simulator's PX4
stand-in) and a first-order velocity response in the world frame.
"""
import math

import numpy as np
import pytest
from flight_helpers import PointMass, world_start

from gate_policy import flight
from gate_policy.flight import (
    FLY,
    HOLD,
    PASSED,
    STOP,
    STREAM_ZERO,
    WAIT_OFFBOARD,
    WAIT_POSE,
    FlightCore,
    FlightParams,
    LowPassFilter,
    PoseDiffVelocity,
)
from gate_policy.pd import PDController
from gate_sim.core import frames, spec
from gate_sim.core.frames import GatePose
from gate_sim.ros.px4_model import AUTO_LOITER, OFFBOARD

DT = spec.TS_S


class Loop(PointMass):
    """FlightCore + PX4Model + a point-mass drone (world ENU), one step per setpoint period."""

    def __init__(self, gate=GatePose(), start_gate=(-3.0, 0.4, -0.2, 0.3), controller=None,
                 **params):
        params.setdefault("auto_offboard", True)
        params.setdefault("auto_arm", True)
        params.setdefault("sim", True)
        self.gate = gate
        self.core = FlightCore(controller or PDController(), gate, FlightParams(**params))
        PointMass.__init__(self, *world_start(start_gate, gate))
        self.log = []  # (t, state, command, requests)
        self.pose_ok = True
        self.pose_override = None

    def step(self):
        t = self.t
        if self.pose_ok:
            pos = self.pos if self.pose_override is None else self.pose_override
            self.core.on_pose(t, pos, self.yaw)
        self.core.on_velocity(t, self.vel, self.rate)
        self.core.on_fcu_state(t, self.px4.connected, self.px4.armed, self.px4.mode)
        # the policy node's master checks: no other cmd_vel publisher, mav_frame absent
        self.core.on_cmd_publishers(t, [])
        self.core.on_mav_frame(t, None)
        out = self.core.step(t)
        self.fly(out, t)
        self.log.append((t, out.state, out.command.copy(), list(out.requests), out))
        return out

    def run_until(self, state, timeout_s=30.0):
        end = self.t + timeout_s
        while self.t < end:
            out = self.step()
            if out.state == state:
                return out
        raise AssertionError("state %s not reached in %.1f s; now %s (%s)"
                             % (state, timeout_s, self.core.state, self.core.reason))

    def states(self):
        seq = []
        for _, s, _, _, _ in self.log:
            if not seq or seq[-1] != s:
                seq.append(s)
        return seq

    def gate_state(self):
        return frames.world_to_gate_state(self.pos, self.yaw, self.vel, self.rate, self.gate)


@pytest.mark.parametrize("gate", [GatePose(), GatePose(2.0, -1.5, 1.2, 2.3)])
def test_closed_loop_pd_flies_through_the_gate(gate):
    loop = Loop(gate=gate)
    loop.run_until(STOP, timeout_s=20.0)
    assert loop.core.transitions[0][1] == STREAM_ZERO  # from WAIT_POSE, on the first pose
    assert loop.states() == [STREAM_ZERO, WAIT_OFFBOARD, FLY, PASSED, STOP]
    # passed the gate plane inside the opening
    passed_t = [t for t, s, _, _, _ in loop.log if s == PASSED][0]
    obs_at_pass = [o.observation for t, s, _, _, o in loop.log if t == passed_t][0]
    assert obs_at_pass[0] > spec.GATE_PASSED_X_M
    assert abs(obs_at_pass[1]) < spec.GATE_OPENING_HALF_M[0]
    assert abs(obs_at_pass[2]) < spec.GATE_OPENING_HALF_M[1]
    # zero setpoints until FLY, and at least stream_zero_s of them before any OFFBOARD request
    first_fly = [t for t, s, _, _, _ in loop.log if s == FLY][0]
    assert all(np.all(c == 0) for t, _, c, _, _ in loop.log if t < first_fly)
    first_req = [t for t, _, _, r, _ in loop.log if ("mode", OFFBOARD) in r][0]
    first_stream = [t for t, s, _, _, _ in loop.log if s == STREAM_ZERO][0]
    assert first_req - first_stream >= 1.0
    # commands within the trained limits (rotated into the world)
    for t, s, c, _, _ in loop.log:
        g = frames.world_command_to_gate(c, gate)
        assert np.all(np.abs(g) <= spec.ACTION_SCALE + 1e-9)
    # PASSED: zero (hover) for passed_hover_s, then STOP asks for AUTO.LOITER
    assert all(np.all(c == 0) for _, s, c, _, _ in loop.log if s in (PASSED, STOP))
    assert loop.log[-1][3] == [("mode", "AUTO.LOITER")]
    loop.step()
    assert loop.px4.mode == AUTO_LOITER


def test_fly_only_after_fcu_armed_and_offboard():
    loop = Loop(auto_offboard=False, auto_arm=False)
    for _ in range(200):  # 4 s
        out = loop.step()
        assert out.requests == []
    assert loop.core.state == WAIT_OFFBOARD
    loop.px4.set_mode(OFFBOARD, loop.t)  # the pilot switches ...
    loop.step()
    assert loop.core.state == WAIT_OFFBOARD  # ... but not armed
    loop.px4.arm(True, loop.t)
    assert loop.step().state == FLY


def fly(loop, steps=20):
    loop.run_until(FLY, timeout_s=10.0)
    for _ in range(steps):
        loop.step()
    assert loop.core.state == FLY


def test_stale_pose_holds_within_0p3_s():
    loop = Loop()
    fly(loop)
    loop.pose_ok = False
    t_lost = loop.t - DT  # the last pose
    out = loop.run_until(HOLD, timeout_s=1.0)
    assert loop.t - DT - t_lost <= 0.3
    assert np.all(out.command == 0)
    assert ("mode", "AUTO.LOITER") in out.requests
    assert "stale" in loop.core.reason
    loop.step()
    assert loop.px4.mode == AUTO_LOITER


def test_nan_pose_holds():
    loop = Loop()
    fly(loop)
    loop.pose_override = np.array([np.nan, 0.0, 0.0])
    out = loop.step()
    assert out.state == HOLD and np.all(out.command == 0) and "NaN" in loop.core.reason


def test_pose_jump_holds():
    loop = Loop(max_pose_jump_m=0.3)
    fly(loop)
    loop.pose_override = loop.pos + np.array([0.0, 0.5, 0.0])
    out = loop.step()
    assert out.state == HOLD and "jumped" in loop.core.reason


def test_geofence_holds():
    # a fence just behind the start: the drone leaves it as soon as it flies forward
    fence = [[-3.5, -2.8], [-3.0, 3.0], [-1.5, 2.5]]
    loop = Loop(geofence_gate=fence)
    fly(loop, steps=0)
    out = loop.run_until(HOLD, timeout_s=3.0)
    assert "geofence" in loop.core.reason and np.all(out.command == 0)
    assert ("mode", "AUTO.LOITER") in out.requests


def test_world_geofence_holds():
    gate = GatePose(1.0, 1.0, 1.5, 0.0)
    start_world_x = 1.0 - 3.0
    loop = Loop(gate=gate, geofence_world=[[start_world_x - 0.5, start_world_x + 0.3],
                                           [-10, 10], [0, 5]])
    fly(loop, steps=0)
    loop.run_until(HOLD, timeout_s=3.0)
    assert "geofence" in loop.core.reason


def test_outside_geofence_before_flight_is_never_handed_over():
    loop = Loop(start_gate=(-3.0, 3.5, 0.0, 0.0))  # y outside [-3, 3]
    for _ in range(200):
        out = loop.step()
        assert ("mode", OFFBOARD) not in out.requests and out.state != FLY
    assert out.fault is not None and "geofence" in out.fault
    assert loop.core.state == WAIT_OFFBOARD


def test_estop_holds_in_any_state():
    loop = Loop()
    fly(loop)
    loop.core.on_estop(loop.t)
    out = loop.step()
    assert out.state == HOLD and loop.core.reason == "e-stop" and np.all(out.command == 0)
    loop2 = Loop()
    loop2.step()
    loop2.core.on_estop(loop2.t)
    assert loop2.step().state == HOLD


def test_pilot_override_holds_without_fighting_the_pilot():
    loop = Loop()
    fly(loop)
    loop.px4.set_mode("POSCTL", loop.t)
    out = loop.step()
    assert out.state == HOLD and "left OFFBOARD" in loop.core.reason
    for _ in range(100):
        out = loop.step()
        assert out.requests == [] and np.all(out.command == 0)
    assert loop.px4.mode == "POSCTL"


def test_pre_flight_pose_loss_restarts_the_stream():
    loop = Loop(auto_offboard=False, auto_arm=False)
    loop.run_until(STREAM_ZERO, timeout_s=1.0)
    loop.pose_ok = False
    out = loop.run_until(WAIT_POSE, timeout_s=1.0)
    assert out.state == WAIT_POSE  # not HOLD: the node never had control
    loop.pose_ok = True
    loop.run_until(STREAM_ZERO, timeout_s=1.0)


def test_hold_and_stop_are_final():
    loop = Loop()
    fly(loop)
    loop.core.on_estop(loop.t)
    loop.step()
    for _ in range(300):
        assert loop.step().state == HOLD


class CountingController(object):
    def __init__(self, action):
        self.calls = 0
        self.action = np.asarray(action, dtype=np.float64)

    def __call__(self, obs):
        self.calls += 1
        return self.action


def test_action_repeat_holds_each_decision():
    ctrl = CountingController([0.1, 0.0, 0.0, 0.0])
    loop = Loop(controller=ctrl, action_repeat=5)
    loop.run_until(FLY, timeout_s=10.0)
    assert ctrl.calls == 1
    decided = [loop.log[-1][4].decided]
    for _ in range(19):
        decided.append(loop.step().decided)
    assert ctrl.calls == 4
    assert decided == [True, False, False, False, False] * 4


def test_commands_clamped_and_rotated_into_the_world():
    gate = GatePose(0.0, 0.0, 0.0, math.pi / 2)  # gate normal points north
    ctrl = CountingController([3.0, 0.0, -7.0, 2.0])  # out of range: clipped to [-1, 1]
    loop = Loop(gate=gate, controller=ctrl)
    out = loop.run_until(FLY, timeout_s=10.0)
    np.testing.assert_allclose(out.command, [0.0, 2.0, -1.0, math.pi / 2], atol=1e-12)


def test_controller_error_holds():
    loop = Loop(controller=CountingController([np.nan, 0, 0, 0]))
    out = loop.run_until(HOLD, timeout_s=10.0)
    assert "controller error" in loop.core.reason and "non-finite" in loop.core.reason
    assert np.all(out.command == 0) and ("mode", "AUTO.LOITER") in out.requests

    def broken(obs):
        raise ValueError("interpreter failed")

    loop = Loop(controller=broken)
    loop.run_until(HOLD, timeout_s=10.0)
    assert "interpreter failed" in loop.core.reason


def test_pose_diff_velocity_source():
    loop = Loop(velocity_source="pose_diff", pose_diff_tau_s=0.02)
    fly(loop, steps=60)
    est = loop.core.observation()
    truth = loop.gate_state()
    np.testing.assert_allclose(est[4:8], truth[4:8], atol=0.15)
    # mavros velocities are ignored in that mode
    loop.core.on_velocity(loop.t, [9.0, 9.0, 9.0], 9.0)
    assert np.all(np.abs(loop.core.observation()[4:7]) < 3.0)


def test_stale_mavros_velocity_holds():
    loop = Loop(stale_velocity_s=0.3)
    fly(loop)
    core_on_velocity = loop.core.on_velocity
    loop.core.on_velocity = lambda *a: None
    loop.run_until(HOLD, timeout_s=1.0)
    assert "velocity stale" in loop.core.reason
    loop.core.on_velocity = core_on_velocity


def test_low_pass_filter():
    f = LowPassFilter(0.1)
    assert f.update(1.0, 0.01) == 1.0  # first sample initialises
    f.reset()
    f.update(0.0, 0.01)
    y = 0.0
    for _ in range(10):  # one time constant
        y = float(f.update(1.0, 0.01))
    assert 0.55 < y < 0.7
    assert float(LowPassFilter(0.0).update(5.0, 0.01)) == 5.0
    with pytest.raises(ValueError):
        LowPassFilter(-1.0)


def test_pose_diff_velocity_unwraps_yaw():
    d = PoseDiffVelocity(tau_s=0.0)
    assert d.update(0.0, [0, 0, 0], math.pi - 0.01) is None
    v, rate = d.update(0.1, [0.1, -0.2, 0.05], -math.pi + 0.01)
    np.testing.assert_allclose(v, [1.0, -2.0, 0.5])
    assert rate == pytest.approx(0.2)
    # a repeated time stamp is ignored
    v2, rate2 = d.update(0.1, [5, 5, 5], 0.0)
    np.testing.assert_allclose(v2, v)


def test_params_validation():
    assert FlightParams().stream_zero_s >= 1.0
    with pytest.raises(ValueError, match="stream_zero_s"):
        FlightParams(stream_zero_s=0.5)
    with pytest.raises(ValueError, match="velocity_source"):
        FlightParams(velocity_source="gps")
    with pytest.raises(ValueError, match="geofence_gate"):
        FlightParams(geofence_gate=[[0, 1], [0, 1]])
    with pytest.raises(ValueError, match="hold_mode"):
        FlightParams(hold_mode="OFFBOARD")
    with pytest.raises(ValueError, match="action_repeat"):
        FlightParams(action_repeat=0)
    with pytest.raises(ValueError, match="unknown flight parameter"):
        FlightParams.from_dict({"stale_pose": 1.0})
    assert FlightParams(geofence_world=[]).geofence_world is None
    p = FlightParams.from_dict({"stale_pose_s": 0.1, "auto_offboard": True})
    assert p.stale_pose_s == 0.1 and p.auto_offboard
    assert np.allclose(FlightParams().geofence_gate, spec.BOUNDS_M)


def test_states_are_listed():
    assert set(flight.STATES) == {WAIT_POSE, STREAM_ZERO, WAIT_OFFBOARD, FLY, PASSED, STOP, HOLD}


def test_stop_is_final_for_pose_faults_but_not_for_the_estop():
    """After STOP (the run is over, zero + LOITER) a stale pose does not relabel the flight as a
    safety HOLD; an e-stop still does."""
    loop = Loop()
    loop.run_until(STOP, timeout_s=20.0)
    loop.pose_ok = False
    for _ in range(30):  # 0.6 s without poses
        out = loop.step()
    assert out.state == STOP and np.all(out.command == 0)
    loop.core.on_estop(loop.t)
    assert loop.step().state == HOLD
