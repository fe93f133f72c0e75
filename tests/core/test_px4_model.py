"""gate_sim.px4_model: the realtime simulator's PX4-like offboard state machine (stdlib only)."""
import math

import pytest

from gate_sim.ros import px4_model
from gate_sim.ros.px4_model import AUTO_LOITER, MANUAL, OFFBOARD, POSCTL, ZERO_COMMAND, PX4Model

CMD = (1.0, -0.5, 0.2, 0.3)


def stream(model, t0, t1, rate_hz=50.0, cmd=CMD):
    """Feed setpoints from t0 (inclusive) to t1 (exclusive); returns the next time."""
    n = int(round((t1 - t0) * rate_hz))
    for i in range(n):
        model.setpoint(cmd, t0 + i / rate_hz)
    return t0 + n / rate_hz


def offboard_armed(model, t=0.0):
    t = stream(model, t, t + 1.2)
    assert model.set_mode(OFFBOARD, t)
    assert model.arm(True, t)
    return t


def test_initial_state():
    m = PX4Model()
    assert m.mode == MANUAL and not m.armed and m.connected
    assert m.command(0.0) == ZERO_COMMAND
    assert not m.guided and m.manual_input


def test_offboard_rejected_without_setpoints():
    m = PX4Model()
    assert not m.set_mode(OFFBOARD, 5.0)
    assert m.mode == MANUAL
    assert any("OFFBOARD rejected" in text for _, text in m.events)


def test_offboard_needs_more_than_one_second_of_stream():
    m = PX4Model()
    t = stream(m, 0.0, 0.9)
    assert not m.set_mode(OFFBOARD, t)
    t = stream(m, t, 1.1)
    assert m.set_mode(OFFBOARD, t)
    assert m.mode == OFFBOARD and m.guided and not m.manual_input


def test_offboard_needs_more_than_2hz():
    m = PX4Model()
    for i in range(6):  # gaps of 0.67 s: never a stream
        t = i / 1.5
        m.setpoint(CMD, t)
        assert not m.set_mode(OFFBOARD, t + 0.01)
    m2 = PX4Model()
    t = stream(m2, 0.0, 1.6, rate_hz=2.5)  # gaps of 0.4 s: a stream
    assert m2.set_mode(OFFBOARD, t - 0.4 + 0.01)


def test_gap_restarts_the_warm_up():
    m = PX4Model()
    t = stream(m, 0.0, 2.0)
    t += 0.6  # gap > 0.5 s
    t = stream(m, t, t + 0.5)
    assert not m.set_mode(OFFBOARD, t)
    t = stream(m, t, t + 0.6)
    assert m.set_mode(OFFBOARD, t)


def test_follows_setpoint_only_when_armed_and_offboard():
    m = PX4Model()
    t = stream(m, 0.0, 1.2)
    assert m.arm(True, t)
    assert m.command(t) == ZERO_COMMAND  # armed, MANUAL: hold
    assert m.set_mode(OFFBOARD, t)
    assert m.in_control(t)
    assert m.command(t) == CMD
    assert m.arm(False, t)
    assert m.command(t) == ZERO_COMMAND and m.mode == OFFBOARD


def test_offboard_loss_falls_back_to_loiter():
    m = PX4Model(offboard_loss_timeout_s=1.0, offboard_loss_action="hold")  # COM_OBL_RC_ACT Hold
    t = offboard_armed(m)
    last = t - 1.0 / 50.0
    assert m.update(last + 0.99) == OFFBOARD
    assert m.command(last + 0.99) == CMD
    assert m.update(last + 1.01) == AUTO_LOITER
    assert m.command(last + 1.01) == ZERO_COMMAND
    assert m.armed  # the failsafe holds, it does not disarm
    assert any("COM_OF_LOSS_T" in text for _, text in m.events)
    # setpoints alone do not bring OFFBOARD back: it has to be requested again
    t = stream(m, last + 1.1, last + 2.3)
    assert m.mode == AUTO_LOITER and m.command(t) == ZERO_COMMAND
    assert m.set_mode(OFFBOARD, t) and m.command(t) == CMD


def test_loiter_request_and_unknown_mode():
    m = PX4Model()
    t = offboard_armed(m)
    assert m.set_mode("auto.loiter", t)  # case-insensitive like mavros' mode parser
    assert m.mode == AUTO_LOITER and m.command(t) == ZERO_COMMAND
    assert not m.set_mode("WARP_DRIVE", t)
    assert m.mode == AUTO_LOITER


def test_arming_in_offboard_needs_stream():
    m = PX4Model()
    t = stream(m, 0.0, 1.2)
    assert m.set_mode(OFFBOARD, t)
    # 0.6 s without setpoints: still OFFBOARD (COM_OF_LOSS_T = 1 s) but no live stream
    assert not m.arm(True, t + 0.6)
    assert not m.armed


def test_non_finite_setpoints_are_dropped():
    m = PX4Model()
    t = offboard_armed(m)
    assert not m.setpoint((math.nan, 0.0, 0.0, 0.0), t)
    assert not m.setpoint((0.0, math.inf, 0.0, 0.0), t)
    assert m.command(t) == CMD
    # they do not keep the stream alive either (the loss action: PX4's default, Position mode)
    assert m.update(t + 1.05) == POSCTL


def test_bad_parameters():
    with pytest.raises(ValueError):
        PX4Model(offboard_min_rate_hz=0.0)
    with pytest.raises(ValueError):
        PX4Model(hold_mode=OFFBOARD)
    with pytest.raises(ValueError):
        PX4Model(initial_mode="NOPE")
    with pytest.raises(ValueError):
        PX4Model().setpoint((1.0, 2.0), 0.0)


def test_events_are_bounded():
    m = PX4Model()
    for i in range(300):
        m.set_mode("NOPE", float(i))
    assert len(m.events) == 100


def test_known_modes_match_mavros_names():
    assert px4_model.KNOWN_MODES.count(OFFBOARD) == 1
    assert "AUTO.LOITER" in px4_model.KNOWN_MODES and "POSCTL" in px4_model.KNOWN_MODES
