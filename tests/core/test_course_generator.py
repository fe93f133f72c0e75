"""The random course generator's named ranges (issue 20): the legacy ("v1") ranges draw, for the
same generator, the very courses that ``random_course`` drew before issue 20; the wide (default)
ranges over many draws, the segment clearance rule, the course argument ``random:N[:RANGES]``
and bad ranges / arguments (ValueError, exit 2 at the CLI).

The digests below were recorded with ``random_course`` at commit 0666040 (before issue 20), for
``np.random.default_rng([20, seed])``: sha256 (first 24 hex digits) of the float64 bytes of the
gate array, the start, the flight volume, the floor and the generator's next ``random()`` after
the draw (so the draw also consumes the generator as before).
"""
import hashlib
import math
import subprocess
import sys

import numpy as np
import pytest

from gate_sim.core import course_rules, course_source, spec
from gate_sim.core.course_file import CourseError, load_course
from gate_sim.core.course_source import LEGACY, random_course
from gate_sim.core.frames import GatePose

VOLUMES = {"default": None, "big": [[-15.0, 15.0], [-10.0, 10.0], [0.0, 5.0]],
           "floor": [[-8.0, 8.0], [-6.0, 6.0], [-1.0, 3.5]]}

#: (volume, seed, gates, digest), recorded at 0666040
RECORDED_V1 = [
    ("default", 0, 1, "1408c381908be91cba23da6c"),
    ("default", 1, 4, "40102e1d29640b0b4af2887c"),
    ("default", 2, 7, "3f9d67851c80a1186f9380d0"),
    ("default", 3, 10, "f5672df08ccebdf081ba2949"),
    ("default", 4, 3, "1ec40c16c407c8be69d662e0"),
    ("default", 5, 6, "42e0cfe90cdf714d45697c87"),
    ("default", 6, 9, "33e478a4a4d0ca06ef8623bd"),
    ("default", 7, 2, "db18056fe23b02aba96f93d8"),
    ("default", 8, 5, "43e5b80639e44c8621aa15b3"),
    ("default", 9, 8, "ffed9f235f0dae2b48c3d1ef"),
    ("default", 10, 1, "df98877fbb572d3fb9b5d616"),
    ("default", 11, 4, "88d9ffdaaf090fa9aa21d5e4"),
    ("big", 0, 1, "63f8a6d57c140274cbef0ce7"),
    ("big", 1, 4, "877ec4cf5ec9071d2c029712"),
    ("big", 2, 7, "707002b738e9865f8fb2cdcd"),
    ("big", 3, 10, "934d81c7839765e93b6d352f"),
    ("big", 4, 3, "6db870790fc70d3a0a7a8294"),
    ("big", 5, 6, "2b41698e879e25c49550f079"),
    ("big", 6, 9, "ba306f8545a49d2d1805e2d1"),
    ("big", 7, 2, "75c0da6882bd297398e834da"),
    ("big", 8, 5, "0bd51671139b7376620c6958"),
    ("big", 9, 8, "531512044d058a9a2b6733a2"),
    ("big", 10, 1, "33db30166dbddc3f464e7b12"),
    ("big", 11, 4, "4e7f6889e5baf2c5da10050b"),
    ("floor", 0, 1, "903878729b4735d8be6793f9"),
    ("floor", 1, 4, "b1b74075deff52f3f2b3ee4e"),
    ("floor", 2, 7, "1cb5ce01e028d9699a8b7722"),
    ("floor", 3, 10, "9fd7d881e1b87d65df2b1d3b"),
    ("floor", 4, 3, "3b21f724f3c473793c377993"),
    ("floor", 5, 6, "56132f7d3d8b1560f63dda3c"),
    ("floor", 6, 9, "2f711a03b774e66e40a8aac0"),
    ("floor", 7, 2, "b4eacb3452c78a50fc118c5b"),
    ("floor", 8, 5, "545d27d63146750fb9f19797"),
    ("floor", 9, 8, "b258465966a8a682861d08c5"),
    ("floor", 10, 1, "283c03a9bc8b5d1d8f0f47c8"),
    ("floor", 11, 4, "1cfe1bd6446ffd8be1c51b5e"),
]

#: random_course(np.random.default_rng(7), 3) at 0666040, in full
RECORDED_V1_SEED7_GATES = [
    [0.9279436090487897, -0.8714073324526836, 2.022974823554767, -2.071964120736988],
    [-1.3571003469862069, -3.1580060421646627, 1.868453331962074, -2.61340985713013],
    [-4.9438801173074225, -0.843400800713026, 1.8805708358434012, 2.7148228230499587]]
RECORDED_V1_SEED7_START = [1.62624106586067, 3.5749242087261788, 1.7308228282942322,
                           -1.2887738307079881]


def legacy_course(rng, n, **kw):
    """The legacy ranges (before issue 20, the only ones)."""
    return random_course(rng, n, ranges=LEGACY, **kw)


def _digest(course, after):
    h = hashlib.sha256()
    for a in (course.gate_array(), np.asarray(course.start, np.float64),
              np.asarray(course.flight_volume, np.float64), np.array([course.floor_z]),
              np.array([after])):
        h.update(np.ascontiguousarray(a, np.float64).tobytes())
    return h.hexdigest()[:24]


@pytest.mark.parametrize("volume,seed,n,digest", RECORDED_V1)
def test_legacy_ranges_draw_the_recorded_courses(volume, seed, n, digest):
    vol = VOLUMES[volume]
    kw = {} if vol is None else {"flight_volume": vol}
    if volume == "floor":
        kw["floor_z"] = 0.0
    rng = np.random.default_rng([20, seed])
    c = legacy_course(rng, n, **kw)
    assert c.n_gates == n
    assert _digest(c, rng.random()) == digest


def test_legacy_ranges_draw_the_recorded_course_in_full():
    c = legacy_course(np.random.default_rng(7), 3)
    assert c.gate_array().tolist() == RECORDED_V1_SEED7_GATES
    assert c.start.tolist() == RECORDED_V1_SEED7_START


# -- the wide (default) ranges ------------------------------------------------------------------

def _frame_walls():
    """The gate frame's four walls as (centre, half size) boxes in the gate frame (from spec)."""
    hx, hy, hz = (float(v) for v in spec.GATE_HALF_M)
    w = float(spec.GATE_WALL_M) / 2.0
    return [((0.0, s * (hy - w), 0.0), (hx, w, hz)) for s in (-1.0, 1.0)] + \
        [((0.0, 0.0, s * (hz - w)), (hx, hy, w)) for s in (-1.0, 1.0)]


def sampled_frame_distance(p0, p1, g, samples=801):
    """The smallest Euclidean distance, m, from points along the segment p0 -> p1 (world) to the
    gate's frame walls: an independent check of ``course_rules.segment_clears_gate``."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    p = np.asarray(p0, float) + t * (np.asarray(p1, float) - np.asarray(p0, float))
    c, s = math.cos(g.yaw), math.sin(g.yaw)
    d = p - np.array([g.x, g.y, g.z])
    q = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
    best = np.inf
    for centre, half in _frame_walls():
        e = np.maximum(np.abs(q - np.array(centre)) - np.array(half), 0.0)
        best = min(best, float(np.sqrt((e * e).sum(axis=1)).min()))
    return best


def check_ranges(c, R, eps=1e-9):
    """Every rule of ``R`` (GeneratorRanges) on course ``c``."""
    vol, floor = c.flight_volume, c.floor_z
    pts = np.array([c.start[:3]] + [g.position for g in c.gates])
    m = R.margin_m
    assert np.all(pts[:, 0] >= vol[0, 0] + m - eps) and np.all(pts[:, 0] <= vol[0, 1] - m + eps)
    assert np.all(pts[:, 1] >= vol[1, 0] + m - eps) and np.all(pts[:, 1] <= vol[1, 1] - m + eps)
    assert R.start_height_m[0] - eps <= c.start[2] - floor <= R.start_height_m[1] + eps
    heights = pts[1:, 2] - floor
    assert np.all(heights >= R.gate_height_m[0] - eps)
    assert np.all(heights <= R.gate_height_m[1] + eps)
    d = np.diff(pts, axis=0)
    dist = np.hypot(d[:, 0], d[:, 1])
    assert R.first_distance_m[0] - eps <= dist[0] <= R.first_distance_m[1] + eps
    assert np.all(dist[1:] >= R.next_distance_m[0] - eps)
    assert np.all(dist[1:] <= R.next_distance_m[1] + eps)
    if R.height_step_max_m is not None:
        assert np.all(np.abs(d[:, 2]) <= R.height_step_max_m + eps)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turns = spec.wrap_angle(np.diff(heading))
    assert np.all(np.abs(turns) <= R.turn_max_rad + eps)
    offs = np.array(c.approach_offsets_rad())
    np.testing.assert_allclose(offs, spec.wrap_angle(c.gate_array()[:, 3] - heading), atol=1e-12)
    assert np.all(np.abs(offs) <= R.gate_yaw_off_max_rad + eps)
    assert abs(float(spec.wrap_angle(c.start[3] - heading[0]))) <= R.start_yaw_jitter_rad + eps
    for i in range(c.n_gates):
        for j in range(i):
            assert not course_rules.gates_overlap(c.gates[i], c.gates[j])
    if R.clearance_m is not None:
        assert course_rules.segment_violations(c, R.clearance_m) == []
        for i in range(c.n_gates):  # segment i: pts[i] -> pts[i + 1], ends gates i - 1 and i
            for j, g in enumerate(c.gates):
                if j not in (i - 1, i):
                    assert sampled_frame_distance(pts[i], pts[i + 1], g) >= R.clearance_m - eps
    return dist, turns, offs, d[:, 2]


def test_the_default_ranges_are_the_wide_ones():
    assert course_source.WIDE is course_source.generator_ranges(None)
    R = course_source.WIDE
    assert R.name == "wide" and R.next_distance_m == (2.5, 8.0)
    assert R.turn_max_rad == pytest.approx(math.radians(135.0))
    assert R.gate_yaw_off_max_rad == pytest.approx(math.radians(60.0))
    assert R.height_step_max_m == 1.0 and R.clearance_m == 0.5
    assert course_source.GENERATOR_RANGES == {"wide": R, "v1": LEGACY}
    c = random_course(3, 4)
    assert c.to_dict() == random_course(3, 4, ranges="wide").to_dict()
    assert c.name == c.source == "random:4"
    assert random_course(3, 4, ranges=LEGACY).name == "random:4:v1"


def test_wide_courses_respect_the_ranges_over_many_draws():
    R = course_source.WIDE
    dist, turns, offs, dz = [], [], [], []
    for seed in range(400):
        n = 1 + seed % 10
        c = random_course(np.random.default_rng([21, seed]), n)
        assert c.n_gates == n
        a, b, o, z = check_ranges(c, R)
        dist.append(a[1:])
        turns.append(b)
        offs.append(o)
        dz.append(z)
    dist, turns = np.concatenate(dist), np.concatenate(turns)
    offs, dz = np.degrees(np.abs(np.concatenate(offs))), np.abs(np.concatenate(dz))
    # the ranges are used, well beyond the legacy ones
    assert dist.min() < 2.7 and dist.max() > 7.5
    assert np.degrees(np.abs(turns)).max() > 125.0
    assert offs.max() > 58.0 and (offs >= 50.0).mean() > 0.1
    assert dz.max() > 0.9


def test_custom_and_legacy_ranges_are_respected():
    narrow = course_source.GeneratorRanges(
        name="narrow", next_distance_m=(3.0, 3.5), turn_max_rad=math.radians(60.0),
        gate_yaw_off_max_rad=math.radians(5.0), height_step_max_m=0.2, clearance_m=1.0,
        gate_height_m=(1.0, 1.6), start_height_m=(1.1, 1.5), margin_m=2.0)
    for seed in range(60):
        c = random_course(seed, 1 + seed % 4, ranges=narrow)
        check_ranges(c, narrow)
        assert c.name == "random:%d:narrow" % c.n_gates
    for seed in range(60):
        check_ranges(random_course(seed, 1 + seed % 6, ranges=LEGACY), LEGACY)


def test_the_clearance_rule():
    g = GatePose(0.0, 0.0, 1.5, 0.0)
    clears = course_rules.segment_clears_gate
    # through the opening (no other gate's opening can be threaded), or through the frame
    assert not clears((-3.0, 0.0, 1.5), (3.0, 0.0, 1.5), g, 0.5)
    assert not clears((-3.0, 0.84, 1.5), (3.0, 0.84, 1.5), g, 0.0)
    # the test is on the outer box, opening included (conservative; at 0.5 m the same)
    assert not clears((-3.0, 0.3, 1.5), (3.0, 0.3, 1.5), g, 0.0)
    assert sampled_frame_distance((-3.0, 0.3, 1.5), (3.0, 0.3, 1.5), g) < 0.5
    # beside the post: the box's half width is 0.9 m
    assert clears((-3.0, 1.41, 1.5), (3.0, 1.41, 1.5), g, 0.5)
    assert not clears((-3.0, 1.39, 1.5), (3.0, 1.39, 1.5), g, 0.5)
    # over the top bar (half height 0.61 m), and a segment that ends short of the grown box
    assert clears((-3.0, 0.0, 2.62), (3.0, 0.0, 2.62), g, 0.5)
    assert not clears((-3.0, 0.0, 2.6), (3.0, 0.0, 2.6), g, 0.5)
    assert clears((-3.0, 0.0, 1.5), (-0.6, 0.0, 1.5), g, 0.5)
    assert not clears((-3.0, 0.0, 1.5), (-0.55, 0.0, 1.5), g, 0.5)
    # the gate's yaw: turned 90 deg, its width lies along x
    g90 = GatePose(0.0, 0.0, 1.5, math.pi / 2.0)
    assert clears((-3.0, 0.6, 1.5), (3.0, 0.6, 1.5), g90, 0.5)
    assert not clears((-3.0, 0.5, 1.5), (3.0, 0.5, 1.5), g90, 0.5)
    # a clear segment is at least the clearance from the frame (Euclidean, sampled)
    rng = np.random.default_rng(5)
    n_clear = 0
    for _ in range(3000):
        p0, p1 = rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3)
        p0[2] += 1.5
        p1[2] += 1.5
        if clears(p0, p1, g, 0.5):
            n_clear += 1
            assert sampled_frame_distance(p0, p1, g) >= 0.5 - 1e-9
    assert n_clear > 300
    # the legacy ranges break it on long courses, the wide ones never
    broken = sum(bool(course_rules.segment_violations(random_course(s, 10, ranges=LEGACY), 0.5))
                 for s in range(30))
    assert broken > 20
    assert all(not course_rules.segment_violations(random_course(s, 10), 0.5)
               for s in range(30))


def test_course_arguments_name_the_ranges():
    parse = course_source.parse_course_arg
    assert parse("random:5").ranges is course_source.WIDE and parse("random:5").label == "random:5"
    assert parse("random:5:wide").label == "random:5"
    src = parse("random:5:v1")
    assert src.ranges is LEGACY and src.label == "random:5:v1" and src.n_random == 5
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    assert src.draw(rng_a).to_dict() == random_course(rng_b, 5, ranges=LEGACY).to_dict()
    assert rng_a.random() == rng_b.random()
    assert parse("random:3").draw(np.random.default_rng(4)).to_dict() == \
        random_course(4, 3).to_dict()
    for bad, words in (("random:5:v2", ["unknown generator ranges 'v2'", "v1", "wide"]),
                       ("random:5:", ["unknown generator ranges"]),
                       ("random:5:v1:x", ["random:N:RANGES"]),
                       ("random::v1", ["random:N"]), ("random:0:v1", ["random:N"]),
                       ("random:x", ["random:N"]), ("random:-1", ["random:N"])):
        with pytest.raises(CourseError) as e:
            parse(bad)
        for w in words:
            assert w in str(e.value), (bad, str(e.value))
    with pytest.raises(ValueError, match="ranges are for random courses"):
        course_source.CourseSource(fixed=random_course(0, 1), ranges=LEGACY)


@pytest.mark.parametrize("kw, field", [
    (dict(next_distance_m=(5.0, 3.0)), "next_distance_m"),
    (dict(first_distance_m=(-1.0, 3.0)), "first_distance_m"),
    (dict(next_distance_m="far"), "next_distance_m"),
    (dict(gate_height_m=(0.2, 2.0)), "gate_height_m"),
    (dict(start_height_m=(0.0, 2.0)), "start_height_m"),
    (dict(turn_max_rad=4.0), "turn_max_rad"),
    (dict(gate_yaw_off_max_rad=math.pi / 2.0), "gate_yaw_off_max_rad"),
    (dict(gate_yaw_off_max_rad=float("nan")), "gate_yaw_off_max_rad"),
    (dict(start_yaw_jitter_rad=-0.1), "start_yaw_jitter_rad"),
    (dict(margin_m=-1.0), "margin_m"),
    (dict(height_step_max_m=0.0), "height_step_max_m"),
    (dict(clearance_m=-0.5), "clearance_m"),
    (dict(clearance_m="0.5"), "clearance_m"),
    (dict(gate_height_m=(1.0, 1.6), height_step_max_m=0.2), "height_step_max_m"),
    (dict(gate_tries=0), "gate_tries"),
    (dict(course_tries=2.5), "course_tries"),
    (dict(name="a:b"), "name"),
    (dict(name=""), "name"),
])
def test_bad_generator_ranges_are_named(kw, field):
    with pytest.raises(ValueError, match=field):
        course_source.GeneratorRanges(**kw)


def test_bad_generator_calls():
    for n in (0, -1, 2.5, "3", True):
        with pytest.raises(ValueError, match="n_gates"):
            random_course(0, n)
    with pytest.raises(ValueError, match="unknown generator ranges 'v9'"):
        random_course(0, 3, ranges="v9")
    with pytest.raises(ValueError, match="too small"):
        random_course(0, 3, flight_volume=[[0, 2], [0, 2], [0, 3]])
    with pytest.raises(ValueError, match="flight_volume"):
        random_course(0, 3, flight_volume=[[0, 2], [0, 2]])
    # no room for the course: a clear error (a CourseError, also the RuntimeError of old)
    tight = course_source.GeneratorRanges(name="tight", course_tries=3)
    with pytest.raises(course_source.CourseGenerationError) as e:
        random_course(0, 30, ranges=tight)
    assert isinstance(e.value, CourseError) and isinstance(e.value, RuntimeError)
    assert "random:30:tight: could not place 30 gates" in str(e.value)


def test_cli_takes_the_ranges_and_exits_2_on_bad_input(tmp_path):
    run = [sys.executable, "-m", "gate_sim.core.course_source"]
    ok = subprocess.run(run + ["random:4:v1", "--seed", "7", "--yaml"], capture_output=True,
                        text=True)
    assert ok.returncode == 0, ok.stderr
    p = tmp_path / "r.yaml"
    p.write_text(ok.stdout)
    assert load_course(str(p)).to_dict() == random_course(
        np.random.default_rng(7), 4, ranges=LEGACY).to_dict()
    ok = subprocess.run(run + ["random:6", "--seed", "2"], capture_output=True, text=True)
    assert ok.returncode == 0 and "off its approach" in ok.stdout
    assert "other gates' frames by >= 0.5 m: yes" in ok.stdout
    for bad, needle in (("random:5:v2", "unknown generator ranges"),
                        ("random:0", "random:N"), ("random:40", "could not place 40 gates")):
        r = subprocess.run(run + [bad], capture_output=True, text=True)
        assert r.returncode == 2 and needle in r.stderr, (bad, r.stderr)
