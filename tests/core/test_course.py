"""The course contract (gate_sim.course): loader and bad input, the random generator's rules,
the pass / crash rules, the observation layouts and the lap-time lower bound (numpy only)."""
import copy
import math
import subprocess
import sys

import numpy as np
import pytest

from gate_sim.core import course_file, course_obs, course_rules, course_source, frames, reward, spec
from gate_sim.core.course_file import Course, CourseError, course_from_dict, load_course
from gate_sim.core.course_progress import CourseProgress
from gate_sim.core.course_rules import FINISHED, period_one
from gate_sim.core.course_source import random_course
from gate_sim.core.frames import GatePose
from gate_sim.core.reward import GATE_CRASH, GROUND_CRASH, NONE, OUT_OF_BOUNDS, TIMEOUT


def base_dict():
    return {
        "name": "two",
        "flight_volume": {"x": [-8, 8], "y": [-6, 6], "z": [0, 3.5]},
        "floor_z": 0.0,
        "start": [-6.0, 0.0, 1.5, 0.0],
        "gates": [[-2.0, 0.0, 1.5, 0.0], [2.0, 0.0, 1.5, 0.0]],
    }


def two_gates():
    return course_from_dict(base_dict(), "two.yaml")


# -- loader and shipped courses -----------------------------------------------------------------


def test_shipped_courses_load_and_meet_the_brief():
    named = course_file.named_courses()
    assert {"single", "slalom", "hairpin"} <= set(named)
    for name, path in named.items():
        c = load_course(name)
        assert c.name == name and c.source == path
        assert load_course(path).gate_array().tolist() == c.gate_array().tolist()
    single = load_course("single")
    assert single.n_gates == 1 and single.gates[0].z == 1.5 and single.floor_z == 0.0
    # the paper's bounds around the gate (gate frame) are the volume (world)
    g = single.gates[0].position
    np.testing.assert_allclose(single.flight_volume, spec.BOUNDS_M + g[:, None])
    # the start lies in the paper's start region (gate frame), at rest
    s = single.start
    rel = np.r_[s[:3] - g, s[3]]
    assert np.all(rel >= spec.START_REGION[:, 0]) and np.all(rel <= spec.START_REGION[:, 1])
    hp = load_course("hairpin")
    z = [gate.z for gate in hp.gates]
    assert max(z) - min(z) > 1.0 and math.degrees(hp.total_turn_rad()) > 90.0


def test_yaml_round_trip(tmp_path):
    c = random_course(3, 4)
    p = tmp_path / "r.yaml"
    course_file.save_course(c, str(p))
    back = load_course(str(p))
    assert back.to_dict() == c.to_dict() and back.source == str(p)


def _bad(mutate):
    d = base_dict()
    mutate(d)
    with pytest.raises(CourseError) as e:
        course_from_dict(d, "bad.yaml")
    msg = str(e.value)
    assert msg.startswith("bad.yaml: "), msg
    return msg


@pytest.mark.parametrize("key", ["name", "flight_volume", "floor_z", "start", "gates"])
def test_missing_key_is_named(key):
    assert "missing key %s" % key in _bad(lambda d: d.pop(key))


def test_bad_values_name_their_key_or_gate():
    assert "flight_volume.z" in _bad(lambda d: d["flight_volume"].pop("z"))
    assert "flight_volume.y" in _bad(lambda d: d["flight_volume"].update(y=[1, 1]))
    assert "floor_z" in _bad(lambda d: d.update(floor_z=float("nan")))
    assert "floor_z" in _bad(lambda d: d.update(floor_z="low"))
    assert "start[2]" in _bad(lambda d: d["start"].__setitem__(2, float("inf")))
    assert "gates[1][3]" in _bad(lambda d: d["gates"][1].__setitem__(3, float("nan")))
    assert "gates[1]" in _bad(lambda d: d["gates"][1].pop())  # 3 numbers
    assert "gates[0]" in _bad(lambda d: d["gates"].__setitem__(0, "gate"))
    assert "start" in _bad(lambda d: d.update(start=[1, 2, 3]))
    assert "at least one gate" in _bad(lambda d: d.update(gates=[]))
    assert "gates: must be a list" in _bad(lambda d: d.update(gates={"a": 1}))
    assert "unknown key(s) gate" in _bad(lambda d: d.update(gate=[]))
    assert "name" in _bad(lambda d: d.update(name=""))


def test_outside_the_volume_and_overlaps_are_refused():
    # the gate box (not only its centre) must be inside: 0.9 m half width along y at yaw 0
    msg = _bad(lambda d: d["gates"].__setitem__(1, [2.0, 5.5, 1.5, 0.0]))
    assert "gates[1]" in msg and "outside the flight volume" in msg
    msg = _bad(lambda d: d["gates"].__setitem__(0, [-2.0, 0.0, 3.2, 0.0]))
    assert "gates[0]" in msg and "outside" in msg
    # the start: the drone box inside, above the floor
    assert "start" in _bad(lambda d: d["start"].__setitem__(0, -7.8))
    assert "start" in _bad(lambda d: d.update(start=[-6.0, 0.0, 0.05, 0.0]))
    assert "touches gates[0]" in _bad(lambda d: d.update(start=[-2.0, 0.5, 1.5, 0.0]))
    # two gates whose boxes overlap (a crossed pair) name both indices
    msg = _bad(lambda d: d["gates"].append([2.0, 0.5, 1.5, math.pi / 2]))
    assert "gates[2]" in msg and "gates[1]" in msg
    # side by side with 5 cm between the boxes is fine; touching boxes would not be
    d = base_dict()
    d["gates"][1] = [-2.0, 1.85, 1.5, 0.0]
    course_from_dict(d)
    assert not course_rules.gates_overlap(GatePose(0, 0, 1, 0), GatePose(0, 1.85, 1, 0))
    assert course_rules.gates_overlap(GatePose(0, 0, 1, 0), GatePose(0, 1.75, 1, 0))
    assert not course_rules.gates_overlap(GatePose(0, 0, 1, 0), GatePose(0, 0, 2.3, 0))


def test_bad_files_and_names(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("name: [unclosed\n")
    with pytest.raises(CourseError, match="broken.yaml: invalid YAML"):
        load_course(str(p))
    p.write_text("- just a list\n")
    with pytest.raises(CourseError, match="broken.yaml: expected a mapping"):
        load_course(str(p))
    with pytest.raises(CourseError, match="no such course file"):
        load_course(str(tmp_path / "missing.yaml"))
    with pytest.raises(CourseError, match="unknown course 'nope'.*single"):
        load_course("nope")
    for arg in ("random:0", "random:x", "random:-2"):
        with pytest.raises(CourseError, match="random:N"):
            course_source.parse_course_arg(arg)
    assert course_source.parse_course_arg("random:3").n_random == 3
    assert course_source.parse_course_arg(base_dict()).fixed.n_gates == 2
    with pytest.raises(CourseError, match="<dict>: missing key gates"):
        course_source.parse_course_arg({k: v for k, v in base_dict().items() if k != "gates"})


def test_cli_prints_a_summary_and_exits_2_on_bad_input(tmp_path):
    run = [sys.executable, "-m", "gate_sim.core.course_source"]
    ok = subprocess.run(run + ["hairpin"], capture_output=True, text=True)
    assert ok.returncode == 0 and "lap-time lower bound" in ok.stdout
    rnd = subprocess.run(run + ["random:4", "--seed", "7", "--yaml"], capture_output=True,
                         text=True)
    assert rnd.returncode == 0
    p = tmp_path / "r.yaml"
    p.write_text(rnd.stdout)
    assert load_course(str(p)).to_dict() == random_course(np.random.default_rng(7), 4).to_dict()
    p.write_text(rnd.stdout.replace("floor_z", "flor_z"))
    bad = subprocess.run(run + [str(p)], capture_output=True, text=True)
    assert bad.returncode == 2 and "missing key floor_z" in bad.stderr and str(p) in bad.stderr


# -- the random generator -----------------------------------------------------------------------


def test_random_courses_follow_the_rules():
    # issue 11's rules: the legacy ("v1") ranges since issue 20 (the default's:
    # tests/core/test_course_generator.py)
    vol = course_file.DEFAULT_VOLUME_M
    margin = course_source.RANDOM_MARGIN_M
    eps = 1e-9
    for seed in range(300):
        n = 1 + seed % 6
        c = random_course(seed, n, ranges=course_source.LEGACY)
        assert c.n_gates == n and c.floor_z == vol[2, 0]
        np.testing.assert_array_equal(c.flight_volume, vol)
        pts = np.array([c.start[:3]] + [g.position for g in c.gates])
        assert np.all(pts[:, 0] >= vol[0, 0] + margin - eps)
        assert np.all(pts[:, 0] <= vol[0, 1] - margin + eps)
        assert np.all(pts[:, 1] >= vol[1, 0] + margin - eps)
        assert np.all(pts[:, 1] <= vol[1, 1] - margin + eps)
        assert 0.8 - eps <= c.start[2] - c.floor_z <= 2.0 + eps
        heights = pts[1:, 2] - c.floor_z
        assert np.all(heights >= 0.8 - eps) and np.all(heights <= 2.2 + eps)
        d = np.diff(pts[:, :2], axis=0)
        dist = np.hypot(d[:, 0], d[:, 1])
        assert 3.0 - eps <= dist[0] <= 8.0 + eps
        assert np.all(dist[1:] >= 3.0 - eps) and np.all(dist[1:] <= 6.0 + eps)
        heading = np.arctan2(d[:, 1], d[:, 0])
        turns = spec.wrap_angle(np.diff(heading))
        assert np.all(np.abs(turns) <= math.pi / 2 + eps)
        yaws = np.array([g.yaw for g in c.gates])
        assert np.all(np.abs(spec.wrap_angle(yaws - heading)) <= math.radians(20) + eps)
        assert abs(float(spec.wrap_angle(c.start[3] - heading[0]))) <= math.radians(30) + eps
        for i in range(n):
            for j in range(i):
                assert not course_rules.gates_overlap(c.gates[i], c.gates[j])


def test_random_courses_are_deterministic_and_varied():
    a = random_course(11, 5).to_dict()
    assert random_course(11, 5).to_dict() == a
    assert random_course(np.random.default_rng(11), 5).to_dict() == a
    assert random_course(12, 5).to_dict() != a
    # directions are uniform: first headings spread over all four quadrants
    h = [math.atan2(c.gates[0].y - c.start[1], c.gates[0].x - c.start[0])
         for c in (random_course(s, 1) for s in range(200))]
    counts = np.histogram(h, bins=4, range=(-math.pi, math.pi))[0]
    assert counts.min() > 25, counts
    with pytest.raises(ValueError, match="too small"):
        random_course(0, 3, flight_volume=[[0, 2], [0, 2], [0, 3]])


# -- the rules ----------------------------------------------------------------------------------


def course_step(course, p0, p1, target):
    """``(outcome, new target)`` of one drone's period (:func:`period_one`)."""
    s = np.zeros(8)
    s[0:3] = p1
    _, outcome, passed = period_one(course, float(p0[0]), float(p0[1]), float(p0[2]), s,
                                    int(target))
    return outcome, int(target) + int(passed)


def step(course, p0, p1, target=0):
    return course_step(course, np.array(p0, float), np.array(p1, float), target)


def test_pass_needs_the_target_plane_crossed_inside_the_opening():
    c = two_gates()  # gates at x = -2 and 2, facing +x, 1.5 m high
    assert step(c, [-2.05, 0, 1.5], [-2.01, 0, 1.5]) == (NONE, 0)
    assert step(c, [-2.02, 0, 1.5], [-2.0, 0, 1.5]) == (NONE, 1)  # x reaches 0: passed
    assert step(c, [-2.02, 0.4, 1.8], [-1.98, 0.4, 1.8]) == (NONE, 1)
    # the drone box must be inside the opening at the crossing (|y| <= 0.48, |z| <= 0.39)
    assert step(c, [-2.02, 0.5, 1.5], [-1.98, 0.5, 1.5])[1] == 0
    assert step(c, [-2.02, 0.0, 1.5 + 0.42], [-1.98, 0.0, 1.5 + 0.42])[1] == 0
    # crossing well outside the gate: not a pass, no crash
    assert step(c, [-2.02, 2.0, 1.5], [-1.98, 2.0, 1.5]) == (NONE, 0)
    # backwards does not count
    assert step(c, [-1.98, 0, 1.5], [-2.02, 0, 1.5]) == (NONE, 0)
    # the last gate finishes the course
    assert step(c, [1.99, 0, 1.5], [2.01, 0, 1.5], target=1) == (FINISHED, 2)


def test_a_crossing_is_interpolated():
    """y, z are taken where the centre crosses the plane, not at the step's end."""
    c = two_gates()
    # gate frame x -0.1 -> 0.5, y 0 -> 1.2: y = 0.2 at the plane (inside); the end is clear of
    # the frame (x > 0.45): a pass although the end point is far outside the opening
    assert step(c, [-2.1, 0.0, 1.5], [-1.5, 1.2, 1.5]) == (NONE, 1)
    # x -0.1 -> 0.01, y 0.9 -> 0.45: y = 0.49 at the plane (outside) though the end is inside
    assert step(c, [-2.1, 0.9, 1.5], [-1.99, 0.45, 1.5]) == (NONE, 0)
    # the same in z (limit 0.39 m): 0.9 -> 0.35 above the centre is 0.40 at the plane
    assert step(c, [-2.1, 0.0, 1.5 + 0.9], [-1.99, 0.0, 1.5 + 0.35]) == (NONE, 0)
    assert step(c, [-2.1, 0.0, 1.5 + 0.4], [-1.99, 0.0, 1.5 + 0.35]) == (NONE, 1)


def test_frames_are_solid_for_every_gate_even_after_a_pass():
    c = two_gates()
    # the target's frame: the drone box overlaps the left wall
    assert step(c, [-2.3, 0.7, 1.5], [-2.25, 0.7, 1.5]) == (GATE_CRASH, 0)
    # a non-target gate's frame (target 0, drone at gate 1's frame)
    assert step(c, [1.7, -0.7, 1.5], [1.75, -0.7, 1.5], target=0) == (GATE_CRASH, 0)
    # just passed gate 0 (target 1), then turning sideways while still in its frame's depth
    assert step(c, [-1.9, 0.4, 1.5], [-1.85, 0.55, 1.5], target=1) == (GATE_CRASH, 1)
    # clear of the frame (x > 0.375 past it), the same lateral move is fine
    assert step(c, [-1.6, 0.4, 1.5], [-1.55, 0.55, 1.5], target=1) == (NONE, 1)
    # over the top bar (drone box above the gate box) is fine
    assert step(c, [-2.3, 0.0, 2.3], [-2.25, 0.0, 2.3]) == (NONE, 0)


def test_non_target_gates_may_be_flown_through():
    d = base_dict()
    d["gates"] = [[2.0, 0.0, 1.5, 0.0], [-2.0, 0.0, 1.5, 0.0]]  # the nearer gate is second
    c = course_from_dict(d)
    # through gate 1's opening while gate 0 is the target: nothing happens
    assert step(c, [-2.02, 0, 1.5], [-1.98, 0, 1.5]) == (NONE, 0)
    # then gate 0 counts, and it is not the last
    assert step(c, [1.98, 0, 1.5], [2.02, 0, 1.5]) == (NONE, 1)


def test_ground_wins_over_out_of_bounds_and_crash_wins_over_finish():
    c = two_gates()
    assert step(c, [-6, 0, 0.05], [-6, 0, -0.01]) == (GROUND_CRASH, 0)  # below floor and volume
    assert step(c, [-6, 0, 3.45], [-6, 0, 3.51]) == (OUT_OF_BOUNDS, 0)
    assert step(c, [7.99, 0, 1.5], [8.01, 0, 1.5]) == (OUT_OF_BOUNDS, 0)
    d = base_dict()
    d["floor_z"] = 0.5  # floor above the volume's bottom: ground without out_of_bounds
    c2 = course_from_dict(d)
    assert step(c2, [-6, 0, 0.55], [-6, 0, 0.45]) == (GROUND_CRASH, 0)
    # the last gate crossed while the box touches gate 0's frame: crash, not finished
    d = base_dict()
    d["gates"] = [[2.2, 0.3, 1.5, 0.0], [2.0, 0.0, 1.5, 0.0]]  # gate 0 just beyond gate 1
    c3 = course_from_dict(d)
    assert step(c3, [1.98, -0.4, 1.5], [2.02, -0.4, 1.5], target=1) == (GATE_CRASH, 1)
    assert step(c3, [1.98, 0.2, 1.5], [2.02, 0.2, 1.5], target=1) == (FINISHED, 2)


def test_course_progress_counts_gates_and_times_out():
    c = two_gates()
    p = CourseProgress(c, max_steps_without_pass=5)
    assert p.update([-2.02, 0, 1.5], [-1.98, 0, 1.5]) == (NONE, True)
    assert (p.target, p.gates_passed, p.steps_since_pass) == (1, 1, 0)
    assert p.target_gate == c.gates[1]
    for _ in range(4):
        assert p.update([0, 0, 1.5], [0, 0, 1.5]) == (NONE, False)
    assert p.update([0, 0, 1.5], [0, 0, 1.5]) == (TIMEOUT, False) and p.done
    with pytest.raises(RuntimeError, match="timeout"):
        p.update([0, 0, 1.5], [0, 0, 1.5])
    p.reset()
    p.update([-2.02, 0, 1.5], [-1.98, 0, 1.5])
    assert p.update([1.98, 0, 1.5], [2.02, 0, 1.5]) == (FINISHED, True)
    assert p.gates_passed == 2 and p.target == 2
    # after the last gate the target is the virtual gate 4 m beyond it
    assert p.target_gate == GatePose(6.0, 0.0, 1.5, 0.0)


@pytest.mark.parametrize("rules", [course_rules.COURSE_RULES, course_rules.PAPER_RULES],
                         ids=["course", "paper"])
def test_one_drone_period_equals_the_vectorised_rules_and_reward_bit_for_bit(rules):
    """period_one (the single env, the bridge, the nodes) == events_columns + step_reward (the
    vectorised env): reward, outcome and pass, for both rule sets, on mixed courses and the
    paper's."""
    courses = [random_course(s, 1 + s % 4) for s in range(5)] + [course_file.paper_course()]
    batch = course_rules.CourseBatch(courses)
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(300):
        target = np.array([rng.integers(0, c.n_gates) for c in courses])
        p0 = np.array([c.gate(t).position for c, t in zip(courses, target)])
        p0 += rng.uniform(-0.8, 0.8, p0.shape)
        s1 = np.zeros((len(courses), 8))
        s1[:, 0:3] = p0 + rng.uniform(-0.3, 0.3, p0.shape)
        s1[:, 3:8] = rng.uniform(-3.0, 3.0, (len(courses), 5))
        ev = course_rules.events_columns(batch, p0[:, 0], p0[:, 1], p0[:, 2],
                                         s1[:, 0], s1[:, 1], s1[:, 2],
                                         target, rules.pass_rule == "overlap")
        (xa, ya, za), (xb, yb, zb) = ev["before"], ev["after"]
        tg = ev["target"]
        progress = np.sqrt(xa * xa + ya * ya + za * za) - np.sqrt(xb * xb + yb * yb + zb * zb)
        r = course_obs.step_reward(xb, yb, zb, spec.wrap_angle(s1[:, 3] - tg[3]),
                          tg[4] * s1[:, 4] + tg[5] * s1[:, 5], progress, ev["passed"],
                          ev["cross_y"], ev["cross_z"], ev["outcome"], 0.7,
                          (ev["crash"], ev["ground"], ev["oob"]) if rules.additive_penalties
                          else None)
        for i, c in enumerate(courses):
            one = period_one(c, *p0[i].tolist(), s1[i], int(target[i]), rules, 0.7)
            assert one == (r[i], ev["outcome"][i], ev["passed"][i])
            seen.add(one[1])
    assert {NONE, GATE_CRASH, FINISHED} <= seen


def test_vectorised_rules_match_one_drone_on_mixed_courses():
    courses = [random_course(s, 1 + s % 4) for s in range(6)]
    batch = course_rules.CourseBatch(courses)
    rng = np.random.default_rng(0)
    for _ in range(400):
        target = np.array([rng.integers(0, c.n_gates + 1) for c in courses])
        p0 = np.array([c.gate(t).position for c, t in zip(courses, target)])
        p0 += rng.uniform(-1.0, 1.0, p0.shape)
        p1 = p0 + rng.uniform(-0.3, 0.3, p0.shape)
        out, passed, _ = course_rules.gate_events(batch, p0, p1, target)
        for i, c in enumerate(courses):
            assert course_step(c, p0[i], p1[i], target[i]) == (out[i], target[i] + passed[i])
    # set() grows the padding for a course with more gates
    batch.set(0, random_course(99, 7))
    assert batch.capacity == 7 and batch.courses[0].n_gates == 7


# -- observation --------------------------------------------------------------------------------


def test_observation_layouts_and_the_virtual_gate():
    assert len(course_obs.OBS_LAYOUTS["gate"]) == 8
    assert len(course_obs.OBS_LAYOUTS["gate+next"]) == 12
    assert course_obs.OBS_LAYOUTS["gate"] == spec.STATE_NAMES
    assert course_obs.OBS_LAYOUTS["gate+next"][8:] == ("next_x", "next_y", "next_z", "next_yaw")
    with pytest.raises(ValueError, match="gate\\+next"):
        course_obs.obs_layout_names("next")
    c = random_course(5, 3)
    p = CourseProgress(c)
    pos, yaw, vel, wz = np.array([0.3, -1.0, 1.2]), 2.0, np.array([0.5, -1.0, 0.2]), 0.3
    for target in range(4):
        p.target = target
        g = c.gate(target)
        obs = p.observation(pos, yaw, vel, wz, "gate+next")
        ref = frames.world_to_gate_state(pos, yaw, vel, wz, g)
        np.testing.assert_allclose(obs[:8], ref, atol=1e-12)
        np.testing.assert_allclose(p.observation(pos, yaw, vel, wz), obs[:8])
        nxt = c.gate(target + 1)
        np.testing.assert_allclose(obs[8:11], frames.world_to_gate_position(nxt.position, g),
                                   atol=1e-12)
        assert obs[11] == pytest.approx(float(frames.world_to_gate_yaw(nxt.yaw, g)))
    # past the last gate and at it: the next gate is 4 m straight ahead
    last = c.gates[-1]
    for target in (2, 3):
        p.target = target
        np.testing.assert_allclose(p.observation(pos, yaw, vel, wz, "gate+next")[8:],
                                   [4.0, 0.0, 0.0, 0.0], atol=1e-12)
    v = c.gate(3)
    assert (v.x, v.y) == pytest.approx((last.x + 4 * math.cos(last.yaw),
                                        last.y + 4 * math.sin(last.yaw)))


def test_start_gate_and_the_passed_gate_values():
    """``gate+next+passed``: before gate 0 the passed gate is :func:`course_rules.start_gate`
    (4 m behind the start on the heading start -> gate 0, facing gate 0's way), so the drone at
    the start is 4 m past it, centred; just after the pass of gate k it is gate k, the drone a
    few cm past it inside its opening, and passed_yaw is gate k's yaw less gate k + 1's."""
    names = course_obs.OBS_LAYOUTS["gate+next+passed"]
    assert len(names) == 16 and names[:12] == course_obs.OBS_LAYOUTS["gate+next"]
    assert names[12:] == ("passed_x", "passed_y", "passed_z", "passed_yaw")
    assert course_obs.OBS_UNITS["gate+next+passed"][12:] == ("m", "m", "m", "rad")
    # straight: the start gate 4 m behind the start, yaw 0
    assert course_rules.start_gate(two_gates()) == GatePose(-10.0, 0.0, 1.5, 0.0)
    # a yawed segment: the heading start -> gate 0 is atan2(4, 3); the start yaw plays no part
    d = dict(base_dict(), start=[0.0, 0.0, 1.0, 1.0], gates=[[3.0, 4.0, 1.2, 0.3]],
             flight_volume={"x": [-8, 8], "y": [-6, 8], "z": [0, 3.5]})
    c = course_from_dict(d, "yawed.yaml")
    sg = course_rules.start_gate(c)
    h = math.atan2(4.0, 3.0)
    assert (sg.x, sg.y, sg.z, sg.yaw) == pytest.approx((-2.4, -3.2, 1.0, h))
    obs = course_obs.observe(c.batch(), np.array([c.start_state()]), np.array([0]),
                             "gate+next+passed")[0]
    np.testing.assert_allclose(obs[12:15], [4.0, 0.0, 0.0], atol=1e-12)
    assert obs[15] == pytest.approx(h - 0.3)
    # the tables: pas[:, :, 0] the start gate, pas[:, :, j] the target table of gate j - 1
    c = random_course(5, 3)
    b = c.batch()
    sg = course_rules.start_gate(c)
    np.testing.assert_array_equal(b.pas[:, 0, 0], [sg.x, sg.y, sg.z, sg.yaw, math.cos(sg.yaw),
                                                   math.sin(sg.yaw)])
    np.testing.assert_array_equal(b.pas[:, 0, 1:], b.t[:, 0, :-1])
    st = c.start_state()
    obs = course_obs.observe_one(c, st, 0, "gate+next+passed")
    assert obs[12] == pytest.approx(4.0) and abs(obs[13]) < 1e-9 and abs(obs[14]) < 1e-9
    # just after each pass: a few cm past gate k, 0.2 m off its centre (inside the opening)
    p = CourseProgress(c)
    yaw, vel, wz = 0.1, np.array([1.0, 0.2, 0.0]), 0.0
    for k in range(c.n_gates):
        g = c.gate(k)
        before = frames.gate_to_world_position(np.array([-0.05, 0.2, -0.1]), g)
        after = frames.gate_to_world_position(np.array([0.05, 0.2, -0.1]), g)
        p.target = k
        _, passed = p.update(before, after)
        assert passed and p.target == k + 1
        obs = p.observation(after, yaw, vel, wz, "gate+next+passed")
        assert 0.0 < obs[12] < 0.1 and abs(obs[13]) < spec.GATE_OPENING_HALF_M[0]
        np.testing.assert_allclose(obs[12:15], [0.05, 0.2, -0.1], atol=1e-9)
        assert obs[15] == pytest.approx(float(spec.wrap_angle(g.yaw - c.gate(k + 1).yaw)))
        np.testing.assert_array_equal(obs, course_obs.observe_one(
            c, np.r_[after, yaw, vel, wz], k + 1, "gate+next+passed"))


# -- lap-time lower bound and reward ------------------------------------------------------------


def test_lap_time_lower_bound_on_a_hand_computed_course():
    d = base_dict()
    # start -> gate 0: 4 m along x (2 s at 2 m/s), 1 m up (1 s at 1 m/s): 2 s
    # gate 0 (yaw 90 deg) -> gate 1: world (+3, +5, -0.5) = gate frame (5, -3, -0.5): 2.5 s
    d["start"] = [-6.0, 0.0, 0.5, 0.0]
    d["gates"] = [[-2.0, -3.0, 1.5, math.pi / 2], [1.0, 2.0, 1.0, math.pi / 2]]
    c = course_from_dict(d)
    assert c.lower_bound_s() == pytest.approx(2.0 + 2.5)
    assert course_rules.lap_time_lower_bound_s(load_course("single")) == pytest.approx(3.0)


def test_step_reward_bonus_at_a_pass_and_penalties():
    one = np.ones(1)
    zero = np.zeros(1)
    no = np.zeros(1, bool)
    kw = dict(progress_weight=1.0)
    r_fly = course_obs.step_reward(-3 * one, zero, zero, zero, one, 0.04 * one, no, zero, zero,
                          np.zeros(1, np.int8), **kw)
    expect = (reward.YAW_WEIGHT * math.pi / 4 + reward.PROXIMITY_WEIGHT * (1 - 9 / 15.0) + 0.04)
    assert r_fly[0] == pytest.approx(expect)
    r_pass = course_obs.step_reward(0.01 * one, zero, zero, zero, one, 0.04 * one, ~no, zero, zero,
                           np.zeros(1, np.int8), **kw)
    base = reward.YAW_WEIGHT * math.pi / 4 - reward.PASSED_PENALTY + 0.04
    assert r_pass[0] == pytest.approx(base + 400.0)  # 100 + 200 + 100 at the centre, yaw 0
    for code, pen in ((GATE_CRASH, 20.0), (GROUND_CRASH, 20.0), (OUT_OF_BOUNDS, 5.0)):
        r = course_obs.step_reward(-3 * one, zero, zero, zero, one, 0.04 * one, no, zero, zero,
                          np.full(1, code, np.int8), **kw)
        assert r[0] == pytest.approx(expect - pen)


def test_course_is_immutable_and_validated_on_construction():
    c = two_gates()
    with pytest.raises(Exception):
        c.name = "x"
    with pytest.raises(ValueError):
        c.start[0] = 1.0
    with pytest.raises(CourseError, match="gates"):
        Course("x", course_file.DEFAULT_VOLUME_M, 0.0, [0, 0, 1, 0], ())
    d = copy.deepcopy(base_dict())
    assert course_from_dict(d).to_dict()["gates"] == d["gates"]


def test_courses_dir_can_be_overridden(tmp_path, monkeypatch):
    (tmp_path / "mine.yaml").write_text(course_file.course_to_yaml(two_gates()))
    monkeypatch.setenv("GATE_SIM_COURSES_DIR", str(tmp_path))
    assert course_file.courses_dir() == str(tmp_path)
    assert list(course_file.named_courses()) == ["mine"]
    assert load_course("mine").n_gates == 2
