"""Evaluation of a policy on the vectorised gate env: outcome shares, returns, time to gate.

Returns and outcomes are always the paper's (Algorithm 1), whatever reward scaling training used.
"""
from __future__ import annotations

from typing import Callable, Dict, Optional

import numpy as np

from gate_sim import spec
from gate_sim.config import SimConfig
from gate_sim.reward import OUTCOMES, SUCCESS
from gate_sim.vec_env import VecGateFlight


def run_episodes(policy: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int = 0,
                 stochastic: bool = True, action_repeat: int = 1,
                 sim: Optional[Dict] = None, record_every: int = 0) -> Dict[str, np.ndarray]:
    """Fly ``episodes`` episodes at once (one drone each) with a batched ``policy``.

    :param policy: maps observations (N, 8) float32 to normalised actions (N, 4).
    :param record_every: if > 0, keep the gate-frame state every this many decisions (trajectories).
    :return: per-episode arrays ``outcome`` (codes), ``ret``, ``steps``, ``final_state`` (N, 8)
        and, if recorded, ``traj`` (T, N, 8) with NaN after each episode's end.
    """
    cfg = SimConfig.from_dict(sim or {}, base=SimConfig(stochastic=bool(stochastic)))
    env = VecGateFlight(int(episodes), config=cfg, autoreset=False)
    obs, _ = env.reset(seed=seed)
    n = int(episodes)
    outcome = np.zeros(n, np.int8)
    ret = np.zeros(n)
    steps = np.zeros(n, np.int64)
    final = np.zeros((n, spec.STATE_DIM))
    traj = [env.state.copy()] if record_every else None
    k = 0
    while env.active.any():
        act = np.asarray(policy(obs), dtype=np.float64).reshape(n, spec.ACTION_DIM)
        was_active = env.active.copy()
        obs, _, term, trunc, info = env.step(act, repeat=action_repeat)
        if "done_index" in info:
            idx = info["done_index"]
            outcome[idx] = info["outcome"][idx]
            ret[idx] = info["episode_return"][idx]
            steps[idx] = info["episode_length"][idx]
            final[idx] = env.state[idx]
        k += 1
        if record_every and k % record_every == 0:
            snap = env.state.copy()
            snap[~was_active] = np.nan
            traj.append(snap)
    out = {"outcome": outcome, "ret": ret, "steps": steps, "final_state": final}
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
    row["time_to_gate_mean_s"] = float(np.mean(t)) if ok.any() else float("nan")
    row["time_to_gate_p95_s"] = float(np.percentile(t, 95)) if ok.any() else float("nan")
    row["centre_offset_mean_m"] = float(np.mean(np.hypot(fs[:, 1], fs[:, 2]))) if ok.any() else float("nan")
    row["abs_yaw_at_gate_mean_rad"] = float(np.mean(np.abs(fs[:, 3]))) if ok.any() else float("nan")
    row["return_mean"] = float(np.mean(res["ret"]))
    row["episodes"] = n
    return row


def evaluate(policy, episodes=1000, seed=10_000, stochastic=True, action_repeat=1, sim=None):
    """Run and summarise; see :func:`run_episodes` and :func:`summarize`."""
    return summarize(run_episodes(policy, episodes, seed, stochastic, action_repeat, sim))
