"""Algorithm 1 of the paper, branch by branch against hand-computed numbers, and scalar == batch.

Hand numbers: dense term R0 = 3e-4 (pi/4 - |yaw|), then
  approach (x < 0 and vx > 0): + 0.04 (1 - (x^2 + y^2 + z^2) / 15)
  passed   (x > 0):            - 0.05
  otherwise:                   - 0.01
Gate overlap (drone box 0.6 x 0.6 x 0.2 vs gate box 0.15 x 1.8 x 1.22 at the origin) means
|x| < 0.375, |y| < 1.2, |z| < 0.71. Success region: |y| + 0.3 <= 0.78 and |z| + 0.1 <= 0.49.
"""
import math

import numpy as np
import pytest

from gate_sim.core import reward, spec
from gate_sim.core.course_progress import reward_outcome, reward_outcome_batch
from gate_sim.core.reward import GATE_CRASH, GROUND_CRASH, NONE, OUT_OF_BOUNDS, SUCCESS

Q = math.pi / 4


def dense(yaw):
    return 3e-4 * (Q - abs(yaw))


def test_outcome_names():
    assert reward.OUTCOMES[SUCCESS] == "success"
    assert reward.OUTCOMES[GATE_CRASH] == "gate_crash"
    assert reward.OUTCOMES[GROUND_CRASH] == "ground_crash"
    assert reward.OUTCOMES[OUT_OF_BOUNDS] == "out_of_bounds"
    assert reward.OUTCOMES[reward.TIMEOUT] == "timeout"
    assert reward.OUTCOMES[NONE] == "none"


def test_geometry_constants():
    np.testing.assert_allclose(spec.GATE_OPENING_M, [1.56, 0.98], atol=1e-12)
    np.testing.assert_allclose(reward.OVERLAP_M, [0.375, 1.2, 0.71], atol=1e-12)
    assert reward.SUCCESS_Y_M == pytest.approx(0.48, abs=1e-12)
    assert reward.SUCCESS_Z_M == pytest.approx(0.39, abs=1e-12)


# -- dense branches --------------------------------------------------------------------------


def test_dense_approach_branch():
    r, o = reward_outcome(-3.0, 1.0, -0.5, 0.2, 0.7)
    assert o == NONE
    assert r == pytest.approx(3e-4 * (Q - 0.2) + 0.04 * (1 - (9 + 1 + 0.25) / 15), abs=1e-15)


def test_dense_approach_far_away_is_negative():
    r, _ = reward_outcome(-9.0, 0.0, 0.0, 0.0, 1.0)
    assert r == pytest.approx(dense(0.0) + 0.04 * (1 - 81 / 15), abs=1e-15)
    assert r < 0


def test_dense_passed_branch():
    r, o = reward_outcome(1.0, 2.0, 0.0, -0.1, 1.0)
    assert o == NONE
    assert r == pytest.approx(3e-4 * (Q - 0.1) - 0.05, abs=1e-15)


def test_dense_idle_branch_moving_away_or_still():
    for vx in (0.0, -0.5):
        r, o = reward_outcome(-3.0, 1.0, 1.0, 0.0, vx)
        assert o == NONE
        assert r == pytest.approx(dense(0.0) - 0.01, abs=1e-15)


def test_dense_yaw_term_goes_negative_beyond_quarter_pi():
    r, _ = reward_outcome(-3.0, 0.0, 0.0, math.pi, -1.0)
    assert r == pytest.approx(3e-4 * (Q - math.pi) - 0.01, abs=1e-15)


# -- final reward branches ---------------------------------------------------------------------


def test_success_dead_centre():
    # x = 0: neither x < 0 nor x > 0, so the idle branch (-0.01) applies
    r, o = reward_outcome(0.0, 0.0, 0.0, 0.0, 1.0)
    assert o == SUCCESS
    assert r == pytest.approx(dense(0.0) - 0.01 + 100 + 200 + 100, abs=1e-12)


def test_success_off_centre_with_yaw_bonus():
    x, y, z, yaw, vx = -0.2, 0.3, -0.2, 0.3, 1.5
    r, o = reward_outcome(x, y, z, yaw, vx)
    assert o == SUCCESS
    expected = (
        3e-4 * (Q - 0.3)
        + 0.04 * (1 - (0.04 + 0.09 + 0.04) / 15)
        + 100
        + 200 * 100 ** (-(0.09 + 0.04))
        + 100 * (1 - 3 * 0.3 / math.pi)
    )
    assert r == pytest.approx(expected, abs=1e-12)
    # 200 * 100^-0.13 = 200 * 10^-0.26 = 109.908...
    assert 200 * 100 ** -0.13 == pytest.approx(109.9082, abs=1e-4)


def test_success_without_yaw_bonus_beyond_pi_over_6():
    r, o = reward_outcome(0.1, -0.4, 0.3, -0.6, 1.0)
    assert o == SUCCESS
    expected = 3e-4 * (Q - 0.6) - 0.05 + 100 + 200 * 100 ** (-(0.16 + 0.09))
    assert r == pytest.approx(expected, abs=1e-12)


def test_yaw_bonus_is_continuous_at_pi_over_6():
    lim = math.pi / 6
    r_in, _ = reward_outcome(0.0, 0.0, 0.0, lim - 1e-9, 1.0)
    r_out, _ = reward_outcome(0.0, 0.0, 0.0, lim + 1e-9, 1.0)
    # 100 (1 - 3 (pi/6) / pi) = 50: the bonus drops from 50 to 0 at the limit
    assert r_in - r_out == pytest.approx(50.0, abs=1e-6)


@pytest.mark.parametrize(
    "y,z,expected",
    [
        (0.47, 0.0, SUCCESS),
        (0.48, 0.0, SUCCESS),  # |y| + 0.3 = 0.78: on the limit counts as success (<=)
        (0.49, 0.0, GATE_CRASH),
        (-0.49, 0.0, GATE_CRASH),
        (0.0, 0.38, SUCCESS),
        (0.0, 0.39, SUCCESS),  # |z| + 0.1 = 0.49
        (0.0, -0.40, GATE_CRASH),
        (1.19, 0.0, GATE_CRASH),  # still overlapping the post
        (1.21, 0.0, NONE),  # beside the gate
        (0.0, 0.70, GATE_CRASH),
        (0.0, -0.72, NONE),  # below the gate
    ],
)
def test_success_region_and_gate_edges(y, z, expected):
    _, o = reward_outcome(-0.1, y, z, 0.0, 1.0)
    assert o == expected


def test_gate_crash_penalty():
    x, y, z, yaw, vx = -0.3, 0.9, 0.1, 0.1, 1.0
    r, o = reward_outcome(x, y, z, yaw, vx)
    assert o == GATE_CRASH
    want = 3e-4 * (Q - 0.1) + 0.04 * (1 - (0.09 + 0.81 + 0.01) / 15) - 20
    assert r == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize("x,expected",
                         [(-0.374, SUCCESS), (-0.376, NONE), (0.374, SUCCESS), (0.376, NONE)])
def test_gate_overlap_in_x(x, expected):
    assert reward_outcome(x, 0.0, 0.0, 0.0, 1.0)[1] == expected


def test_ground_crash_also_counts_out_of_bounds_penalty():
    # z < -1.5 is below the ground and outside the box: -20 and -5 (Algorithm 1 adds both)
    r, o = reward_outcome(-4.0, 0.0, -1.6, 0.0, 0.0)
    assert o == GROUND_CRASH
    assert r == pytest.approx(dense(0.0) - 0.01 - 20 - 5, abs=1e-12)


@pytest.mark.parametrize(
    "x,y,z,vx,dense_term",
    [
        (-10.1, 0.0, 0.0, -1.0, -0.01),
        (2.1, 0.0, 0.0, 1.0, -0.05),
        (-3.0, 3.1, 0.0, 0.0, -0.01),
        (-3.0, -3.1, 0.0, 0.0, -0.01),
        (-3.0, 0.0, 2.6, 1.0, 0.04 * (1 - (9 + 6.76) / 15)),
    ],
)
def test_out_of_bounds(x, y, z, vx, dense_term):
    r, o = reward_outcome(x, y, z, 0.0, vx)
    assert o == OUT_OF_BOUNDS
    assert r == pytest.approx(dense(0.0) + dense_term - 5, abs=1e-12)


def test_on_the_bounds_is_inside():
    for x, y, z in ((-10.0, 0, 0), (2.0, 0, 0), (-3, 3.0, 0), (-3, -3.0, 0), (-3, 0, 2.5),
                    (-3, 0, -1.5)):
        assert reward_outcome(x, y, z, 0.0, 0.0)[1] == NONE


def test_custom_bounds():
    b = np.array([[-5.0, 1.0], [-2.0, 2.0], [-1.0, 2.0]])
    assert reward_outcome(-3.0, 2.5, 0.0, 0.0, 0.0, bounds=b)[1] == OUT_OF_BOUNDS
    assert reward_outcome(-3.0, 0.0, -1.2, 0.0, 0.0, bounds=b)[1] == GROUND_CRASH
    assert reward_outcome(-3.0, 2.5, 0.0, 0.0, 0.0)[1] == NONE


# -- scalar == batch -----------------------------------------------------------------------------

_EDGES = {
    0: [-10.0, 2.0, -0.375, 0.375, 0.0],
    1: [-3.0, 3.0, -1.2, 1.2, -0.48, 0.48],
    2: [-1.5, 2.5, -0.71, 0.71, -0.39, 0.39],
    3: [-math.pi / 6, math.pi / 6, -math.pi / 4, math.pi / 4],
    4: [0.0],
}


def _random_states(n, seed):
    rng = np.random.default_rng(seed)
    s = np.zeros((n, 8))
    lo = np.array([-10.5, -3.5, -2.0, -math.pi, -2.5])
    hi = np.array([2.5, 3.5, 3.0, math.pi, 2.5])
    s[:, :5] = rng.uniform(lo, hi, (n, 5))
    s[:, 5:] = rng.uniform(-2, 2, (n, 3))
    # a third of the states close to the gate, where every final branch is exercised
    m = n // 3
    s[:m, :3] = rng.uniform([-0.5, -1.4, -0.9], [0.5, 1.4, 0.9], (m, 3))
    # another third: each coordinate on, or a hair either side of, an edge
    for col, edges in _EDGES.items():
        pick = rng.random(n) < 0.5
        pick[:m] = False
        e = rng.choice(edges, n) + rng.choice([-1e-12, 0.0, 1e-12], n)
        s[pick, col] = e[pick]
    return s


def test_scalar_and_batch_agree():
    s = _random_states(6000, seed=11)
    rb, ob = reward_outcome_batch(s)
    assert rb.shape == (6000,) and ob.shape == (6000,)
    assert ob.dtype == np.int8
    rs = np.empty(len(s))
    os_ = np.empty(len(s), dtype=np.int8)
    for i, row in enumerate(s):
        rs[i], os_[i] = reward_outcome(*row[:5].tolist())
    np.testing.assert_array_equal(ob, os_)
    # Bit-for-bit except on success steps: numpy's array power (SIMD) and Python's float pow can
    # differ by one ulp in 100 ** -(y^2 + z^2), i.e. ~6e-14 on a ~400 reward.
    np.testing.assert_array_equal(rb[ob != SUCCESS], rs[ob != SUCCESS])
    np.testing.assert_allclose(rb, rs, rtol=0, atol=1e-12)
    # every outcome appears in the sample
    assert set(np.unique(ob).tolist()) == {NONE, SUCCESS, GATE_CRASH, GROUND_CRASH, OUT_OF_BOUNDS}


def test_scalar_and_batch_agree_with_custom_bounds():
    b = np.array([[-6.0, 1.0], [-2.0, 2.5], [-1.0, 2.0]])
    s = _random_states(2000, seed=12)
    rb, ob = reward_outcome_batch(s, b)
    for i, row in enumerate(s):
        r, o = reward_outcome(*row[:5].tolist(), bounds=b.tolist())
        assert o == ob[i]
        assert r == pytest.approx(rb[i], abs=1e-12)
