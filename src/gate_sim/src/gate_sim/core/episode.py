"""Episode set-up and noise draws shared by the single and the vectorised env.

All of an episode's randomness is a function of its 64-bit key (see :mod:`gate_sim.core.noise`).
"""
from __future__ import annotations

import numpy as np

from . import noise, spec
from .dynamics import tustin_coefficients
from .sim_config import SimConfig


def check_state(state, n=None):
    """Validate start state(s): finite, 8 values each. Returns a float64 (n, 8) array."""
    s = np.asarray(state, dtype=np.float64)
    if s.ndim == 1 and n in (None, 1):
        s = s[None, :]
    if s.ndim != 2 or s.shape[1] != spec.STATE_DIM or (n is not None and s.shape[0] != n):
        want = "(%d,)" % spec.STATE_DIM if n in (None, 1) else "(%d, %d)" % (n, spec.STATE_DIM)
        raise ValueError(
            "options['state'] must have shape %s [x, y, z, yaw, vx, vy, vz, yaw_rate], got %s"
            % (want, np.shape(state))
        )
    if not np.all(np.isfinite(s)):
        raise ValueError("options['state'] must be finite, got %s" % s.tolist())
    return s


def check_action(action, n=None):
    """Validate normalised action(s): finite, 4 values each. Never lets NaN/inf into the state."""
    a = np.asarray(action, dtype=np.float64)
    want = (spec.ACTION_DIM,) if n is None else (n, spec.ACTION_DIM)
    if a.shape != want:
        raise ValueError("action must have shape %s, got %s" % (want, a.shape))
    # one sum is finite when every value is (an overflow to inf falls back to the exact test)
    if not np.isfinite(a.sum()) and not np.isfinite(a).all():
        raise ValueError("action must be finite (no NaN or inf), got %s" % a.tolist())
    return a


def episode_init(cfg: SimConfig, keys, states=None):
    """Start states and Tustin coefficients for episodes with the given keys.

    :param keys: (n,) uint64 episode keys.
    :param states: optional (n, 8) start states; otherwise drawn uniformly from
        ``cfg.start_region``, at rest.
    :return: ``(state (n, 8), a (n, 4), b (n, 4), tau (n, 4), latency (n,) int)``.
    """
    keys = np.asarray(keys, dtype=np.uint64)
    n = keys.shape[0]
    lane4 = np.arange(4, dtype=np.uint64)
    region = cfg.start
    u = noise.uniforms(keys[:, None], noise.STREAM_START, lane4[None, :])
    drawn = np.zeros((n, spec.STATE_DIM))
    drawn[:, 0:4] = region[:, 0] + u * (region[:, 1] - region[:, 0])
    state = drawn if states is None else check_state(states, n).copy()
    if cfg.stochastic:
        lo, hi = np.asarray(cfg.tau_low_s), np.asarray(cfg.tau_high_s)
        ut = noise.uniforms(keys[:, None], noise.STREAM_TAU, lane4[None, :])
        tau = lo + ut * (hi - lo)
    else:
        tau = np.empty((n, 4))
        tau[:] = cfg.tau_nominal_s
    tau = tau * cfg.tau_scale
    a, b = tustin_coefficients(tau, cfg.ts_s)
    lmin, lmax = int(cfg.latency_steps_min), int(cfg.latency_steps_max)
    if cfg.stochastic and lmax > lmin:
        ul = noise.uniforms(keys, noise.STREAM_LATENCY, 0)
        latency = np.minimum(lmin + np.floor(ul * (lmax - lmin + 1)).astype(np.int64), lmax)
    else:
        latency = np.full(n, lmin, dtype=np.int64)
    return state, a, b, tau, latency


def velocity_noise(cfg: SimConfig, keys, steps, component_first=False):
    """Clipped velocity noise for (keys, step counters), broadcast; shape (..., 4), or (4, ...)
    with ``component_first``."""
    std, clip = cfg.vel_noise()
    z = noise.normals4(keys, noise.STREAM_VEL, steps, component_first)
    if component_first:
        shape = (4,) + (1,) * (z.ndim - 1)
        std, clip = std.reshape(shape), clip.reshape(shape)
    z *= std
    np.minimum(z, clip, out=z)
    np.maximum(z, -clip, out=z)
    return z


def position_noise(cfg: SimConfig, keys, steps):
    """Clipped position noise for (keys, step counters), broadcast; shape (..., 3)."""
    std, clip = cfg.pos_noise()
    z = noise.normals4(keys, noise.STREAM_POS, steps)[..., :3]
    return np.clip(z * std, -clip, clip)
