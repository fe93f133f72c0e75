"""Tustin velocity response, pose integration, yaw wrap and action scaling (numpy only).

Runs under Python 3.8 with only numpy and pytest: no gymnasium, torch or rospy imports here.
"""
import math

import numpy as np
import pytest

from gate_sim.core import dynamics, spec
from gate_sim.envs.course_vec_env import VecGateFlight

TS = spec.TS_S
ONE_MINUS_INV_E = 1.0 - math.exp(-1.0)  # 63.2 %


# -- spec.scale_action ---------------------------------------------------------------------


def test_action_scale_values():
    np.testing.assert_array_equal(spec.ACTION_SCALE, [2.0, 2.0, 1.0, math.pi / 2.0])
    np.testing.assert_array_equal(spec.scale_action([1, -1, 0.5, -0.5]),
                                  [2.0, -2.0, 0.5, -math.pi / 4])


def test_scale_action_clips_and_broadcasts():
    a = np.array([[3.0, -7.0, 1.5, -1.01], [0.0, 0.0, 0.0, 0.0]])
    out = spec.scale_action(a)
    assert out.shape == (2, 4) and out.dtype == np.float64
    np.testing.assert_array_equal(out[0], [2.0, -2.0, 1.0, -math.pi / 2])
    np.testing.assert_array_equal(out[1], 0.0)
    np.testing.assert_allclose(spec.unscale_command(spec.scale_action([0.3, -0.2, 0.9, -1])),
                               [0.3, -0.2, 0.9, -1])


def test_wrap_angle_half_open_interval():
    assert spec.wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert spec.wrap_angle(-math.pi) == pytest.approx(-math.pi)
    w = spec.wrap_angle(np.linspace(-20, 20, 4001))
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(np.linspace(-20, 20, 4001)), atol=1e-12)


def test_wrap_angle_never_returns_plus_pi():
    just_below = np.nextafter(np.pi * np.arange(-9, 11, 2), -np.inf)
    w = spec.wrap_angle(just_below)
    assert np.all(w < math.pi), w[w >= math.pi]


# -- Tustin coefficients ---------------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.08, 0.1, 0.13, 0.35, 0.4, 0.45])
def test_tustin_coefficients(tau):
    a, b = dynamics.tustin_coefficients(tau, TS)
    assert a == pytest.approx(TS / (2 * tau + TS), rel=1e-15)
    assert b == pytest.approx((2 * tau - TS) / (2 * tau + TS), rel=1e-15)
    # unit DC gain: a constant command c is a fixed point, v = a c + a c + b v  =>  2a + b = 1
    assert 2 * a + b == pytest.approx(1.0, abs=1e-15)
    assert 0 < b < 1


def test_nominal_tau_in_deterministic_env():
    venv = VecGateFlight(3)
    venv.reset(seed=0)
    np.testing.assert_array_equal(venv.tau, np.tile([0.4, 0.4, 0.1, 0.1], (3, 1)))
    a, b = dynamics.tustin_coefficients(np.array([0.4, 0.4, 0.1, 0.1]), TS)
    np.testing.assert_array_equal(venv.a, np.tile(a, (3, 1)))
    np.testing.assert_array_equal(venv.b, np.tile(b, (3, 1)))


# -- step response, per axis, through the vectorised env ----------------------------------------


def _step_response(axis, steps, amplitude=1.0):
    """Velocity on ``axis`` (0..3) for a step of ``amplitude`` (normalised action) from rest,
    samples v[1..steps], divided by the commanded velocity. Starts at the far side of the box on
    that axis so the drone stays inside the bounds (no outcome, no autoreset) for the whole run."""
    start = [-9.9, 0.0, 0.0, 0.0, 0, 0, 0, 0]
    if axis in (1, 2):
        start[axis] = spec.BOUNDS_M[axis, 0] + 0.1
    venv = VecGateFlight(1, autoreset=False)
    venv.reset(seed=0, options={"state": start})
    action = np.zeros((1, 4))
    action[0, axis] = amplitude
    out = []
    for _ in range(steps):
        _, _, term, trunc, _ = venv.step(action)
        assert not (term[0] or trunc[0])
        out.append(venv.state[0, 4 + axis] / (amplitude * spec.ACTION_SCALE[axis]))
    return np.array(out)


@pytest.mark.parametrize("axis", [0, 1, 2, 3])
def test_step_response_closed_form(axis):
    """v[k] = 1 - (1 - a) b^(k-1): the exact solution of the paper's recursion from rest."""
    tau = spec.TAU_NOMINAL_S[axis]
    a, b = dynamics.tustin_coefficients(tau, TS)
    v = _step_response(axis, 60)
    k = np.arange(1, 61)
    np.testing.assert_allclose(v, 1.0 - (1.0 - a) * b ** (k - 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(dynamics.step_response(tau, TS, 60), v, rtol=0, atol=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2, 3])
def test_step_response_reaches_63_percent_after_tau(axis):
    """63.2 % of the step is reached tau after the step.

    Convention: sample v[k] is at t = k Ts, and the new command is first used at k = 1. The Tustin
    (trapezoidal) rule sees the average of cmd[k] and cmd[k+1] over each period, so a step that
    takes effect at sample 1 acts as a continuous step at t = Ts/2: the 63.2 % crossing is at
    t = tau + Ts/2. Tustin's own error (Pade(1,1) of exp(-Ts/tau)) moves it by < 0.05 Ts here, so
    the tolerance is 0.1 Ts = 2 ms. For tau = 0.4 s this is the familiar "value at t = tau within
    2 %" (62.3 %); for tau = 0.1 s the half-sample lag alone is e^-1 Ts / (2 tau) = 3.7 % of full
    scale, so the value at the sample t = tau is 59.3 %, and a fixed +-2 % band would be wrong.
    """
    tau = float(spec.TAU_NOMINAL_S[axis])
    v = _step_response(axis, int(3 * tau / TS))
    t = np.arange(1, v.size + 1) * TS
    j = int(np.argmax(v >= ONE_MINUS_INV_E))
    assert j > 0 and np.all(np.diff(v) > 0)
    t_cross = t[j - 1] + (ONE_MINUS_INV_E - v[j - 1]) / (v[j] - v[j - 1]) * TS
    assert abs(t_cross - (tau + TS / 2)) <= 0.1 * TS
    # the whole curve follows the half-sample-delayed continuous response within 1 % of full scale
    np.testing.assert_allclose(v, 1.0 - np.exp(-(t - TS / 2) / tau), rtol=0, atol=0.01)
    # and at the sample nearest t = tau the value is within the half-sample lag bound (+0.5 %)
    k = int(round(tau / TS))
    lag = math.exp(-1.0) * TS / (2 * tau)
    assert ONE_MINUS_INV_E - lag - 0.005 <= v[k - 1] <= ONE_MINUS_INV_E
    if tau >= 0.4:
        assert v[k - 1] == pytest.approx(ONE_MINUS_INV_E, rel=0.02)
    # settles to the command (unit DC gain)
    end = _step_response(axis, int(8 * tau / TS), amplitude=0.5)[-1]
    assert end == pytest.approx(1.0, abs=1e-3)


# -- steady state at reset, position integration, yaw wrap ---------------------------------------


def test_steady_state_at_reset_previous_command_is_initial_velocity():
    """Holding the command equal to the start velocity keeps the velocity exactly constant."""
    v0 = np.array([1.2, -0.6, 0.3, 0.4])
    venv = VecGateFlight(1)
    venv.reset(options={"state": np.r_[[-8.0, 0.5, 0.2, 0.1], v0]})
    np.testing.assert_array_equal(venv.prev_cmd[0], v0)
    action = (v0 / spec.ACTION_SCALE)[None, :]
    p = venv.state[0, :4].copy()
    for _ in range(20):
        venv.step(action)
        np.testing.assert_allclose(venv.state[0, 4:], v0, rtol=0, atol=1e-12)
        p = p + v0 * TS
    np.testing.assert_allclose(venv.state[0, :4], p, rtol=0, atol=1e-12)


def test_zero_command_from_moving_start_decays_with_tustin():
    """From v0 with cmd 0, the first step is v1 = a (0 + v0) + b v0 (previous command = v0)."""
    v0 = np.array([1.0, 1.0, 0.5, 0.5])
    venv = VecGateFlight(1)
    venv.reset(options={"state": np.r_[[-8.0, 0.0, 0.0, 0.0], v0]})
    venv.step(np.zeros((1, 4)))
    a, b = dynamics.tustin_coefficients(spec.TAU_NOMINAL_S, TS)
    np.testing.assert_allclose(venv.state[0, 4:], a * v0 + b * v0, rtol=0, atol=1e-15)


def test_position_integration_matches_reference_recursion():
    """p[k+1] = p[k] + v[k+1] Ts and the Tustin recursion, against an independent loop."""
    rng = np.random.default_rng(3)
    s0 = np.array([-7.0, 0.3, 0.4, 0.2, 0.5, -0.2, 0.1, -0.3])
    venv = VecGateFlight(1)
    venv.reset(options={"state": s0})
    a, b = dynamics.tustin_coefficients(spec.TAU_NOMINAL_S, TS)
    v, p, prev = s0[4:].copy(), s0[:4].copy(), s0[4:].copy()
    for _ in range(100):
        act = rng.uniform(-0.3, 0.3, 4)
        cmd = act * spec.ACTION_SCALE
        v = a * cmd + a * prev + b * v
        prev = cmd
        p = p + v * TS
        p_before = venv.state[0, :4].copy()
        venv.step(act[None, :])
        np.testing.assert_allclose(venv.state[0, 4:], v, rtol=0, atol=1e-12)
        np.testing.assert_allclose(venv.state[0, :4], p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(venv.state[0, :4] - p_before, venv.state[0, 4:] * TS, rtol=0,
                                   atol=1e-12)


def test_yaw_wraps_to_half_open_interval():
    venv = VecGateFlight(1)
    venv.reset(options={"state": [-8.0, 0, 0, math.pi - 0.05, 0, 0, 0, math.pi / 2]})
    yaws = []
    for _ in range(20):
        venv.step(np.array([[0.0, 0.0, 0.0, 1.0]]))  # +pi/2 rad/s: crosses +pi after ~1-2 steps
        yaws.append(venv.state[0, 3])
    yaws = np.array(yaws)
    assert np.all(yaws >= -math.pi) and np.all(yaws < math.pi)
    assert yaws[0] > 3.0 and yaws[-1] < -2.5  # wrapped from +pi to -pi
    # unwrapped yaw advances by pi/2 * Ts per step (rate held at steady state)
    np.testing.assert_allclose(np.diff(np.unwrap(yaws)), math.pi / 2 * TS, atol=1e-12)


def test_negative_yaw_wraps_too():
    venv = VecGateFlight(1)
    venv.reset(options={"state": [-8.0, 0, 0, -math.pi + 0.02, 0, 0, 0, -math.pi / 2]})
    venv.step(np.array([[0.0, 0.0, 0.0, -1.0]]))
    # -pi + 0.02 - (pi/2) Ts = -pi - 0.0114 wraps to pi - 0.0114
    assert venv.state[0, 3] == pytest.approx(math.pi + 0.02 - math.pi / 2 * TS, abs=1e-12)
    assert -math.pi <= venv.state[0, 3] < math.pi
