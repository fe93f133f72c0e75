"""Counter-based random numbers: every random quantity of an episode (start, tau, latency, plant,
noise of each step) is a pure function of a 64-bit episode key and a counter.

The key is drawn from the env's ``np_random`` at reset, so N vectorised drones reproduce N single
envs bit for bit. Mixer: SplitMix64's finaliser (Steele, Lea and Flood, OOPSLA 2014); normals: a
65536-entry inverse-CDF table (max 4.3 sigma; every noise term is clipped well inside that).
"""
from __future__ import annotations

import statistics

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)
_S11 = np.uint64(11)

#: Streams: independent sequences under one episode key.
STREAM_START = 1
STREAM_TAU = 2
STREAM_VEL = 3
STREAM_POS = 4
STREAM_LATENCY = 5
STREAM_PLANT = 6  #: the randomised plant's draws (:func:`gate_sim.core.plant.plant_draws`)
_N_STREAMS = np.uint64(8)

_TABLE = None


def normal_table():
    """The 65536 standard-normal quantiles, Phi^-1((i + 0.5) / 65536), built once on first use."""
    global _TABLE
    if _TABLE is None:
        inv = statistics.NormalDist().inv_cdf
        _TABLE = np.array([inv((i + 0.5) / 65536.0) for i in range(65536)], dtype=np.float64)
    return _TABLE


def mix(keys, stream, counter):
    """Hash ``(key, stream, counter)`` to uint64, elementwise with broadcasting."""
    k = np.asarray(keys, dtype=np.uint64)
    c = np.asarray(counter, dtype=np.uint64) * _N_STREAMS + np.uint64(stream)
    with np.errstate(over="ignore"):
        z = k + (c + np.uint64(1)) * _GOLDEN
        z = (z ^ (z >> _S30)) * _M1
        z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def uniforms(keys, stream, counter):
    """Uniform floats in [0, 1), 53-bit, one per broadcast element of the inputs."""
    return (mix(keys, stream, counter) >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)


def normals4(keys, stream, counter, component_first=False):
    """Four standard normals per broadcast element: shape ``broadcast(keys, counter).shape + (4,)``,
    or ``(4,) + shape`` with ``component_first`` (same values, the vectorised env's layout).

    The four 16-bit fields of each hash index the quantile table (read as native uint16 words, so
    the field order is the machine's byte order; every target here is little-endian).
    """
    h = mix(keys, stream, counter)
    shape = np.shape(h)
    idx = np.ascontiguousarray(h).view(np.uint16).reshape(shape + (4,))
    if component_first:
        idx = np.moveaxis(idx, -1, 0)
    return normal_table()[idx]


def key_from_generator(rng):
    """Draw one 64-bit episode key from a ``numpy.random.Generator`` (the env's ``np_random``)."""
    return np.uint64(rng.integers(0, 2**64, dtype=np.uint64))
