"""Fly a batched policy on the vectorised gate env and summarise the episodes; robustness sweeps.

The numbers behind the trainer's evaluations and the evaluator's tables (docs/evaluation.md).
Returns and outcomes are always the paper's (Algorithm 1), whatever reward scaling training used.
"""
from __future__ import annotations

import math
import time
from typing import Callable, Dict, List, Optional

import numpy as np

from gate_sim import spec
from gate_sim.config import SimConfig
from gate_sim.reward import OUTCOMES, SUCCESS
from gate_sim.vec_env import VecGateFlight


def run_episodes(policy: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int = 0,
                 stochastic: bool = True, action_repeat: int = 1,
                 sim: Optional[Dict] = None, record_every: int = 0) -> Dict[str, np.ndarray]:
    """Fly ``episodes`` episodes at once (one drone each, drone ``i`` seeded ``seed + i``).

    :param policy: maps observations (N, 8) float32 to normalised actions (N, 4).
    :param record_every: if > 0, keep the gate-frame state every this many decisions (trajectories).
    :return: per-episode arrays ``outcome`` (codes), ``ret``, ``steps``, ``final_state`` (N, 8)
        and, if recorded, ``traj`` (T, N, 8) with NaN after each episode's end.
    """
    cfg = SimConfig.from_dict(sim or {}, base=SimConfig(stochastic=bool(stochastic)))
    env = VecGateFlight(int(episodes), config=cfg, autoreset=False)
    obs, _ = env.reset(seed=seed)
    return fly_until_done(env, obs, policy, action_repeat, record_every, lambda: env.state)


def fly_until_done(env, obs, policy, action_repeat, record_every, snapshot, info_keys=()):
    """Step ``env`` (a vectorised env reset with ``autoreset=False``) with ``policy`` until every
    drone's episode has ended.

    :param snapshot: returns the (N, 8) state to record (final states and trajectories).
    :param info_keys: per-drone integer ``info`` entries to keep at each episode's end.
    :return: per-episode ``outcome``, ``ret``, ``steps``, ``final_state`` and the
        ``info_keys``; with ``record_every`` also ``traj`` (T, N, 8), NaN after each end.
    """
    n = env.num_envs
    out = {"outcome": np.zeros(n, np.int8), "ret": np.zeros(n), "steps": np.zeros(n, np.int64),
           "final_state": np.zeros((n, spec.STATE_DIM))}
    for key in info_keys:
        out[key] = np.zeros(n, np.int64)
    traj = [snapshot().copy()] if record_every else None
    k = 0
    while env.active.any():
        act = np.asarray(policy(obs), dtype=np.float64).reshape(n, spec.ACTION_DIM)
        was_active = env.active.copy()
        obs, _, _, _, info = env.step(act, repeat=action_repeat)
        if "done_index" in info:
            idx = info["done_index"]
            out["outcome"][idx] = info["outcome"][idx]
            out["ret"][idx] = info["episode_return"][idx]
            out["steps"][idx] = info["episode_length"][idx]
            out["final_state"][idx] = snapshot()[idx]
            for key in info_keys:
                out[key][idx] = info[key][idx]
        k += 1
        if record_every and k % record_every == 0:
            snap = snapshot().copy()
            snap[~was_active] = np.nan
            traj.append(snap)
    if record_every:
        out["traj"] = np.stack(traj)
    return out


def summarize(res: Dict[str, np.ndarray], ts_s: float = spec.TS_S) -> Dict[str, float]:
    """Table row: outcome shares (%), time to gate (s, successes), offsets at the gate, return."""
    outcome, n = res["outcome"], len(res["outcome"])
    row = {}
    for code, name in enumerate(OUTCOMES):
        if name != "none":
            row[name + "_pct"] = 100.0 * float(np.mean(outcome == code))
    ok = outcome == SUCCESS
    t = res["steps"][ok] * ts_s
    fs = res["final_state"][ok]
    nan = float("nan")
    row["time_to_gate_mean_s"] = float(np.mean(t)) if ok.any() else nan
    row["time_to_gate_p95_s"] = float(np.percentile(t, 95)) if ok.any() else nan
    row["centre_offset_mean_m"] = float(np.mean(np.hypot(fs[:, 1], fs[:, 2]))) if ok.any() else nan
    row["abs_yaw_at_gate_mean_rad"] = float(np.mean(np.abs(fs[:, 3]))) if ok.any() else nan
    row["return_mean"] = float(np.mean(res["ret"]))
    row["episodes"] = n
    return row


def evaluate(policy, episodes=1000, seed=10_000, stochastic=True, action_repeat=1, sim=None):
    """Run and summarise; see :func:`run_episodes` and :func:`summarize`."""
    return summarize(run_episodes(policy, episodes, seed, stochastic, action_repeat, sim))


def evaluate_controller(controller, episodes: int, seed: int, stochastic: bool = True,
                        sim: Optional[Dict] = None) -> Dict[str, float]:
    """:func:`evaluate` for a :class:`gate_policy.controllers.Controller` at its action repeat."""
    return evaluate(controller.act_batch, episodes, seed, stochastic, controller.action_repeat, sim)


def sample_trajectories(controller, n: int, seed: int, stochastic: bool = True,
                        sim: Optional[Dict] = None):
    """The first ``n`` episodes of the evaluation (same seeds), recorded every decision.

    :return: ``(traj (T, n, 8) with NaN after each end, outcome codes (n,))``.
    """
    res = run_episodes(controller.act_batch, n, seed=seed, stochastic=stochastic,
                       action_repeat=controller.action_repeat, sim=sim, record_every=1)
    return res["traj"], res["outcome"]


# -- robustness sweeps -------------------------------------------------------------------------

#: Default settings of the robustness sweeps (``evaluate --sweep-tau`` etc. replace them).
SWEEP_DEFAULTS = {
    "tau_scale": (0.5, 0.75, 1.0, 1.5, 2.0),
    "latency_ms": (0, 20, 40, 60, 80, 100),
    "noise_scale": (0.0, 1.0, 2.0, 3.0),
}


def build_sweeps(values=None):
    """name -> (axis label, [(setting label, numeric x, sim overrides)]) for the given settings.

    :param values: ``{"tau_scale": [...], "latency_ms": [...], "noise_scale": [...]}``; missing
        entries take :data:`SWEEP_DEFAULTS`. Latencies must be multiples of the 20 ms period.
    :raises ValueError: a bad setting, named.
    """
    v = dict(SWEEP_DEFAULTS, **(values or {}))
    period_ms = 1000.0 * spec.TS_S
    for ms in v["latency_ms"]:
        steps = ms / period_ms
        if ms < 0 or abs(steps - round(steps)) > 1e-9 or round(steps) > 50:
            raise ValueError("sweep latency %g ms must be a multiple of %g ms in 0..%g ms"
                             % (ms, period_ms, 50 * period_ms))
    for name in ("tau_scale", "noise_scale"):
        if any(not (k >= 0 and math.isfinite(k)) for k in v[name]) or \
                (name == "tau_scale" and any(k <= 0 for k in v[name])):
            raise ValueError("bad %s sweep values %s" % (name, list(v[name])))
    return {
        "tau_scale": ("response time tau (x paper's stochastic range)", [
            ("x%g" % k, k, {"tau_scale": k}) for k in v["tau_scale"]]),
        "latency_ms": ("added command latency (ms)", [
            ("%g ms" % ms, ms, {"latency_steps_min": int(round(ms / period_ms)),
                                "latency_steps_max": int(round(ms / period_ms))})
            for ms in v["latency_ms"]]),
        "noise_scale": ("noise (x default sigma and clip)", [
            ("x%g" % k, k, {"noise_scale": k}) for k in v["noise_scale"]]),
    }


#: The default sweeps: tau x0.5 ... x2, latency 0 ... 100 ms, noise x0 ... x3.
SWEEPS = build_sweeps()


def run_sweeps(controllers: List, episodes: int, seed: int, sim: Optional[Dict] = None,
               on_point=None, sweeps=None) -> List[Dict]:
    """Success % and mean time to gate per sweep setting and controller, stochastic model.

    The same seeds at every setting (common random numbers), so the curves are smooth.

    :param on_point: optional ``on_point(row, seconds)`` after each point (progress logs).
    """
    rows = []
    for sweep, (_, settings) in (sweeps or SWEEPS).items():
        for label, x, overrides in settings:
            for ctl in controllers:
                t0 = time.monotonic()
                s = evaluate_controller(ctl, episodes, seed, True, dict(sim or {}, **overrides))
                row = {"sweep": sweep, "setting": label, "value": x, "policy": ctl.label,
                       "success_pct": s["success_pct"],
                       "time_to_gate_mean_s": s["time_to_gate_mean_s"],
                       "gate_crash_pct": s["gate_crash_pct"],
                       "ground_crash_pct": s["ground_crash_pct"],
                       "out_of_bounds_pct": s["out_of_bounds_pct"],
                       "timeout_pct": s["timeout_pct"], "episodes": s["episodes"]}
                rows.append(row)
                if on_point:
                    on_point(row, time.monotonic() - t0)
    return rows
