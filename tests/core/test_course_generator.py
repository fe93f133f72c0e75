"""The random course generator's named ranges (issue 20): the legacy ("v1") ranges draw, for the
same generator, the very courses that ``random_course`` drew before issue 20.

The digests below were recorded with ``random_course`` at commit 0666040 (before issue 20), for
``np.random.default_rng([20, seed])``: sha256 (first 24 hex digits) of the float64 bytes of the
gate array, the start, the flight volume, the floor and the generator's next ``random()`` after
the draw (so the draw also consumes the generator as before).
"""
import hashlib

import numpy as np
import pytest

from gate_sim.core.course_source import random_course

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
    """Today's generator (the ranges of before issue 20)."""
    return random_course(rng, n, **kw)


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
