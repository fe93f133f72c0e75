"""First-order velocity response (Tustin) and pose integration, the paper's equations (1)-(6).

Per axis ``i`` in (vx, vy, vz, yaw rate)::

    a = Ts / (2 tau + Ts),   b = (2 tau - Ts) / (2 tau + Ts)
    v[k+1] = a cmd[k+1] + a cmd[k] + b v[k]          (+ clipped noise, stochastic model)
    p[k+1] = p[k] + v[k+1] Ts                          (x, y, z and yaw; yaw wrapped)

These functions work elementwise on numpy arrays of any leading shape, so the single env (arrays
of shape (4,)) and the vectorised env ((N, 4)) share them.
"""
from __future__ import annotations

import numpy as np

from .spec import wrap_angle


def tustin_coefficients(tau_s, ts_s):
    """Return ``(a, b)`` of the Tustin-discretised first-order lag for response time(s) ``tau_s``."""
    tau = np.asarray(tau_s, dtype=np.float64)
    den = 2.0 * tau + ts_s
    return ts_s / den, (2.0 * tau - ts_s) / den


def step_response(tau_s, ts_s, steps):
    """Velocity response to a unit step command from rest, ``steps`` samples (v[1..steps])."""
    a, b = tustin_coefficients(tau_s, ts_s)
    v, prev, out = 0.0, 0.0, []
    for _ in range(int(steps)):
        v = a * (1.0 + prev) + b * v
        prev = 1.0
        out.append(v)
    return np.asarray(out)


def advance(state, command, prev_command, a, b, ts_s, vel_noise=None):
    """Advance ``state`` (..., 8) in place by one period under ``command`` (..., 4) in SI units.

    :param prev_command: the command of the previous step (..., 4); overwritten with ``command``.
    :param vel_noise: optional (..., 4) additive velocity noise, already clipped.
    """
    v = state[..., 4:8]
    v *= b
    v += a * (command + prev_command)
    if vel_noise is not None:
        v += vel_noise
    state[..., 0:4] += v * ts_s
    state[..., 3] = wrap_angle(state[..., 3])
    prev_command[...] = command
    return state
