"""SimConfig: defaults from spec, validation naming the bad parameter, dict round trip."""
import math

import numpy as np
import pytest

from gate_sim.core import spec
from gate_sim.core.sim_config import SimConfig


def test_defaults_follow_the_paper():
    c = SimConfig()
    assert c.stochastic is False
    assert c.ts_s == pytest.approx(1.0 / 50.0)
    np.testing.assert_array_equal(c.tau_nominal_s, [0.4, 0.4, 0.1, 0.1])
    np.testing.assert_array_equal(c.tau_low_s, [0.35, 0.35, 0.08, 0.08])
    np.testing.assert_array_equal(c.tau_high_s, [0.45, 0.45, 0.13, 0.13])
    np.testing.assert_array_equal(c.bounds, [[-10, 2], [-3, 3], [-1.5, 2.5]])
    np.testing.assert_allclose(c.start,
                               [[-9.5, -3], [-2.5, 2.5], [-1, 2], [-math.pi / 4, math.pi / 4]])
    assert c.max_episode_steps == 2000
    assert c.pos_noise_period_steps == 25
    std, clip = c.vel_noise()
    assert np.all(std >= 0) and np.all(clip >= std)
    np.testing.assert_array_equal(spec.DRONE_BOX_M, [0.6, 0.6, 0.2])
    np.testing.assert_array_equal(spec.GATE_BOX_M, [0.15, 1.8, 1.22])
    assert spec.GATE_WALL_M == 0.12


NAN = float("nan")


@pytest.mark.parametrize(
    "name,value",
    [
        ("ts_s", 0.0),
        ("ts_s", -0.02),
        ("ts_s", NAN),
        ("ts_s", float("inf")),
        ("tau_nominal_s", (0.4, 0.4, 0.1, 0.0)),
        ("tau_nominal_s", (-0.4, 0.4, 0.1, 0.1)),
        ("tau_nominal_s", (0.4, 0.4, 0.1)),
        ("tau_nominal_s", (0.4, NAN, 0.1, 0.1)),
        ("tau_low_s", (0.0, 0.35, 0.08, 0.08)),
        ("tau_high_s", (0.45, 0.45, -0.13, 0.13)),
        ("tau_low_s", (0.5, 0.35, 0.08, 0.08)),  # low > high
        ("vel_noise_std", (0.02, 0.02, -0.01, 0.02)),
        ("vel_noise_clip", (-0.05, 0.05, 0.05, 0.05)),
        ("pos_noise_std", (0.05, -0.05, 0.05)),
        ("pos_noise_clip", (0.1, 0.1, -0.1)),
        ("pos_noise_std", (0.05, 0.05, 0.05, 0.05)),  # wrong length
        ("noise_scale", -1.0),
        ("pos_noise_period_steps", 0),
        ("max_episode_steps", 0),
        ("bounds_m", ((-10.0, 0.05), (-3.0, 3.0), (-1.5, 2.5))),  # x max inside the gate depth
        ("bounds_m", ((-10.0, 2.0), (-0.5, 3.0), (-1.5, 2.5))),  # y min inside the gate width
        ("bounds_m", ((-10.0, 2.0), (-3.0, 3.0), (0.0, 2.5))),  # ground above the gate bottom
        ("bounds_m", ((-10.0, 2.0), (-3.0, 3.0))),
        ("bounds_m", ((-10.0, 2.0), (-3.0, NAN), (-1.5, 2.5))),
        ("start_region", ((-11.0, -3.0), (-2.5, 2.5), (-1.0, 2.0), (-0.7, 0.7))),  # outside bounds
        ("start_region", ((-3.0, -9.5), (-2.5, 2.5), (-1.0, 2.0), (-0.7, 0.7))),  # min > max
    ],
)
def test_bad_parameter_refused_naming_it(name, value):
    with pytest.raises(ValueError, match=name):
        SimConfig(**{name: value})
    # the same through the dict / override path the envs use
    with pytest.raises(ValueError, match=name):
        SimConfig.from_dict({name: list(value) if isinstance(value, tuple) else value})


def test_zero_noise_allowed():
    c = SimConfig(stochastic=True, vel_noise_std=(0.0,) * 4, vel_noise_clip=(0.0,) * 4,
                  noise_scale=0.0)
    std, clip = c.vel_noise()
    np.testing.assert_array_equal(std, 0.0)


def test_unknown_key_named():
    with pytest.raises(ValueError, match="tau_nominal"):
        SimConfig.from_dict({"tau_nominal": [0.4] * 4})


def test_dict_round_trip_and_overrides():
    base = SimConfig(stochastic=True, ts_s=0.01)
    d = base.to_dict()
    assert isinstance(d["bounds_m"], list) and isinstance(d["bounds_m"][0], list)
    again = SimConfig.from_dict(d)
    assert again == base
    c = SimConfig.from_dict({"tau_nominal_s": np.array([0.3, 0.3, 0.2, 0.2])}, base=base)
    assert c.tau_nominal_s == (0.3, 0.3, 0.2, 0.2)
    assert c.ts_s == 0.01 and c.stochastic is True
    # the base is not modified
    assert base.tau_nominal_s == (0.4, 0.4, 0.1, 0.1)
