"""Throughput benchmark of the gate task: ``python -m gate_sim.bench [--quick]``.

Prints a markdown table, one row per registered measurement. Rows are plain functions that take
the time budget in seconds and return ``(name, value, unit)`` or ``(name, value, unit, note)``;
register more with :func:`register` (a decorator, or a call for closures)::

    from gate_sim import bench

    @bench.register(group="bridge")
    def bridge_round_trip(seconds):
        ...
        return "bridge round trip", rate, "steps/s"

A row that cannot run here (a missing optional dependency) raises :class:`SkipRow` and is listed
as skipped. Only numpy is needed for the simulator rows; the single-env rows need gymnasium,
because :mod:`gate_sim.env` is a gymnasium env.

Policies: ``steer`` is a fixed proportional controller that flies toward the gate centre (forward
at 0.6 of full scale, y, z and yaw driven to 0), so episodes end and reset at a realistic rate
(mostly successes, a few hundred steps each); ``random`` draws uniform actions in [-1, 1]^4 from a
pre-generated pool, so the action cost is not timed. Episode resets are inside the timed loop.
Each value is the best of three equal time windows (``--quick``: 0.25 s per row, else 1.5 s).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional

import numpy as np

from . import spec
from .reward import OUTCOMES, SUCCESS
from .vec_env import VecGateFlight

ENV_ID = "gate_sim/GateFlight-v0"
VEC_SIZES = (1, 64, 1024, 4096)


class SkipRow(Exception):
    """Raised by a row function that cannot run here; the message says why."""


@dataclass
class Row:
    func: Callable[[float], tuple]
    name: str
    group: str = "sim"


@dataclass
class Result:
    name: str
    value: Optional[float]
    unit: str
    note: str = ""
    group: str = "sim"
    skipped: Optional[str] = None


#: Registered rows, in the order they print.
ROWS: List[Row] = []


def register(func=None, *, name=None, group="sim"):
    """Register a row function ``f(seconds) -> (name, value, unit[, note])``.

    Use as ``@register``, ``@register(group="td3")`` or ``register(f, name="...")``; ``name`` is
    what ``--only`` matches and what a skipped row prints (default: the function name).
    """

    def deco(f):
        ROWS.append(Row(f, name or getattr(f, "__name__", "row"), group))
        return f

    return deco(func) if func is not None else deco


# -- policies ------------------------------------------------------------------------------------


def steer_actions(obs):
    """Proportional steering toward the gate centre for observations (N, 8); actions (N, 4)."""
    a = np.empty((obs.shape[0], 4))
    a[:, 0] = 0.6
    np.clip(-1.0 * obs[:, 1], -1.0, 1.0, out=a[:, 1])
    np.clip(-2.0 * obs[:, 2], -1.0, 1.0, out=a[:, 2])
    np.clip(-1.5 * obs[:, 3], -1.0, 1.0, out=a[:, 3])
    return a


def steer_action(obs):
    """:func:`steer_actions` for one observation (8,), in plain Python (cheap per call)."""
    y, z, yaw = float(obs[1]), float(obs[2]), float(obs[3])
    return np.array([0.6, min(1.0, max(-1.0, -y)), min(1.0, max(-1.0, -2.0 * z)),
                     min(1.0, max(-1.0, -1.5 * yaw))])


def _action_pool(n, seed=0):
    """A cycle of pre-drawn uniform actions, shape (k, n, 4), about 8 MB at most."""
    k = int(max(4, min(256, (1 << 20) // (4 * n))))
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (k, n, 4))


# -- timing --------------------------------------------------------------------------------------


def _time_loop(step, seconds, warmup=0.05, chunks=3):
    """Call ``step()`` (returns units done) for ``warmup``, then for ``seconds`` split into
    ``chunks`` equal windows; return the best window's units per second (the machine may be
    shared, and interference only ever slows a window down)."""
    t_end = time.perf_counter() + warmup
    while time.perf_counter() < t_end:
        step()
    best = 0.0
    for _ in range(chunks):
        done = 0
        t0 = time.perf_counter()
        t_end = t0 + seconds / chunks
        while True:
            done += step()
            t = time.perf_counter()
            if t >= t_end:
                break
        best = max(best, done / (t - t0))
    return best


class _Tally:
    """Counts finished episodes and successes for the note column."""

    def __init__(self):
        self.episodes = 0
        self.successes = 0
        self.steps = 0

    def note(self):
        if self.episodes == 0:
            return "no episode ended in the run"
        return "%d episodes ended in the run, %.0f%% success, mean length %.0f steps" % (
            self.episodes, 100.0 * self.successes / self.episodes, self.steps / self.episodes)


# -- single env rows ---------------------------------------------------------------------------


def _single_rate(env, policy, seconds, warmup=0.05):
    """Steps/s of a single (gymnasium-style) env flown by ``policy`` ("steer" or "random"),
    resets inside the timed loop: ``(rate, note)``."""
    tally = _Tally()
    obs, _ = env.reset(seed=0)
    pool = _action_pool(1)[:, 0].astype(np.float32)
    state = {"obs": obs, "k": 0, "len": 0}

    def step():
        if policy == "steer":
            a = steer_action(state["obs"])
        else:
            state["k"] = (state["k"] + 1) % len(pool)
            a = pool[state["k"]]
        obs, _, term, trunc, info = env.step(a)
        state["len"] += 1
        if term or trunc:
            tally.episodes += 1
            tally.successes += info.get("outcome") == OUTCOMES[SUCCESS]
            tally.steps += state["len"]
            state["len"] = 0
            obs, _ = env.reset()
        state["obs"] = obs
        return 1

    return _time_loop(step, seconds, warmup=warmup), tally.note()


def _need_gymnasium():
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        raise SkipRow("gymnasium not installed")


def _single_raw(stochastic, policy):
    def row(seconds):
        _need_gymnasium()
        from .env import GateFlightEnv

        rate, note = _single_rate(GateFlightEnv(stochastic=stochastic), policy, seconds)
        return "single GateFlightEnv (raw), %s, %s" % (_kind(stochastic), policy), rate, "steps/s", note

    return row


def _single_make(stochastic, policy):
    def row(seconds):
        _need_gymnasium()
        import gymnasium

        import gate_sim  # noqa: F401  (registers the id)

        env = gymnasium.make(ENV_ID, stochastic=stochastic)
        rate, note = _single_rate(env, policy, seconds)
        return ("single gymnasium.make (TimeLimit, OrderEnforcing, PassiveEnvChecker), %s, %s"
                % (_kind(stochastic), policy), rate, "steps/s", note)

    return row


# -- vectorised rows -----------------------------------------------------------------------------


def _kind(stochastic):
    return "stochastic" if stochastic else "deterministic"


def _vec(n, stochastic, policy):
    def row(seconds):
        venv = VecGateFlight(n, stochastic=stochastic)
        tally = _Tally()
        obs, _ = venv.reset(seed=0)
        pool = _action_pool(n) if policy == "random" else None
        state = {"obs": obs, "k": 0}

        def step():
            if pool is None:
                a = steer_actions(state["obs"])
            else:
                state["k"] = (state["k"] + 1) % len(pool)
                a = pool[state["k"]]
            obs, _, term, trunc, info = venv.step(a)
            if "done_index" in info:
                idx = info["done_index"]
                tally.episodes += idx.size
                tally.successes += int(np.count_nonzero(info["outcome"][idx] == SUCCESS))
                tally.steps += int(info["episode_length"][idx].sum())
            state["obs"] = obs
            return n

        rate = _time_loop(step, seconds, warmup=min(0.2, 0.1 * seconds))
        return "VecGateFlight N=%d, %s, %s" % (n, _kind(stochastic), policy), rate, "drone-steps/s", tally.note()

    return row


def _register_defaults():
    for policy in ("steer", "random"):
        for stochastic in (False, True):
            register(_single_raw(stochastic, policy), name="single raw %s %s" % (_kind(stochastic), policy),
                     group="single")
    for stochastic in (False, True):
        register(_single_make(stochastic, "steer"), name="single make %s steer" % _kind(stochastic),
                 group="single")
    for policy in ("steer", "random"):
        for stochastic in (False, True):
            for n in VEC_SIZES:
                register(_vec(n, stochastic, policy), name="vec N=%d %s %s" % (n, _kind(stochastic), policy),
                         group="vec")


_register_defaults()


# -- running and printing --------------------------------------------------------------------------


def run(seconds, only=None, rows=None):
    """Run the registered rows (those whose name contains ``only``), ``seconds`` each."""
    results = []
    for row in rows if rows is not None else ROWS:
        if only and only not in row.name:
            continue
        try:
            out = row.func(seconds)
        except SkipRow as exc:
            results.append(Result(row.name, None, "", group=row.group, skipped=str(exc)))
            continue
        name, value, unit = out[:3]
        note = out[3] if len(out) > 3 else ""
        results.append(Result(name, float(value), unit, note, row.group))
    return results


def _fmt(v):
    if v is None:
        return "-"
    if v >= 100:
        return "{:,.0f}".format(v)
    return "{:.3g}".format(v)


def format_table(results):
    lines = ["| benchmark | value | unit | note |", "|---|---:|---|---|"]
    for r in results:
        if r.skipped is not None:
            lines.append("| %s | - | - | skipped: %s |" % (r.name, r.skipped))
        else:
            lines.append("| %s | %s | %s | %s |" % (r.name, _fmt(r.value), r.unit, r.note))
    return "\n".join(lines)


def header(seconds):
    return "gate_sim bench: Python %s, numpy %s, %s, %s CPUs, %.2f s per row, Ts = %.3f s" % (
        platform.python_version(), np.__version__, platform.machine(), os.cpu_count(), seconds, spec.TS_S)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m gate_sim.bench", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="0.25 s per row instead of 1.5 s")
    p.add_argument("--seconds", type=float, default=None, help="time per row (overrides --quick)")
    p.add_argument("--only", default=None, help="run only rows whose name contains this text")
    p.add_argument("--list", action="store_true", help="list the registered rows and exit")
    args = p.parse_args(argv)
    if args.list:
        for row in ROWS:
            print("%-8s %s" % (row.group, row.name))
        return 0
    seconds = args.seconds if args.seconds is not None else (0.25 if args.quick else 1.5)
    if not seconds > 0:
        p.error("--seconds must be > 0")
    print(header(seconds))
    print()
    sys.stdout.flush()
    print(format_table(run(seconds, args.only)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
