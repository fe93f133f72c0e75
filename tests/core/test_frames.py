"""World ENU <-> gate frame conversions and quaternion yaw (numpy only)."""
import math

import numpy as np
import pytest

from gate_sim.core import frames
from gate_sim.core.frames import GatePose

GATES = [
    GatePose(),
    GatePose(1.0, 2.0, 0.0, math.pi / 2),
    GatePose(-3.5, 0.7, 1.2, -2.3),
    GatePose(10.0, -4.0, -0.5, math.pi),
    GatePose(0.2, 0.1, 2.0, 3 * math.pi),  # yaw outside [-pi, pi)
]


def test_known_answer_gate_at_1_2_0_facing_north():
    g = GatePose(1.0, 2.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(frames.world_to_gate_position([1.0, 3.0, 0.0], g), [1.0, 0.0, 0.0],
                               atol=1e-12)
    # a point west of the gate is on the gate's left (+y); above it is +z
    np.testing.assert_allclose(frames.world_to_gate_position([0.0, 2.0, 0.5], g), [0.0, 1.0, 0.5],
                               atol=1e-12)
    np.testing.assert_allclose(frames.gate_to_world_position([1.0, 0.0, 0.0], g), [1.0, 3.0, 0.0],
                               atol=1e-12)
    # flying north in the world is flying along the gate normal
    np.testing.assert_allclose(frames.world_to_gate_vector([0.0, 2.0, -0.5], g), [2.0, 0.0, -0.5],
                               atol=1e-12)
    assert float(frames.world_to_gate_yaw(math.pi / 2, g)) == pytest.approx(0.0, abs=1e-12)
    assert float(frames.world_to_gate_yaw(0.0, g)) == pytest.approx(-math.pi / 2, abs=1e-12)


def test_identity_gate_is_identity():
    p = np.array([[-5.0, 1.0, 0.3], [2.0, -1.0, -1.0]])
    np.testing.assert_array_equal(frames.world_to_gate_position(p, GatePose()), p)
    np.testing.assert_array_equal(frames.world_to_gate_vector(p, GatePose()), p)


@pytest.mark.parametrize("gate", GATES)
def test_position_and_vector_round_trip(gate):
    rng = np.random.default_rng(1)
    p = rng.uniform(-10, 10, (50, 3))
    np.testing.assert_allclose(
        frames.gate_to_world_position(frames.world_to_gate_position(p, gate), gate), p, atol=1e-12)
    np.testing.assert_allclose(
        frames.world_to_gate_position(frames.gate_to_world_position(p, gate), gate), p, atol=1e-12)
    v = rng.uniform(-2, 2, (50, 3))
    np.testing.assert_allclose(
        frames.gate_to_world_vector(frames.world_to_gate_vector(v, gate), gate), v, atol=1e-12)
    # rotations preserve length and leave z alone
    w = frames.world_to_gate_vector(v, gate)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), np.linalg.norm(v, axis=1), atol=1e-12)
    np.testing.assert_array_equal(w[:, 2], v[:, 2])
    # the 3x3 rotation agrees with the vector functions
    np.testing.assert_allclose(frames.gate_to_world_vector(v, gate), v @ gate.rotation().T,
                               atol=1e-12)


@pytest.mark.parametrize("gate", GATES)
def test_yaw_round_trip_and_wrap(gate):
    yaws = np.linspace(-3 * math.pi, 3 * math.pi, 37)
    g = frames.world_to_gate_yaw(yaws, gate)
    assert np.all(g >= -math.pi) and np.all(g < math.pi)
    back = frames.gate_to_world_yaw(g, gate)
    np.testing.assert_allclose(np.cos(back), np.cos(yaws), atol=1e-12)
    np.testing.assert_allclose(np.sin(back), np.sin(yaws), atol=1e-12)


@pytest.mark.parametrize("gate", GATES)
def test_full_state_round_trip(gate):
    rng = np.random.default_rng(2)
    for _ in range(10):
        pos = rng.uniform(-10, 10, 3)
        yaw = rng.uniform(-math.pi, math.pi)
        vel = rng.uniform(-2, 2, 3)
        rate = rng.uniform(-1.5, 1.5)
        s = frames.world_to_gate_state(pos, yaw, vel, rate, gate)
        assert s.shape == (8,) and s.dtype == np.float64
        assert s[7] == rate
        p2, y2, v2, r2 = frames.gate_to_world_state(s, gate)
        np.testing.assert_allclose(p2, pos, atol=1e-12)
        assert math.cos(y2 - yaw) == pytest.approx(1.0, abs=1e-12)
        assert -math.pi <= y2 < math.pi
        np.testing.assert_allclose(v2, vel, atol=1e-12)
        assert r2 == rate


def test_full_state_known_answer():
    g = GatePose(1.0, 2.0, 0.0, math.pi / 2)
    s = frames.world_to_gate_state([1.0, -1.0, 0.5], math.pi / 2 + 0.1, [0.0, 1.0, 0.0], 0.3, g)
    # 3 m "south" of a north-facing gate is 3 m before it on its normal
    np.testing.assert_allclose(s, [-3.0, 0.0, 0.5, 0.1, 1.0, 0.0, 0.0, 0.3], atol=1e-12)


@pytest.mark.parametrize("gate", GATES)
def test_command_round_trip(gate):
    rng = np.random.default_rng(4)
    for _ in range(10):
        c = rng.uniform(-2, 2, 4)
        w = frames.gate_command_to_world(c, gate)
        assert w[3] == c[3]
        np.testing.assert_allclose(frames.world_command_to_gate(w, gate), c, atol=1e-12)
        np.testing.assert_allclose(w[:3], frames.gate_to_world_vector(c[:3], gate), atol=1e-12)


def test_command_known_answer():
    g = GatePose(1.0, 2.0, 0.0, math.pi / 2)
    # forward through a north-facing gate is north in the world
    np.testing.assert_allclose(frames.gate_command_to_world([2.0, 0.0, 0.5, 0.1], g),
                               [0.0, 2.0, 0.5, 0.1], atol=1e-12)


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.3, 1.5, -1.5, 3.0, -3.0, math.pi - 1e-9, -math.pi])
def test_quaternion_yaw_round_trip(yaw):
    q = frames.yaw_to_quaternion(yaw)
    assert len(q) == 4 and q[0] == 0.0 and q[1] == 0.0
    assert sum(v * v for v in q) == pytest.approx(1.0, abs=1e-15)
    back = frames.quaternion_to_yaw(*q)
    assert math.cos(back - yaw) == pytest.approx(1.0, abs=1e-12)
    # not normalised: same yaw
    assert frames.quaternion_to_yaw(*[3.0 * v for v in q]) == pytest.approx(back, abs=1e-12)


def test_quaternion_to_yaw_ignores_roll_and_pitch():
    # q = yaw(0.7) * pitch(0.2) * roll(0.3) (ZYX): yaw must come back as 0.7
    def axis_quat(axis, ang):
        s = math.sin(ang / 2)
        v = [0.0, 0.0, 0.0]
        v[axis] = s
        return np.array(v + [math.cos(ang / 2)])

    def mul(a, b):
        ax, ay, az, aw = a
        bx, by, bz, bw = b
        return np.array([
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ])

    q = mul(mul(axis_quat(2, 0.7), axis_quat(1, 0.2)), axis_quat(0, 0.3))
    assert frames.quaternion_to_yaw(*q) == pytest.approx(0.7, abs=1e-12)


def test_gate_pose_rejects_non_finite():
    with pytest.raises(ValueError, match="yaw"):
        GatePose(0.0, 0.0, 0.0, float("nan"))
    with pytest.raises(ValueError, match="x"):
        GatePose(float("inf"), 0.0, 0.0, 0.0)
