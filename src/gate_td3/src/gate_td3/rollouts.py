"""Fly a batched policy on a task and summarise the episodes; robustness sweeps.

The one rollout loop and summary of the trainer's evaluations and the evaluator's tables
(docs/evaluation.md, docs/course.md "Evaluation") on :class:`gate_sim.course_vec_env.VecGateCourse`.
A :class:`Task` is configuration: the paper's single gate (:data:`PAPER`, what
:class:`gate_sim.envs.course_vec_env.VecGateFlight` configures) or race courses
(:func:`course_task`). Drone
``i`` of a run is seeded ``seed + i`` (its course drawn first), so policies flown with the same
seed meet the same courses and noise. Returns are the task's reward, unscaled.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from gate_sim.core import spec
from gate_sim.core.course_rules import COURSE_RULES, PAPER_RULES, Rules
from gate_sim.core.course_source import parse_course_arg
from gate_sim.core.reward import SUCCESS
from gate_sim.core.sim_config import SimConfig
from gate_sim.envs.course_vec_env import VecGateCourse

#: Summary row of the single gate (:func:`summarize`): outcome shares (%), time to gate (s,
#: successes), centre offset and |yaw| at the gate, return.
PAPER_ROW = ("success_pct", "gate_crash_pct", "ground_crash_pct", "out_of_bounds_pct",
             "timeout_pct", "time_to_gate_mean_s", "time_to_gate_p95_s", "centre_offset_mean_m",
             "abs_yaw_at_gate_mean_rad", "return_mean", "episodes")
#: Summary row of a course: outcome shares, completion (finished %), gates passed (mean, % of
#: gates), lap times (finished episodes; also over the lower bound), return; for the trainer's
#: model selection also ``success_pct`` (= completion) and ``time_to_gate_mean_s`` (= lap time).
COURSE_ROW = ("finished_pct", "gate_crash_pct", "ground_crash_pct", "out_of_bounds_pct",
              "timeout_pct", "completion_pct", "gates_passed_mean", "gate_completion_pct",
              "lap_time_mean_s", "lap_time_p95_s", "lap_time_over_bound_mean", "return_mean",
              "episodes", "success_pct", "time_to_gate_mean_s")


@dataclasses.dataclass(frozen=True)
class Task:
    """What is flown and how it is reported; the single gate and a race course differ only here.

    :param course: a course argument (:func:`gate_sim.course.parse_course_arg`; ``"paper"`` is
        built by the env from its SimConfig).
    :param rules: :class:`gate_sim.course.Rules` (its ``progress_weight`` is the reward's).
    :param observation: the env's layout (None: the policy's); a policy of another layout gets
        :func:`gate_policy.controllers.adapt_observation` of it (the virtual next gate; a
        16-input policy on the single gate is refused: the passed gate is a course's).
    :param row: the keys of :func:`summarize`'s row, in order.
    :param kind: its report format (:mod:`gate_td3.evaluate`, :mod:`gate_td3.logs`).
    """

    course: Any = "paper"
    rules: Rules = PAPER_RULES
    observation: Optional[str] = "gate"
    row: Tuple[str, ...] = PAPER_ROW
    kind: str = "gate"

    def source(self, config=None):
        """The :class:`gate_sim.course.CourseSource` (``config``: the SimConfig of ``"paper"``)."""
        return parse_course_arg(self.course, config=config)


#: The paper's single gate.
PAPER = Task()
#: Race courses: the course reward, plane crossing, starts at rest; the env takes the policy's
#: observation layout.
COURSE = Task("random:5", COURSE_RULES, None, COURSE_ROW, "course")


def course_task(course) -> Task:
    """:data:`COURSE` on ``course`` (parsed now: a bad one raises
    :class:`gate_sim.core.course_file.CourseError`, named); a :class:`Task` is returned as is."""
    if isinstance(course, Task):
        return course
    return dataclasses.replace(COURSE, course=parse_course_arg(course))


def run_episodes(policy: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int = 0,
                 stochastic: bool = True, action_repeat: int = 1, sim: Optional[Dict] = None,
                 record_every: int = 0, task=PAPER, observation: str = "gate") -> Dict:
    """Fly ``episodes`` episodes of ``task`` at once (one drone each, drone ``i`` seeded
    ``seed + i``).

    :param policy: maps observations (N, D) float32 of layout ``observation`` to normalised
        actions (N, 4).
    :param task: a :class:`Task` or a course argument (:func:`course_task`).
    :param record_every: if > 0, keep the course-frame state every this many decisions.
    :return: per-episode arrays ``outcome`` (codes), ``ret``, ``steps`` (periods),
        ``gates_passed``, ``final_state`` (N, 8) (course frame: the gate frame on the single
        gate), ``n_gates``, ``lower_bound_s``; ``courses`` (list of Course), ``task`` and, if
        recorded, ``traj`` (T, N, 8) with NaN after each episode's end.
    """
    from gate_policy.controllers import adapt_observation

    task = course_task(task)
    cfg = SimConfig.from_dict(sim or {}, base=SimConfig(stochastic=bool(stochastic)))
    n = int(episodes)
    env = VecGateCourse(n, course=task.course, observation=task.observation or observation,
                        config=cfg, autoreset=False, rules=task.rules)
    obs, _ = env.reset(seed=seed)
    out = {"outcome": np.zeros(n, np.int8), "ret": np.zeros(n), "steps": np.zeros(n, np.int64),
           "gates_passed": np.zeros(n, np.int64), "final_state": np.zeros((n, spec.STATE_DIM))}
    traj = [env.world_state.copy()] if record_every else None
    k = 0
    while env.active.any():
        act = np.asarray(policy(adapt_observation(obs, observation)), dtype=np.float64)
        was_active = env.active.copy()
        obs, _, _, _, info = env.step(act.reshape(n, spec.ACTION_DIM), repeat=action_repeat)
        if "done_index" in info:
            idx = info["done_index"]
            out["outcome"][idx] = info["outcome"][idx]
            out["ret"][idx] = info["episode_return"][idx]
            out["steps"][idx] = info["episode_length"][idx]
            out["gates_passed"][idx] = info["gates_passed"][idx]
            out["final_state"][idx] = env.world_state[idx]
        k += 1
        if record_every and k % record_every == 0:
            snap = env.world_state.copy()
            snap[~was_active] = np.nan
            traj.append(snap)
    if record_every:
        out["traj"] = np.stack(traj)
    courses = env.courses
    out["n_gates"] = np.array([c.n_gates for c in courses], dtype=np.int64)
    out["lower_bound_s"] = np.array([c.lower_bound_s() for c in courses])
    out["courses"], out["task"] = courses, task
    return out


def summarize(res: Dict, ts_s: float = spec.TS_S, task=None) -> Dict[str, float]:
    """Table row of a run: the keys ``task.row`` (default ``res["task"]``, else the single
    gate's), from one set of metrics of both tasks. Code 1 (success / finished) gives
    ``success_pct`` = ``completion_pct`` and ``time_to_gate_*`` = ``lap_time_*`` (the durations
    of its episodes); ``centre_offset_mean_m`` (|(y, z)|) and ``abs_yaw_at_gate_mean_rad`` are
    their final states in the frame of the course's last gate (the gate frame on the single gate).
    """
    task = task or res.get("task") or PAPER
    outcome, names = res["outcome"], task.rules.outcome_names
    ok = outcome == SUCCESS
    t = res["steps"][ok] * ts_s
    nan = float("nan")

    def over_ok(f):
        return lambda: float(f()) if ok.any() else nan

    def at_last_gate():  # final (y, z, yaw) of the episodes of ``ok`` in their last gate's frame
        g = np.array([c.gate_array()[-1] for c in res["courses"]])[ok]
        fs = res["final_state"][ok]
        c, s = np.cos(g[:, 3]), np.sin(g[:, 3])
        yaw = fs[:, 3] - g[:, 3]
        return (-s * (fs[:, 0] - g[:, 0]) + c * (fs[:, 1] - g[:, 1]), fs[:, 2] - g[:, 2],
                yaw - 2.0 * math.pi * np.round(yaw / (2.0 * math.pi)))

    m = {name + "_pct": (lambda code=code: 100.0 * float(np.mean(outcome == code)))
         for code, name in enumerate(names)}
    m["success_pct"] = m["completion_pct"] = m[names[SUCCESS] + "_pct"]
    m["time_to_gate_mean_s"] = m["lap_time_mean_s"] = over_ok(lambda: np.mean(t))
    m["time_to_gate_p95_s"] = m["lap_time_p95_s"] = over_ok(lambda: np.percentile(t, 95))
    m["centre_offset_mean_m"] = over_ok(lambda: np.mean(np.hypot(*at_last_gate()[:2])))
    m["abs_yaw_at_gate_mean_rad"] = over_ok(lambda: np.mean(np.abs(at_last_gate()[2])))
    m["lap_time_over_bound_mean"] = over_ok(lambda: np.mean(t / res["lower_bound_s"][ok]))
    m["gates_passed_mean"] = lambda: float(np.mean(res["gates_passed"]))
    m["gate_completion_pct"] = lambda: 100.0 * float(np.sum(res["gates_passed"])
                                                     / max(np.sum(res["n_gates"]), 1))
    m["return_mean"] = lambda: float(np.mean(res["ret"]))
    m["episodes"] = lambda: len(outcome)
    return {key: m[key]() for key in task.row}


def lap_time_vs(res: Dict, ref: Dict, ts_s: float = spec.TS_S) -> Dict[str, float]:
    """Lap times of ``res`` against ``ref`` (the same seeds, so the same courses) on the
    episodes both finished: ``lap_time_vs_ref`` = sum of ``res`` lap times / sum of ``ref``'s
    (NaN when none), ``lap_time_vs_ref_mean`` = mean of the per-course ratios,
    ``both_finished``."""
    both = (res["outcome"] == SUCCESS) & (ref["outcome"] == SUCCESS)
    nan = float("nan")
    if not both.any():
        return {"lap_time_vs_ref": nan, "lap_time_vs_ref_mean": nan, "both_finished": 0}
    a, b = res["steps"][both] * ts_s, ref["steps"][both] * ts_s
    return {"lap_time_vs_ref": float(np.sum(a) / np.sum(b)),
            "lap_time_vs_ref_mean": float(np.mean(a / b)), "both_finished": int(both.sum())}


def evaluate(policy, episodes=1000, seed=10_000, stochastic=True, action_repeat=1, sim=None,
             task=PAPER, observation="gate"):
    """Run and summarise; see :func:`run_episodes` and :func:`summarize`."""
    return summarize(run_episodes(policy, episodes, seed, stochastic, action_repeat, sim, 0,
                                  task, observation))


def run_controller(controller, episodes, task, seed, stochastic=True, sim=None, record_every=0):
    """:func:`run_episodes` for a :class:`gate_policy.controllers.Controller` at its action
    repeat and observation layout (8-input actors and PD fly courses gate by gate)."""
    return run_episodes(controller.act_batch, episodes, seed, stochastic,
                        controller.action_repeat, sim, record_every, task,
                        getattr(controller, "layout", "gate"))


def evaluate_controller(controller, episodes: int, seed: int, stochastic: bool = True,
                        sim: Optional[Dict] = None, task=PAPER) -> Dict[str, float]:
    """:func:`summarize` of :func:`run_controller` (by default on the single gate)."""
    return summarize(run_controller(controller, episodes, task, seed, stochastic, sim))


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
