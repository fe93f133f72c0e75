"""Command latency and tau_scale really change the dynamics (numpy only, Python 3.8).

These are the knobs of the evaluator's robustness sweeps and of the ``robust`` training preset,
so a sweep that silently did nothing would report false robustness.
"""
import numpy as np
import pytest

from gate_sim.core import spec
from gate_sim.core.dynamics import step_response
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_vec_env import VecGateFlight

START = [-8.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
STEP_ACTION = [0.5, -0.25, 0.5, 0.2]  # normalised; 1 m/s, -0.5 m/s, 0.5 m/s, 0.1 pi rad/s


def _step_response(steps=30, repeat=1, **cfg):
    """(states (steps+1, 8), env) of one drone at rest given a constant step command."""
    venv = VecGateFlight(1, config=SimConfig(**cfg), autoreset=False)
    venv.reset(seed=0, options={"state": START})
    out = [venv.state[0].copy()]
    a = np.array([STEP_ACTION])
    for _ in range(steps // repeat):
        venv.step(a, repeat=repeat)
        out.append(venv.state[0].copy())
    return np.array(out), venv


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_latency_delays_the_step_response_by_d_samples(d):
    base, _ = _step_response()
    late, venv = _step_response(latency_steps_min=d, latency_steps_max=d)
    assert venv.latency.tolist() == [d]
    # nothing moves for d samples, then the response is the undelayed one shifted by d
    np.testing.assert_array_equal(late[:d + 1, 4:8], 0.0)
    np.testing.assert_array_equal(late[:d + 1, 0:4], base[:1, 0:4].repeat(d + 1, axis=0))
    np.testing.assert_allclose(late[d:, 4:8], base[:len(base) - d, 4:8], rtol=0, atol=1e-12)
    np.testing.assert_allclose(late[d:, 0:3], base[:len(base) - d, 0:3], rtol=0, atol=1e-12)


def test_undelayed_response_is_the_first_order_lag():
    base, _ = _step_response()
    cmd = spec.scale_action(STEP_ACTION)
    for axis in range(4):
        want = cmd[axis] * step_response(spec.TAU_NOMINAL_S[axis], spec.TS_S, 30)
        np.testing.assert_allclose(base[1:, 4 + axis], want, rtol=1e-12, atol=1e-12)


def test_latency_with_action_repeat_matches_single_steps():
    single, _ = _step_response(steps=30, latency_steps_min=3, latency_steps_max=3)
    held, _ = _step_response(steps=30, repeat=5, latency_steps_min=3, latency_steps_max=3)
    np.testing.assert_allclose(held, single[::5], rtol=0, atol=1e-12)


def test_latency_of_a_command_change_mid_flight():
    """A command issued at step k acts at step k + d, also after the start."""
    d = 2
    venv = VecGateFlight(1, config=SimConfig(latency_steps_min=d, latency_steps_max=d),
                         autoreset=False)
    venv.reset(seed=0, options={"state": START})
    vx = []
    for k in range(20):
        a = [[0.5, 0, 0, 0]] if k < 10 else [[-0.5, 0, 0, 0]]
        venv.step(np.array(a))
        vx.append(venv.state[0, 4])
    vx = np.array(vx)
    # still at rest for d samples, then rising; the reversal issued at sample 11 acts at 13
    np.testing.assert_array_equal(vx[:d], 0.0)
    assert np.all(np.diff(vx[d:12]) > 0)
    assert vx[12] < vx[11]


@pytest.mark.parametrize("scale", [0.5, 2.0])
def test_tau_scale_scales_the_response_time(scale):
    n = 60
    base, _ = _step_response(steps=n)
    scaled, venv = _step_response(steps=n, tau_scale=scale)
    np.testing.assert_allclose(venv.tau[0], scale * spec.TAU_NOMINAL_S, rtol=1e-12)
    cmd = spec.scale_action(STEP_ACTION)
    for axis in range(4):
        want = cmd[axis] * step_response(scale * spec.TAU_NOMINAL_S[axis], spec.TS_S, n)
        np.testing.assert_allclose(scaled[1:, 4 + axis], want, rtol=1e-12, atol=1e-12)
    # slower (scale > 1) or faster (< 1) rise of vx than the nominal response
    if scale > 1:
        assert np.all(scaled[1:, 4] < base[1:, 4])
    else:
        assert np.all(scaled[1:, 4] > base[1:, 4])
    # time to 63 % of the command, about tau
    assert scaled[-1, 4] >= (1 - np.exp(-1)) * cmd[0]
    k63 = int(np.argmax(scaled[:, 4] >= (1 - np.exp(-1)) * cmd[0]))
    assert abs(k63 * spec.TS_S - scale * spec.TAU_NOMINAL_S[0]) <= 1.5 * spec.TS_S


def test_stochastic_tau_scale_and_latency_range():
    lo, hi = np.array(spec.TAU_LOW_S), np.array(spec.TAU_HIGH_S)
    venv = VecGateFlight(400, config=SimConfig(stochastic=True, tau_scale=1.5,
                                               latency_steps_min=0, latency_steps_max=3))
    venv.reset(seed=3)
    tau = venv.tau
    assert np.all(tau >= 1.5 * lo - 1e-12) and np.all(tau <= 1.5 * hi + 1e-12)
    assert tau[:, 0].max() > 1.5 * spec.TAU_NOMINAL_S[0] > hi[0]  # above the unscaled range
    assert sorted(set(venv.latency.tolist())) == [0, 1, 2, 3]
    counts = np.bincount(venv.latency, minlength=4)
    assert counts.min() > 60  # roughly uniform, 100 each
    # a fixed latency (min = max) holds for every stochastic episode
    fixed = VecGateFlight(50, config=SimConfig(stochastic=True, latency_steps_min=4,
                                               latency_steps_max=4))
    fixed.reset(seed=0)
    assert fixed.latency.tolist() == [4] * 50


def test_noise_scale_zero_removes_the_noise():
    quiet = SimConfig(stochastic=True, noise_scale=0.0)
    venv = VecGateFlight(1, config=quiet, autoreset=False)
    venv.reset(seed=0, options={"state": START})
    for _ in range(60):  # hover command: without noise the drone stays exactly put
        venv.step(np.zeros((1, 4)))
    np.testing.assert_array_equal(venv.state[0], START)
    noisy = VecGateFlight(1, config=SimConfig(stochastic=True, noise_scale=2.0), autoreset=False)
    noisy.reset(seed=0, options={"state": START})
    for _ in range(60):
        noisy.step(np.zeros((1, 4)))
    assert np.abs(noisy.state[0, :3] - np.array(START[:3])).max() > 0.01
