"""Simulator throughput rows: single gymnasium env (raw and through ``gymnasium.make``),
``VecGateFlight`` at N = 1 ... 4096, deterministic and stochastic, and ``VecGateCourse`` at
N = 1024 on random 5-gate courses (docs/benchmarks.md).

Policies: ``steer`` flies toward the gate centre (episodes end and reset at a realistic rate);
``random`` cycles pre-drawn uniform actions (the action cost is not timed). Resets are inside the
timed loop. ``python -m benchmarks.sim [--quick] [--only TEXT]`` prints these rows alone.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from gate_sim.core.course_rules import FINISHED
from gate_sim.core.reward import OUTCOMES, SUCCESS
from gate_sim.envs.course_vec_env import VecGateCourse, VecGateFlight

from . import table

ENV_ID = "gate_sim/GateFlight-v0"
VEC_SIZES = (1, 64, 1024, 4096)
COURSE_SIZES = (1024,)
COURSE_GATES = 5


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


def action_pool(n, seed=0):
    """A cycle of pre-drawn uniform actions, shape (k, n, 4), about 8 MB at most."""
    k = int(max(4, min(256, (1 << 20) // (4 * n))))
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (k, n, 4))


class Tally:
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


def single_rate(env, policy, seconds, warmup=0.05):
    """Steps/s of a single (gymnasium-style) env flown by ``policy`` ("steer" or "random"),
    resets inside the timed loop: ``(rate, note)``."""
    tally = Tally()
    obs, _ = env.reset(seed=0)
    pool = action_pool(1)[:, 0].astype(np.float32)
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

    return table.time_loop(step, seconds, warmup=warmup), tally.note()


def _need_gymnasium():
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        raise table.SkipRow("gymnasium not installed")


def _kind(stochastic):
    return "stochastic" if stochastic else "deterministic"


def _single_raw(stochastic, policy):
    def row(seconds):
        _need_gymnasium()
        from gate_sim.envs.env import GateFlightEnv

        rate, note = single_rate(GateFlightEnv(stochastic=stochastic), policy, seconds)
        return ("single GateFlightEnv (raw), %s, %s" % (_kind(stochastic), policy), rate,
                "steps/s", note)

    return row


def _single_make(stochastic, policy):
    def row(seconds):
        _need_gymnasium()
        import gymnasium

        import gate_sim  # noqa: F401  (registers the id)

        env = gymnasium.make(ENV_ID, stochastic=stochastic)
        rate, note = single_rate(env, policy, seconds)
        return ("single gymnasium.make (TimeLimit, OrderEnforcing, PassiveEnvChecker), %s, %s"
                % (_kind(stochastic), policy), rate, "steps/s", note)

    return row


def _vec(n, stochastic, policy):
    def row(seconds):
        venv = VecGateFlight(n, stochastic=stochastic)
        tally = Tally()
        obs, _ = venv.reset(seed=0)
        pool = action_pool(n) if policy == "random" else None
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

        rate = table.time_loop(step, seconds, warmup=min(0.2, 0.1 * seconds))
        return ("VecGateFlight N=%d, %s, %s" % (n, _kind(stochastic), policy), rate,
                "drone-steps/s", tally.note())

    return row


def _vec_course(n, stochastic, gates=COURSE_GATES):
    def row(seconds):
        # issue 11's generator ranges (v1): the workload this row timed before issue 20
        venv = VecGateCourse(n, course="random:%d:v1" % gates, stochastic=stochastic)
        tally = Tally()
        obs, _ = venv.reset(seed=0)
        state = {"obs": obs, "passed": 0}

        def step():
            obs, _, term, trunc, info = venv.step(steer_actions(state["obs"][:, :8]))
            state["passed"] += int(info["passed"].sum())
            if "done_index" in info:
                idx = info["done_index"]
                tally.episodes += idx.size
                tally.successes += int(np.count_nonzero(info["outcome"][idx] == FINISHED))
                tally.steps += int(info["episode_length"][idx].sum())
            state["obs"] = obs
            return n

        rate = table.time_loop(step, seconds, warmup=min(0.2, 0.1 * seconds))
        note = tally.note().replace("success", "finished") + ", %d gates passed" % state["passed"]
        return ("VecGateCourse N=%d, random %d-gate courses, %s, steer" % (n, gates,
                                                                         _kind(stochastic)),
                rate, "drone-steps/s", note)

    return row


def register_rows():
    """Add the single-env (group ``single``) and vectorised (group ``vec``, the course env
    included) rows."""
    for policy in ("steer", "random"):
        for stochastic in (False, True):
            table.register(_single_raw(stochastic, policy),
                           name="single raw %s %s" % (_kind(stochastic), policy), group="single")
    for stochastic in (False, True):
        table.register(_single_make(stochastic, "steer"),
                       name="single make %s steer" % _kind(stochastic), group="single")
    for policy in ("steer", "random"):
        for stochastic in (False, True):
            for n in VEC_SIZES:
                table.register(_vec(n, stochastic, policy),
                               name="vec N=%d %s %s" % (n, _kind(stochastic), policy), group="vec")
    for n in COURSE_SIZES:
        table.register(_vec_course(n, True), name="course vec N=%d stochastic steer" % n,
                       group="vec")


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.sim",
                                description="Simulator steps/s (the sim rows of make bench).")
    p.add_argument("--quick", action="store_true", help="0.25 s per row instead of 1.5 s")
    p.add_argument("--seconds", type=float, default=None, help="time per row (overrides --quick)")
    p.add_argument("--only", default=None, help="run only rows whose name contains this text")
    p.add_argument("--list", action="store_true", help="list the registered rows and exit")
    args = p.parse_args(argv)
    register_rows()
    if args.list:
        print("\n".join(table.list_rows()))
        return 0
    seconds = table.seconds_and_header(p, args)
    print(table.format_table(table.run(seconds, args.only)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
