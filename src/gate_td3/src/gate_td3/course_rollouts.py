"""Fly a batched policy on race courses (:class:`gate_sim.course_vec_env.VecGateCourse`) and
summarise the episodes: completion, outcome shares, gates passed, lap times and the lap time over
the course's lower bound (docs/course.md "Evaluation", docs/evaluation.md).

Drone ``i`` of a run is seeded ``seed + i``; its course is drawn first from that generator, so
two policies flown with the same seed meet the same courses and the same noise (the PD baseline
side by side). Returns are the course reward (:func:`gate_sim.course.step_reward`), unscaled.
"""
from __future__ import annotations

from typing import Callable, Dict, Optional

import numpy as np

from gate_sim import spec
from gate_sim.config import SimConfig
from gate_sim.course import COURSE_OUTCOMES, FINISHED, parse_course_arg
from gate_sim.course_vec_env import VecGateCourse

from .rollouts import fly_until_done


def run_course_episodes(policy: Callable[[np.ndarray], np.ndarray], episodes: int, course,
                        seed: int = 0, observation: str = "gate+next", stochastic: bool = True,
                        action_repeat: int = 1, sim: Optional[Dict] = None,
                        record_every: int = 0) -> Dict:
    """Fly ``episodes`` course episodes at once (one drone each, drone ``i`` seeded ``seed + i``).

    :param policy: maps observations (N, D) float32 of layout ``observation`` to normalised
        actions (N, 4).
    :param course: a course name, a YAML path, ``"random:N"``, a Course or a CourseSource
        (raises :class:`gate_sim.course.CourseError` when bad).
    :param record_every: if > 0, keep the world state every this many decisions.
    :return: per-episode arrays ``outcome`` (codes), ``ret``, ``steps`` (periods),
        ``gates_passed``, ``final_state`` (world), ``n_gates``, ``lower_bound_s``; ``courses`` (list
        of Course) and, if
        recorded, ``traj`` (T, N, 8) world states with NaN after each episode's end.
    """
    cfg = SimConfig.from_dict(sim or {}, base=SimConfig(stochastic=bool(stochastic)))
    n = int(episodes)
    env = VecGateCourse(n, course=parse_course_arg(course), observation=observation, config=cfg,
                        autoreset=False)
    obs, _ = env.reset(seed=seed)
    out = fly_until_done(env, obs, policy, action_repeat, record_every, lambda: env.world_state,
                         info_keys=("gates_passed",))
    courses = env.courses
    out["n_gates"] = np.array([c.n_gates for c in courses], dtype=np.int64)
    out["lower_bound_s"] = np.array([c.lower_bound_s() for c in courses])
    out["courses"] = courses
    return out


def summarize_course(res: Dict, ts_s: float = spec.TS_S) -> Dict[str, float]:
    """Table row of a course run.

    ``completion_pct`` (finished %), the outcome shares ``<outcome>_pct``, ``gates_passed_mean``,
    ``gate_completion_pct`` (gates passed over gates, %), ``lap_time_mean_s`` /
    ``lap_time_p95_s`` (finished episodes), ``lap_time_over_bound_mean`` (lap time over the
    course's lower bound, mean over finished episodes), ``return_mean``, ``episodes``. For the
    trainer's model selection also ``success_pct`` (= completion) and ``time_to_gate_mean_s``
    (= mean lap time).
    """
    outcome, n = res["outcome"], len(res["outcome"])
    row = {}
    for code, name in enumerate(COURSE_OUTCOMES):
        if name != "none":
            row[name + "_pct"] = 100.0 * float(np.mean(outcome == code))
    ok = outcome == FINISHED
    nan = float("nan")
    lap = res["steps"][ok] * ts_s
    row["completion_pct"] = row["finished_pct"]
    row["gates_passed_mean"] = float(np.mean(res["gates_passed"]))
    row["gate_completion_pct"] = 100.0 * float(np.sum(res["gates_passed"])
                                               / max(np.sum(res["n_gates"]), 1))
    row["lap_time_mean_s"] = float(np.mean(lap)) if ok.any() else nan
    row["lap_time_p95_s"] = float(np.percentile(lap, 95)) if ok.any() else nan
    row["lap_time_over_bound_mean"] = float(np.mean(lap / res["lower_bound_s"][ok])) \
        if ok.any() else nan
    row["return_mean"] = float(np.mean(res["ret"]))
    row["episodes"] = n
    row["success_pct"] = row["completion_pct"]
    row["time_to_gate_mean_s"] = row["lap_time_mean_s"]
    return row


def lap_time_vs(res: Dict, ref: Dict, ts_s: float = spec.TS_S) -> Dict[str, float]:
    """Lap times of ``res`` against ``ref`` (the same seeds, so the same courses) on the episodes
    both finished: ``lap_time_vs_ref`` = sum of ``res`` lap times / sum of ``ref``'s (NaN when
    none), ``lap_time_vs_ref_mean`` = mean of the per-course ratios, ``both_finished``."""
    both = (res["outcome"] == FINISHED) & (ref["outcome"] == FINISHED)
    nan = float("nan")
    if not both.any():
        return {"lap_time_vs_ref": nan, "lap_time_vs_ref_mean": nan, "both_finished": 0}
    a, b = res["steps"][both] * ts_s, ref["steps"][both] * ts_s
    return {"lap_time_vs_ref": float(np.sum(a) / np.sum(b)),
            "lap_time_vs_ref_mean": float(np.mean(a / b)), "both_finished": int(both.sum())}


def evaluate_course(policy, episodes, course, seed=10_000, observation="gate+next",
                    stochastic=True, action_repeat=1, sim=None):
    """Run and summarise; see :func:`run_course_episodes` and :func:`summarize_course`."""
    return summarize_course(run_course_episodes(policy, episodes, course, seed, observation,
                                                stochastic, action_repeat, sim))


def run_controller(controller, episodes, course, seed, stochastic=True, sim=None,
                   record_every=0):
    """:func:`run_course_episodes` for a :class:`gate_policy.controllers.Controller`: the env
    gives the controller's observation layout (8-input actors and PD fly gate by gate)."""
    return run_course_episodes(controller.act_batch, episodes, course, seed,
                               getattr(controller, "layout", "gate"), stochastic,
                               controller.action_repeat, sim, record_every)
