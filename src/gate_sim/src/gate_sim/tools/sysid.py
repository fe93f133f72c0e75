"""System identification of the velocity response: first-order tau and pure delay per axis.

numpy only (Python 3.8). :func:`resample` puts setpoints (zero-order hold) and measured velocity
(linear) on the Ts grid; :func:`fit_axis` fits the simulator's own model (Tustin lag plus the
``latency_steps`` delay) by a grid over integer delays and a bounded search on tau, optionally
refining the delay to a fraction of a sample. Method and caveats: docs/sysid.md.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..core import spec
from ..core.dynamics import tustin_coefficients

#: Axis names, in command order (``[vx, vy, vz, yaw_rate]``) and units.
AXES = tuple(spec.ACTION_NAMES)
AXIS_UNITS = tuple(spec.ACTION_UNITS)
#: Default bounds of the tau search, s.
TAU_BOUNDS_S = (0.005, 5.0)
#: Default largest delay searched, samples (10 x 20 ms = 200 ms).
MAX_DELAY_SAMPLES = 10
#: Default minimum number of grid samples of a fit (2 s at 50 Hz).
MIN_SAMPLES = 100
#: Default minimum peak-to-peak command per axis (m/s or rad/s) to count as excitation.
MIN_EXCITATION = (0.05, 0.05, 0.05, 0.05)
#: Default relative half width of the stochastic tau range written for training (+-12.5 %: the
#: paper's 0.35..0.45 s around 0.4 s).
TAU_SPREAD = 0.125

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0  # 0.618...

#: Both signals on the common grid: ``t`` (N,) s, ``cmd`` and ``meas`` (N, k).
Resampled = namedtuple("Resampled", "t cmd meas max_meas_gap_s")


class AxisFit(object):
    """Result of :func:`fit_axis` for one axis.

    :ivar axis: axis name ("vx", "vy", "vz", "yaw_rate" or a caller's name).
    :ivar tau_s: identified first-order response time, s, at the best integer delay.
    :ivar delay_samples: best integer delay, samples (the simulator's ``latency_steps``); the
        result (``tau_s``, ``delay_samples``, ``model``, ``rmse``, ``r2``) is this integer fit.
    :ivar delay_frac: refined delay, samples (= ``delay_samples`` without refinement).
    :ivar tau_frac_s: tau at the refined delay (diagnostic: on fast axes a fraction of a sample
        of delay trades off against tau, so it scatters more).
    :ivar rmse: root-mean-square error of the model, axis units.
    :ivar r2: coefficient of determination ``1 - SSE / SST`` of the measurement.
    :ivar vaf: variance accounted for, ``1 - var(error) / var(meas)`` (ignores a constant offset).
    :ivar n: number of samples used.
    :ivar excitation: peak-to-peak of the command, axis units.
    :ivar sse_by_delay: (max_delay + 1,) squared error at the best tau of each integer delay.
    :ivar tau_by_delay: (max_delay + 1,) best tau per integer delay.
    :ivar model: (n,) model velocity at the fit; ``cmd``, ``meas`` the fitted signals.
    :ivar warnings: list of strings (tau or delay at a search bound, poor fit).
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    @property
    def delay_s(self):
        """The integer delay in seconds."""
        return self.delay_samples * self.ts_s

    def summary(self):
        """One-line text summary."""
        return ("%s: tau %.4f s, delay %d samples (%.0f ms; refined %.2f, tau %.4f s), "
                "RMSE %.4g, R2 %.4f"
                % (self.axis, self.tau_s, self.delay_samples, 1000.0 * self.delay_s,
                   self.delay_frac, self.tau_frac_s, self.rmse, self.r2))

    def __repr__(self):
        return "AxisFit(%s)" % self.summary()


# -- resampling ------------------------------------------------------------------------------------


def _times(t, name):
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError("%s must be 1-D, got shape %s" % (name, t.shape))
    if not np.all(np.isfinite(t)):
        raise ValueError("%s must be finite (no NaN or inf)" % name)
    return t


def _values(v, n, name):
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2 or v.shape[0] != n:
        raise ValueError("%s must have %d rows (one per time stamp), got shape %s"
                         % (name, n, v.shape))
    if not np.all(np.isfinite(v)):
        bad = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
        raise ValueError("%s must be finite (no NaN or inf); row %d is %s" % (name, bad, v[bad]))
    return v


def resample(cmd_t, cmd, meas_t, meas, ts_s=spec.TS_S, t_start=None, t_end=None,
             max_meas_gap_s=0.25, cmd_lead=0.5):
    """Command and measurement on a common grid of period ``ts_s``.

    :param cmd_t: (M,) command (setpoint) times, s; ``cmd`` (M,) or (M, k) values.
    :param meas_t: (P,) measurement times, s; ``meas`` (P,) or (P, k) values (same k).
    :param t_start: optional start of the window (s, same clock); default the later first stamp.
    :param t_end: optional end; default the earlier of the last measurement and the last
        command plus one period.
    :param max_meas_gap_s: largest gap between measurements inside the window (linear
        interpolation across a longer one would invent data).
    :param cmd_lead: the command of grid sample ``n`` is the latest one stamped at or before
        ``t[n] + cmd_lead * ts_s`` (zero-order hold). With the default 0.5, a setpoint computed
        from the velocity of sample n (stamped a few ms after it) belongs to sample n, as in the
        simulator's step (observe v[n], command n, then v[n + 1]).
    :return: :data:`Resampled` ``(t (N,), cmd (N, k) zero-order hold, meas (N, k) linear)``.
        Out-of-order stamps are sorted (stable); duplicate measurement stamps keep the last.
    :raises ValueError: non-finite data, mismatched lengths, an empty window, a gap.
    """
    if not (math.isfinite(ts_s) and ts_s > 0):
        raise ValueError("ts_s must be > 0, got %r" % (ts_s,))
    cmd_t, meas_t = _times(cmd_t, "cmd_t"), _times(meas_t, "meas_t")
    cmd, meas = _values(cmd, cmd_t.shape[0], "cmd"), _values(meas, meas_t.shape[0], "meas")
    if cmd.shape[1] != meas.shape[1]:
        raise ValueError("cmd and meas must have the same number of axes, got %d and %d"
                         % (cmd.shape[1], meas.shape[1]))
    if cmd_t.size < 1 or meas_t.size < 2:
        raise ValueError("too few samples: %d commands and %d measurements (need >= 1 and >= 2)"
                         % (cmd_t.size, meas_t.size))
    o = np.argsort(cmd_t, kind="stable")
    cmd_t, cmd = cmd_t[o], cmd[o]
    o = np.argsort(meas_t, kind="stable")
    meas_t, meas = meas_t[o], meas[o]
    keep = np.append(np.diff(meas_t) > 0, True)  # duplicate stamps: keep the last
    meas_t, meas = meas_t[keep], meas[keep]
    t0 = max(cmd_t[0], meas_t[0])
    t1 = min(meas_t[-1], cmd_t[-1] + ts_s)
    if t_start is not None:
        t0 = max(t0, float(t_start))
    if t_end is not None:
        t1 = min(t1, float(t_end))
    if not t1 > t0:
        raise ValueError("command (%.3f..%.3f s) and measurement (%.3f..%.3f s) do not overlap "
                         "in the window" % (cmd_t[0], cmd_t[-1], meas_t[0], meas_t[-1]))
    n = int(math.floor((t1 - t0) / ts_s + 1e-9)) + 1
    t = t0 + ts_s * np.arange(n)
    inside = (meas_t >= t0 - ts_s) & (meas_t <= t1 + ts_s)
    mt = meas_t[inside]
    gaps = np.diff(np.concatenate([[t0], mt[(mt > t0) & (mt < t1)], [t1]]))
    gap = float(gaps.max()) if gaps.size else 0.0
    if gap > max_meas_gap_s:
        raise ValueError("the measurement has a %.3f s gap inside the window (more than "
                         "max_meas_gap_s = %.3f s); cut the window around it"
                         % (gap, max_meas_gap_s))
    # the command of sample n: the latest setpoint stamped up to half a period after t_n (the
    # measurement at t_n comes first, the setpoint computed from it a little later: in the
    # simulator both belong to the same step)
    idx = np.searchsorted(cmd_t, t + cmd_lead * ts_s, side="right") - 1
    c = cmd[np.maximum(idx, 0)]
    m = np.stack([np.interp(t, meas_t, meas[:, j]) for j in range(meas.shape[1])], axis=1)
    return Resampled(t, c, m, gap)


# -- the model ----------------------------------------------------------------------------------


def _scan(g, b):
    """``x[:, n] = b x[:, n-1] + g[:, n]`` (x[:, 0] = g[:, 0]) for rows of ``g`` (K, N), b (K,).

    Hillis-Steele scan: after the pass with shift s, x[n] sums b^j g[n-j] for j < 2s; log2(N)
    passes of whole-array operations; |b| < 1 so every power is bounded.
    """
    x = np.array(g, dtype=np.float64)
    p = np.asarray(b, dtype=np.float64).reshape(-1, 1).copy()
    n = x.shape[1]
    s = 1
    while s < n:
        x[:, s:] += p * x[:, :-s]
        p *= p
        s *= 2
    return x


def delayed(cmd, delay, v0=0.0):
    """The command delayed by ``delay`` samples (float >= 0), pre-history ``v0`` (steady state).

    ``cmd`` (N,) -> (N,); integer delays shift, fractional ones interpolate linearly between the
    two neighbouring integer shifts.
    """
    c = np.asarray(cmd, dtype=np.float64)
    delay = float(delay)
    if not (math.isfinite(delay) and delay >= 0):
        raise ValueError("delay must be finite and >= 0 samples, got %r" % (delay,))
    d = int(math.floor(delay))
    f = delay - d
    n = c.shape[0]
    padded = np.concatenate([np.full(d + 1, float(v0)), c])
    lo = padded[1:1 + n]  # cmd[n - d]
    if f == 0.0:
        return lo.copy()
    hi = padded[0:n]  # cmd[n - d - 1]
    return (1.0 - f) * lo + f * hi


def _simulate_rows(u, tau, ts_s, v0):
    """Model velocity for delayed inputs ``u`` (K, N) and taus (K,); v[0] = v0, pre-history v0."""
    u = np.atleast_2d(u)
    a, b = tustin_coefficients(np.asarray(tau, dtype=np.float64), ts_s)
    g = np.empty_like(u)
    g[:, 0] = v0
    prev = np.concatenate([np.full((u.shape[0], 1), float(v0)), u[:, :-2]], axis=1)
    g[:, 1:] = a.reshape(-1, 1) * (u[:, :-1] + prev)
    return _scan(g, b)


def simulate(cmd, tau_s, delay=0, ts_s=spec.TS_S, v0=0.0):
    """Model response of one axis: the simulator's Tustin lag with ``delay`` samples of latency.

    :param cmd: (N,) commands on the grid (``cmd[n]`` issued at sample n).
    :param tau_s: response time, s; ``delay``: samples (int = ``latency_steps``; float allowed).
    :param v0: velocity at sample 0 (and the steady-state command before it).
    :return: (N,) velocity; ``v[0] = v0``.
    """
    c = np.asarray(cmd, dtype=np.float64)
    if c.ndim != 1 or c.size < 2:
        raise ValueError("cmd must be 1-D with >= 2 samples, got shape %s" % (c.shape,))
    if not (math.isfinite(float(tau_s)) and float(tau_s) > 0):
        raise ValueError("tau_s must be > 0, got %r" % (tau_s,))
    return _simulate_rows(delayed(c, delay, v0)[None], np.array([float(tau_s)]), ts_s, v0)[0]


def _sse_rows(u, meas, tau, ts_s, v0):
    err = _simulate_rows(u, tau, ts_s, v0) - meas[None, :]
    return np.einsum("ij,ij->i", err, err)


def _fit_rows(u, meas, ts_s, v0, tau_bounds, grid=25, iters=36):
    """Vectorised bounded minimisation of the SSE over tau for each row of ``u`` (K, N).

    A log-spaced grid of ``grid`` taus brackets each row's minimum (one grid step each side),
    then golden-section search on log tau narrows the bracket ``iters`` times (a factor 0.618
    each: 36 leave about 4e-8 of the bracket). Returns ``(tau (K,), sse (K,))``.
    """
    k = u.shape[0]
    lo, hi = math.log(tau_bounds[0]), math.log(tau_bounds[1])
    lg = np.linspace(lo, hi, grid)
    sse = _sse_rows(np.repeat(u, grid, axis=0), meas, np.tile(np.exp(lg), k), ts_s,
                    v0).reshape(k, grid)
    i = np.argmin(sse, axis=1)
    a = lg[np.maximum(i - 1, 0)].copy()
    b = lg[np.minimum(i + 1, grid - 1)].copy()
    x1 = b - _GOLDEN * (b - a)
    x2 = a + _GOLDEN * (b - a)
    f1 = _sse_rows(u, meas, np.exp(x1), ts_s, v0)
    f2 = _sse_rows(u, meas, np.exp(x2), ts_s, v0)
    for _ in range(iters):
        left = f1 < f2  # the minimum lies in [a, x2]: x2 -> b, x1 -> x2, new x1
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        new_x = np.where(left, b - _GOLDEN * (b - a), a + _GOLDEN * (b - a))
        f_new = _sse_rows(u, meas, np.exp(new_x), ts_s, v0)
        x1, x2, f1, f2 = (np.where(left, new_x, x2), np.where(left, x1, new_x),
                          np.where(left, f_new, f2), np.where(left, f1, f_new))
    best_grid = sse[np.arange(k), i]
    tau = np.exp(0.5 * (a + b))
    f = _sse_rows(u, meas, tau, ts_s, v0)
    # keep the grid point if the bracket search did not beat it (flat or bound-limited cost)
    worse = f > best_grid
    tau = np.where(worse, np.exp(lg[i]), tau)
    f = np.where(worse, best_grid, f)
    return tau, f


# -- fitting ---------------------------------------------------------------------------------------


def fit_axis(cmd, meas, ts_s=spec.TS_S, axis="axis", max_delay=MAX_DELAY_SAMPLES,
             tau_bounds=TAU_BOUNDS_S, subsample=True, min_samples=MIN_SAMPLES,
             min_excitation=0.05):
    """Fit tau and delay of one axis on grid signals.

    :param cmd: (N,) commands on the grid (zero-order hold); ``meas`` (N,) measured velocity.
    :param max_delay: largest integer delay searched, samples.
    :param tau_bounds: ``(low, high)`` of the tau search, s.
    :param subsample: refine the delay to 0.01 sample around the best integer.
    :param min_samples: refuse fewer grid samples.
    :param min_excitation: refuse a command whose peak-to-peak is below this (axis units).
    :return: :class:`AxisFit`.
    :raises ValueError: bad shapes, NaN, too few samples, too little excitation, bad bounds.
    """
    c = np.asarray(cmd, dtype=np.float64)
    m = np.asarray(meas, dtype=np.float64)
    if c.ndim != 1 or m.ndim != 1:
        raise ValueError("%s: cmd and meas must be 1-D, got shapes %s and %s"
                         % (axis, c.shape, m.shape))
    if c.shape != m.shape:
        raise ValueError("%s: cmd and meas must have the same length, got %d and %d"
                         % (axis, c.size, m.size))
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(m))):
        raise ValueError("%s: cmd and meas must be finite (no NaN or inf)" % axis)
    max_delay = int(max_delay)
    if max_delay < 0:
        raise ValueError("max_delay must be >= 0, got %r" % (max_delay,))
    lo, hi = (float(v) for v in tau_bounds)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError("tau_bounds must be 0 < low < high, got %r" % (tau_bounds,))
    n = c.size
    need = max(int(min_samples), 4 * (max_delay + 1), 3)
    if n < need:
        raise ValueError("%s: too few samples: %d (%.2f s at %.0f Hz); need >= %d"
                         % (axis, n, n * ts_s, 1.0 / ts_s, need))
    ptp = float(np.ptp(c))
    if not ptp >= float(min_excitation):
        raise ValueError("%s: too little excitation: the command spans %.4g (peak to peak), less "
                         "than %.4g; fly a step test or pick a segment that moves this axis"
                         % (axis, ptp, float(min_excitation)))
    v0 = float(m[0])
    delays = np.arange(max_delay + 1)
    u = np.stack([delayed(c, d, v0) for d in delays])
    tau_d, sse_d = _fit_rows(u, m, ts_s, v0, (lo, hi))
    d_best = int(np.argmin(sse_d))
    tau_int = float(tau_d[d_best])
    d_frac, tau_best, sse_best = float(d_best), tau_int, float(sse_d[d_best])
    if subsample:
        for step in (0.1, 0.01):  # two nested grids around the best delay so far
            cand = d_frac + step * np.arange(-10, 11)
            cand = cand[(cand >= 0) & (cand <= max_delay)]
            uf = np.stack([delayed(c, x, v0) for x in cand])
            # tau moves little with a fraction of a sample: search near the integer fit
            near = (max(lo, tau_best / 1.5), min(hi, tau_best * 1.5))
            tf, sf = _fit_rows(uf, m, ts_s, v0, near, grid=7, iters=30)
            j = int(np.argmin(sf))
            if sf[j] <= sse_best:
                d_frac, tau_best, sse_best = float(cand[j]), float(tf[j]), float(sf[j])
    # The result is the integer fit: it is the simulator's model exactly (latency_steps = d), and
    # it is the better-conditioned estimate (on fast axes a fraction of a sample of delay trades
    # off against tau). The refined delay and its tau are reported beside it.
    model = simulate(c, tau_int, d_best, ts_s, v0)
    err = model - m
    sst = float(np.sum((m - m.mean()) ** 2))
    var_m = float(np.var(m))
    rmse = float(math.sqrt(np.mean(err ** 2)))
    r2 = 1.0 - float(np.sum(err ** 2)) / sst if sst > 0 else float("nan")
    vaf = 1.0 - float(np.var(err)) / var_m if var_m > 0 else float("nan")
    warnings = []
    if tau_int <= lo * 1.01 or tau_int >= hi * 0.99:
        warnings.append("tau %.4g s is at the search bound [%g, %g] s" % (tau_int, lo, hi))
    if d_best == max_delay and max_delay > 0:
        warnings.append("delay is at the largest searched (%d samples): raise max_delay"
                        % max_delay)
    if not r2 >= 0.8:
        warnings.append("poor fit (R2 %.3f): check topics, frames and the segment" % r2)
    return AxisFit(axis=axis, tau_s=tau_int, delay_samples=d_best, delay_frac=d_frac,
                   tau_frac_s=tau_best, rmse=rmse, r2=r2, vaf=vaf, n=n, ts_s=ts_s,
                   excitation=ptp, sse_by_delay=sse_d, tau_by_delay=tau_d, model=model,
                   cmd=c, meas=m, warnings=warnings)


def identify(cmd_t, cmd, meas_t, meas, axes=AXES, ts_s=spec.TS_S, t_start=None, t_end=None,
             max_delay=MAX_DELAY_SAMPLES, tau_bounds=TAU_BOUNDS_S, subsample=True,
             min_samples=MIN_SAMPLES, min_excitation=MIN_EXCITATION, skip_unexcited=False,
             max_meas_gap_s=0.25):
    """Resample and fit every requested axis.

    :param cmd_t: (M,) command times (s); ``cmd`` (M, 4) ``[vx, vy, vz, yaw_rate]`` setpoints.
    :param meas_t: (P,) measurement times (s); ``meas`` (P, 4) measured velocity, same order.
    :param axes: names from :data:`AXES` to fit.
    :param min_excitation: per-axis minimum command peak-to-peak (4 values, or one for all).
    :param skip_unexcited: leave out (instead of refusing) axes with too little excitation; they
        are listed in the result's ``skipped``.
    :return: dict with ``fits`` (axis name -> :class:`AxisFit`, in :data:`AXES` order),
        ``skipped`` (axis name -> reason), ``grid`` (:data:`Resampled`).
    :raises ValueError: see :func:`resample` and :func:`fit_axis`; also when no axis is left.
    """
    axes = [a.strip() for a in axes] if not isinstance(axes, str) else [
        a.strip() for a in axes.split(",")]
    unknown = [a for a in axes if a not in AXES]
    if unknown or not axes:
        raise ValueError("axes must be names from %s, got %r" % (", ".join(AXES), axes))
    cmd = np.asarray(cmd, dtype=np.float64)
    meas = np.asarray(meas, dtype=np.float64)
    for name, v in (("cmd", cmd), ("meas", meas)):
        if v.ndim != 2 or v.shape[1] != len(AXES):
            raise ValueError("%s must have shape (n, 4) [vx, vy, vz, yaw_rate], got %s"
                             % (name, v.shape))
    exc = np.broadcast_to(np.asarray(min_excitation, dtype=np.float64), (len(AXES),))
    grid = resample(cmd_t, cmd, meas_t, meas, ts_s, t_start, t_end, max_meas_gap_s)
    fits, skipped = {}, {}
    for name in AXES:
        if name not in axes:
            continue
        j = AXES.index(name)
        try:
            fits[name] = fit_axis(grid.cmd[:, j], grid.meas[:, j], ts_s, name, max_delay,
                                  tau_bounds, subsample, min_samples, float(exc[j]))
        except ValueError as e:
            if skip_unexcited and "too little excitation" in str(e):
                skipped[name] = str(e)
                continue
            raise
    if not fits:
        raise ValueError("no axis could be fitted: %s" % "; ".join(skipped.values()))
    return {"fits": fits, "skipped": skipped, "grid": grid}


# -- results for gate_sim / training --------------------------------------------------------------


def sim_overrides(fits, spread=TAU_SPREAD, base_tau=None, base_low=None, base_high=None):
    """gate_sim config keys (:class:`gate_sim.core.sim_config.SimConfig`) from axis fits.

    :param fits: axis name -> :class:`AxisFit` (a subset of :data:`AXES` is fine).
    :param spread: relative half width of the stochastic tau range (0.125: +-12.5 %).
    :param base_tau: tau_nominal_s of axes that were not fitted (default the paper's,
        :data:`spec.TAU_NOMINAL_S`); ``base_low``/``base_high`` likewise for the range.
    :return: dict with ``tau_nominal_s``, ``tau_low_s``, ``tau_high_s`` (4 floats each, s) and
        ``latency_steps_min``/``latency_steps_max``: the smallest fitted integer delay (the
        deterministic model's latency, the one every tau was fitted with when the axes agree)
        and the largest plus one. The simulator applies one latency to all axes, and a real
        delay is not a whole number of periods and jitters (setpoints, the autopilot's control
        loop and the estimator run asynchronously: a setpoint waits up to one period for the
        next cycle), so the stochastic model draws it from ``d`` and ``d + 1``.
    """
    if not fits:
        raise ValueError("no fits given")
    if not (0 <= float(spread) < 1):
        raise ValueError("spread must be in [0, 1), got %r" % (spread,))
    tau = np.array(spec.TAU_NOMINAL_S if base_tau is None else base_tau, dtype=np.float64)
    low = np.array(spec.TAU_LOW_S if base_low is None else base_low, dtype=np.float64)
    high = np.array(spec.TAU_HIGH_S if base_high is None else base_high, dtype=np.float64)
    delays = []
    for name, f in fits.items():
        j = AXES.index(name)
        tau[j] = f.tau_s
        low[j] = f.tau_s * (1.0 - spread)
        high[j] = f.tau_s * (1.0 + spread)
        delays.append(int(f.delay_samples))
    lmin = min(delays)
    lmax = max(delays) + 1
    r = lambda v: [round(float(x), 4) for x in v]  # noqa: E731
    return {"tau_nominal_s": r(tau), "tau_low_s": r(low), "tau_high_s": r(high),
            "latency_steps_min": int(min(lmin, 50)), "latency_steps_max": int(min(lmax, 50))}


def table(fits, skipped=None):
    """A text table: axis, tau (s), delay (ms / samples), RMSE, R2, VAF; then the refined
    (sub-sample) delay and the tau that goes with it."""
    lines = ["%-9s %8s %9s %8s %10s %8s %8s %6s %12s %10s"
             % ("axis", "tau s", "delay ms", "samples", "RMSE", "R2", "VAF", "n",
                "refined smp", "its tau s")]
    for name in AXES:
        if name in fits:
            f = fits[name]
            lines.append("%-9s %8.4f %9.0f %8d %10.4g %8.4f %8.4f %6d %12.2f %10.4f"
                         % (name, f.tau_s, 1000.0 * f.delay_s, f.delay_samples, f.rmse, f.r2,
                            f.vaf, f.n, f.delay_frac, f.tau_frac_s))
        elif skipped and name in skipped:
            lines.append("%-9s skipped (too little excitation)" % name)
    return "\n".join(lines)


def yaml_text(overrides, header=()):
    """YAML text of ``{"gate_sim": overrides}`` with ``header`` lines as ``#`` comments.

    A tiny emitter (flow lists of numbers, integers) so the core needs no yaml module; the result
    loads with :meth:`gate_sim.core.sim_config.SimConfig.from_yaml`.
    """
    out = ["# " + h if h else "#" for h in header]
    out.append("gate_sim:")
    for k, v in overrides.items():
        if isinstance(v, (list, tuple, np.ndarray)):
            out.append("  %s: [%s]" % (k, ", ".join(repr(float(x)) for x in v)))
        elif isinstance(v, bool):
            out.append("  %s: %s" % (k, "true" if v else "false"))
        elif isinstance(v, (int, np.integer)):
            out.append("  %s: %d" % (k, int(v)))
        else:
            out.append("  %s: %r" % (k, float(v)))
    return "\n".join(out) + "\n"
