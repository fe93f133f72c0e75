"""gate_sim.core.survey: the real gates of an episode off their survey, and the camera that
reports them (issue 20, item 3)."""
import math

import numpy as np
import pytest

from gate_sim.core.course_file import load_course
from gate_sim.core.survey import GateCamera, GateOffsets, revealed

HAIRPIN = load_course("hairpin")


def test_draws_stay_within_the_bounds_and_follow_the_rng():
    off = GateOffsets((0.15, 0.1, 0.05), 0.2)
    d = []
    for seed in range(50):
        real = off.draw(HAIRPIN, np.random.default_rng(seed))
        for g, s in zip(real.gates, HAIRPIN.gates):
            d.append([g.x - s.x, g.y - s.y, g.z - s.z, g.yaw - s.yaw])
    d = np.abs(np.array(d))
    assert np.all(d.max(axis=0) <= [0.15, 0.1, 0.05, 0.2])
    assert np.all(d.max(axis=0) > [0.12, 0.08, 0.04, 0.16])  # the bounds are used
    a = off.draw(HAIRPIN, np.random.default_rng(7))
    b = off.draw(HAIRPIN, np.random.default_rng(7))
    assert a.gates == b.gates and a.gates != HAIRPIN.gates


def test_no_offsets_is_the_surveyed_course():
    off = GateOffsets(0.0, 0.0)
    assert not off.active
    assert off.draw(HAIRPIN, np.random.default_rng(0)) is HAIRPIN
    assert GateOffsets().offset_m == (0.15, 0.15, 0.15) and GateOffsets().reveal_m == 1.5


@pytest.mark.parametrize("kwargs, words", [
    ({"offset_m": -0.1}, "offset_m"), ({"offset_m": (0.1, 0.1)}, "offset_m"),
    ({"offset_m": float("nan")}, "offset_m"), ({"yaw_rad": 4.0}, "yaw_rad"),
    ({"reveal_m": -1.0}, "reveal_m"), ({"offset_m": "far"}, "offset_m")])
def test_bad_bounds_name_the_field(kwargs, words):
    with pytest.raises(ValueError, match=words):
        GateOffsets(**kwargs)


def test_bounds_the_room_cannot_hold_are_an_error():
    with pytest.raises(ValueError, match="no valid real course"):
        GateOffsets((50.0, 50.0, 50.0)).draw(HAIRPIN, np.random.default_rng(0))


def test_the_camera_reports_a_gate_only_within_reach_and_late():
    real = GateOffsets(0.15, 0.2).draw(HAIRPIN, np.random.default_rng(1))
    cam = GateCamera(HAIRPIN, real, reveal_m=1.5, noise_m=0.0, delay_s=0.1,
                     rng=np.random.default_rng(0))
    g0 = real.gates[0]
    far = g0.position + [0.0, 0.0, 5.0]  # far from every gate
    assert not cam.see(0.0, far) and cam.due(1.0) is None  # nothing in view: nothing sent
    near = g0.position + [1.0, 0.5, 0.0]
    assert revealed(near, g0, 1.5) and not revealed(far, g0, 1.5)
    assert cam.see(1.0, near)
    assert cam.due(1.05) is None  # 0.1 s late
    seen = cam.due(1.1)
    np.testing.assert_allclose(seen[0], [g0.x, g0.y, g0.z, g0.yaw])
    s1 = HAIRPIN.gates[1]  # not seen yet: its surveyed pose
    np.testing.assert_allclose(seen[1], [s1.x, s1.y, s1.z, s1.yaw])
    assert cam.due(2.0) is None  # each view goes out once
    # out of reach again: the last seen pose stays
    cam.see(3.0, real.gates[1].position)
    np.testing.assert_allclose(cam.due(4.0)[0], seen[0])


def test_camera_noise_is_on_the_position_only():
    real = GateOffsets(0.1, 0.1).draw(HAIRPIN, np.random.default_rng(2))
    cam = GateCamera(HAIRPIN, real, 1.5, 0.02, 0.0, np.random.default_rng(0))
    errs = []
    for k in range(200):
        cam.see(float(k), real.gates[0].position)
        s = cam.due(float(k))
        errs.append(s[0, 0:3] - real.gates[0].position)
        assert s[0, 3] == pytest.approx(real.gates[0].yaw)
    assert np.std(errs) == pytest.approx(0.02, rel=0.2)
    assert math.isclose(np.mean(errs), 0.0, abs_tol=0.005)


@pytest.mark.parametrize("params, words", [
    ({"gate_offset_m": "far"}, "~gate_offset_m"), ({"gate_offset_m": [0.1, 0.1]}, "~gate_offset_m"),
    ({"gate_offset_m": [-0.1, 0, 0]}, "offset_m"), ({"gate_offset_yaw_rad": 5.0}, "yaw_rad"),
    ({"gate_reveal_m": -1}, "gate_reveal_m"), ({"gate_poses_rate_hz": 0}, "gate_poses_rate_hz"),
    ({"gate_poses_delay_s": -0.1}, "gate_poses_delay_s"), ({"gate_offsets": "on"}, "gate_offsets")])
def test_the_realtime_node_names_a_bad_survey_param(params, words):
    from gate_sim.ros.interface import ParamError
    from gate_sim.ros.sim_params import read_realtime_params

    with pytest.raises(ParamError, match=words):
        read_realtime_params(lambda name, default: params.get(name, default))


def test_the_realtime_params_read_the_launch_text():
    from gate_sim.ros.sim_params import read_realtime_params

    p = {"gate_offsets": "true", "gate_offset_m": "[0.15, 0.1, 0.05]",
         "gate_offset_yaw_rad": "0.1"}
    rt = read_realtime_params(lambda name, default: p.get(name, default))
    assert rt.gate_offsets and rt.gate_offset_m == [0.15, 0.1, 0.05]
    assert rt.gate_offset_yaw_rad == 0.1
    p = {"gate_offsets": "", "gate_offset_m": "", "gate_offset_yaw_rad": ""}  # empty: unset
    rt = read_realtime_params(lambda name, default: p.get(name, default))
    assert not rt.gate_offsets and rt.gate_offset_m == [0.15, 0.15, 0.15]
    assert rt.gate_offset_yaw_rad == 0.2
