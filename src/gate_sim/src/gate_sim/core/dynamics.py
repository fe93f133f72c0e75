"""First-order velocity response (Tustin) and pose integration, the paper's equations (1)-(6);
the second plant's second-order response, discretised exactly (ZOH).

Per axis: ``a = Ts / (2 tau + Ts)``, ``b = (2 tau - Ts) / (2 tau + Ts)``,
``v[k+1] = a (cmd[k+1] + cmd[k]) + b v[k]`` (+ clipped noise), ``p[k+1] = p[k] + v[k+1] Ts`` (yaw
wrapped). Elementwise on numpy arrays: one drone (4,) or N drones (4, N), bit for bit alike; the
whole period is :mod:`gate_sim.core.sim_step`.

The second-order response (:func:`second_order_zoh`; stepped by :mod:`gate_sim.core.plant`):
``V(s) / U(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2)``, with the state ``x = [v, q]`` (velocity and
its rate, the acceleration) ``x' = A x + B u``, ``A = [[0, 1], [-wn^2, -2 zeta wn]]``,
``B = [0, wn^2]``. For a command held over the period (zero-order hold: a setpoint stream at
1/Ts) the exact discretisation is ``x[k+1] = Phi x[k] + Gamma u[k+1]`` with
``Phi = expm(A Ts)`` and ``Gamma = A^-1 (Phi - I) B``; in closed form, with ``sigma = zeta wn``,
``e = exp(-sigma Ts)`` and ``(c, s) = (cos(wd Ts), sin(wd Ts) / wd)``, ``wd = wn sqrt(1 -
zeta^2)`` (zeta < 1; ``(1, Ts)`` at zeta = 1; ``cosh`` / ``sinh`` with ``wn sqrt(zeta^2 - 1)``
above)::

    Phi = e [[c + sigma s, s], [-wn^2 s, c - sigma s]],   Gamma = [1 - Phi11, -Phi21]

so ``v[k+1] = Phi11 v[k] + Phi12 q[k] + (1 - Phi11) u`` and ``q[k+1] = Phi21 (v[k] - u) +
Phi22 q[k]``: at the samples, the continuous response to a held command exactly
(:func:`second_order_step_continuous`).
"""
from __future__ import annotations

import functools
import math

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


@functools.lru_cache(maxsize=4096)
def second_order_zoh(zeta, omega_n, ts_s):
    """``(Phi11, Phi12, Phi21, Phi22)`` of the second-order response's exact (ZOH)
    discretisation for one axis (module docstring; ``Gamma = [1 - Phi11, -Phi21]``), in Python
    floats (the same bits on any machine and for any number of drones)."""
    zeta, wn, ts = float(zeta), float(omega_n), float(ts_s)
    if not (zeta > 0.0 and wn > 0.0 and ts > 0.0):
        raise ValueError("second-order plant: zeta, omega_n and Ts must be > 0, got %r, %r, %r"
                         % (zeta, wn, ts))
    sigma = zeta * wn
    if zeta < 1.0:
        wd = wn * math.sqrt(1.0 - zeta * zeta)
        c, s = math.cos(wd * ts), math.sin(wd * ts) / wd
    elif zeta == 1.0:
        c, s = 1.0, ts
    else:
        wh = wn * math.sqrt(zeta * zeta - 1.0)
        c, s = math.cosh(wh * ts), math.sinh(wh * ts) / wh
    e = math.exp(-sigma * ts)
    return e * (c + sigma * s), e * s, -e * s * wn * wn, e * (c - sigma * s)


def second_order_step_continuous(zeta, omega_n, t_s):
    """The continuous second-order response to a unit step at t = 0 from rest: velocity and
    acceleration ``(v(t), q(t))`` at times ``t_s`` (arrays), the analytic solution (zeta < 1:
    ``v = 1 - exp(-zeta wn t) (cos(wd t) + zeta / sqrt(1 - zeta^2) sin(wd t))``)."""
    t = np.asarray(t_s, dtype=np.float64)
    z, wn = float(zeta), float(omega_n)
    sigma = z * wn
    e = np.exp(-sigma * t)
    if z < 1.0:
        wd = wn * math.sqrt(1.0 - z * z)
        v = 1.0 - e * (np.cos(wd * t) + sigma / wd * np.sin(wd * t))
        q = e * wn * wn / wd * np.sin(wd * t)
    elif z == 1.0:
        v = 1.0 - e * (1.0 + wn * t)
        q = e * wn * wn * t
    else:
        wh = wn * math.sqrt(z * z - 1.0)
        v = 1.0 - e * (np.cosh(wh * t) + sigma / wh * np.sinh(wh * t))
        q = e * wn * wn / wh * np.sinh(wh * t)
    return v, q


def second_order_overshoot(zeta):
    """Peak overshoot of the second-order step response, a fraction of the step:
    ``exp(-pi zeta / sqrt(1 - zeta^2))`` for zeta < 1, else 0."""
    z = float(zeta)
    return math.exp(-math.pi * z / math.sqrt(1.0 - z * z)) if z < 1.0 else 0.0
