"""First-order velocity response (Tustin) and pose integration, the paper's equations (1)-(6).

Per axis: ``a = Ts / (2 tau + Ts)``, ``b = (2 tau - Ts) / (2 tau + Ts)``,
``v[k+1] = a (cmd[k+1] + cmd[k]) + b v[k]`` (+ clipped noise), ``p[k+1] = p[k] + v[k+1] Ts`` (yaw
wrapped). Elementwise on numpy arrays: one drone (4,) or N drones (4, N), bit for bit alike; the
whole period is :mod:`gate_sim.core.sim_step`.
"""
from __future__ import annotations

import numpy as np

from .spec import wrap_angle


def tustin_coefficients(tau_s, ts_s):
    """``(a, b)`` of the Tustin-discretised first-order lag for response time(s) ``tau_s``."""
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


def advance(pose, vel, command, prev_command, a, b, ts_s, vel_noise=None):
    """Advance one period in place. All arrays are component-first: axis 0 indexes
    (x, y, z, yaw) for ``pose`` and (vx, vy, vz, yaw rate) for the others, so a single drone uses
    shape (4,) and N drones (4, N) (contiguous rows, the fast layout for numpy).

    :param command: this step's SI command; ``prev_command`` (the previous step's) is overwritten
        with it.
    :param vel_noise: optional additive velocity noise, already clipped.
    """
    vel *= b
    vel += a * (command + prev_command)
    if vel_noise is not None:
        vel += vel_noise
    pose += vel * ts_s
    pose[3] = wrap_angle(pose[3])
    prev_command[...] = command
