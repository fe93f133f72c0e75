"""Race-course goal rows (issue 11), behind ``python -m benchmarks --course [--course-train]``.

A course actor (``--course-policy PATH``, default the latest run folder trained on a course)
flown on 1000 random 5-gate courses (stochastic model; ``random:5:v1``, issue 11's generator
ranges: what the ``course`` preset trains on, and what these rows measured before issue 20), on
each shipped course but the held-out ones and on the
paper's single gate (``gate_sim/GateFlight-v0`` and its start region), each next to the PD
baseline chained gate by gate (the same seeds, so the same courses). ``--course-train`` first
trains the ``course`` preset (local backend) until 95 % completion over 1000 random 5-gate
courses and reports the wall time; its exported actor is then the one measured
(docs/benchmarks.md, docs/course.md "Evaluation").
"""
from __future__ import annotations

import glob
import os
import sys
import tempfile
import time

from . import table

#: Seeds of the goal measurements (disjoint from the trainer's selection and report seeds).
SEED = 3_000_003
#: The random courses of the goal rows (the ``course`` preset's: issue 11's ranges).
RANDOM = "random:5:v1"
#: Completion / success goals of issue 11 (%), and the lap-time goal against the chained PD.
COMPLETION_GOAL_PCT = 95.0
SINGLE_GATE_GOAL_PCT = 99.0
LAP_TIME_VS_PD_GOAL = 0.8


def latest_course_run(root=None):
    """The newest run folder under ``root`` (default the trainer's) whose config.yaml trains on
    a course and that holds an exported ``actor.tflite``; None when there is none."""
    import yaml

    from gate_td3.run_folder import DEFAULT_ROOT

    best = None
    for cfg_path in glob.glob(os.path.join(root or DEFAULT_ROOT, "*", "config.yaml")):
        folder = os.path.dirname(cfg_path)
        if os.path.islink(folder) or not os.path.isfile(os.path.join(folder, "actor.tflite")):
            continue
        try:
            with open(cfg_path) as f:
                doc = yaml.safe_load(f) or {}
        except (OSError, yaml.YAMLError):
            continue
        if not (doc.get("train") or {}).get("course"):
            continue
        t = os.path.getmtime(os.path.join(folder, "actor.tflite"))
        if best is None or t > best[0]:
            best = (t, folder)
    return None if best is None else os.path.join(best[1], "actor.tflite")


def train_course(run_dir, max_minutes=20.0, seed=0, verbose=True):
    """Train the ``course`` preset in ``run_dir`` until 95 % completion over 1000 evaluation
    courses (or ``max_minutes``). :return: (wall s to the goal or None, steps, last row)."""
    from gate_td3.backends import make_backend
    from gate_td3.config import make_config
    from gate_td3.logs import RunLogger
    from gate_td3.run_folder import prepare_run_dir, write_config
    from gate_td3.trainer import Trainer

    cfg = make_config("course", overrides=dict(
        seed=seed, eval_episodes=1000, target_success=COMPLETION_GOAL_PCT / 100.0,
        stop_at_success=COMPLETION_GOAL_PCT / 100.0))
    run_dir = prepare_run_dir(run_dir)
    write_config(run_dir, cfg, "local")
    env = make_backend("local", cfg)
    logger = RunLogger(run_dir, cfg, "local", quiet=not verbose)
    tr = Trainer(cfg, env, callbacks=[logger])
    deadline = time.monotonic() + 60.0 * max_minutes
    try:
        tr.train(stop=lambda: time.monotonic() > deadline)
    finally:
        logger.close()
    return tr.first_solved_s, tr.steps, (tr.history[-1] if tr.history else {})


class CourseGoals:
    """Measures the goal rows once (the rows share the runs) and hands them out."""

    def __init__(self, policy=None, episodes=1000, train=False, max_minutes=20.0,
                 verbose=True):
        self.policy, self.episodes, self.train = policy, int(episodes), train
        self.max_minutes, self.verbose = max_minutes, verbose
        self.results = None

    def _log(self, msg):
        if self.verbose:
            print("  " + msg, file=sys.stderr, flush=True)

    def measure(self):
        if self.results is not None:
            return self.results
        from gate_sim.core.course_file import named_courses
        from gate_sim.core.course_source import parse_course_arg
        from gate_td3.rollouts import evaluate_controller, lap_time_vs, run_controller, summarize
        from gate_td3.torch_policy import load_controller

        res = {"train": None}
        policy = self.policy
        if self.train:
            run_dir = os.path.join(tempfile.gettempdir(), "course_bench_%d" % os.getpid())
            t, steps, last = train_course(run_dir, self.max_minutes, verbose=self.verbose)
            res["train"] = (t, steps, last, run_dir)
            policy = os.path.join(run_dir, "actor.tflite")
        if policy is None:
            policy = latest_course_run()
        if policy is None or not os.path.isfile(policy):
            raise table.SkipRow("no course actor (train one: rosrun gate_td3 train --preset "
                                "course, or pass --course-policy PATH)")
        actor = load_controller(policy)
        pd = load_controller("pd", label="pd (chained)")
        res["policy"] = policy
        courses = [(RANDOM, self.episodes)] + [
            (n, self.episodes) for n in sorted(named_courses(held_out=False))]
        for name, n in courses:
            src = parse_course_arg(name)
            t0 = time.monotonic()
            a = run_controller(actor, n, src, SEED, stochastic=True)
            b = run_controller(pd, n, src, SEED, stochastic=True)
            ra, rb = summarize(a), summarize(b)
            ra.update(lap_time_vs(a, b))
            res[name] = (ra, rb)
            self._log("course %-9s actor completion %5.1f%%  lap %.2f s (x%.2f bound, x%.3f PD "
                      "on %d both finish)  | PD %5.1f%%  lap %.2f s  (%.0f s)"
                      % (name, ra["completion_pct"], ra["lap_time_mean_s"],
                         ra["lap_time_over_bound_mean"], ra["lap_time_vs_ref"],
                         ra["both_finished"], rb["completion_pct"], rb["lap_time_mean_s"],
                         time.monotonic() - t0))
        sa = evaluate_controller(actor, self.episodes, SEED, True)
        sb = evaluate_controller(pd, self.episodes, SEED, True)
        res["single gate"] = (sa, sb)
        self._log("single gate (GateFlight-v0) actor success %.1f%% time %.2f s | PD %.1f%% "
                  "%.2f s" % (sa["success_pct"], sa["time_to_gate_mean_s"], sb["success_pct"],
                              sb["time_to_gate_mean_s"]))
        self.results = res
        return res


def _course_row(goals, name):
    def row(seconds):
        r = goals.measure()
        ra, rb = r[name]
        note = ("goal >= %g %%; lap %.2f s (x%.2f lower bound), x%.3f PD's lap on %d courses "
                "both finish; PD chained %.1f %%, lap %.2f s"
                % (COMPLETION_GOAL_PCT, ra["lap_time_mean_s"], ra["lap_time_over_bound_mean"],
                   ra["lap_time_vs_ref"], ra["both_finished"], rb["completion_pct"],
                   rb["lap_time_mean_s"]))
        if name == RANDOM:
            note += "; actor %s" % r["policy"]
        return "course %s completion (%d episodes)" % (name, ra["episodes"]), \
            ra["completion_pct"], "%", note

    return row


def _lap_row(goals):
    def row(seconds):
        ra, _ = goals.measure()[RANDOM]
        return "course %s lap time / PD chained" % RANDOM, ra["lap_time_vs_ref"], "ratio", \
            "goal <= %g; on the %d of %d courses both finish; mean per-course ratio %.3f" % (
                LAP_TIME_VS_PD_GOAL, ra["both_finished"], ra["episodes"],
                ra["lap_time_vs_ref_mean"])

    return row


def _bound_row(goals):
    def row(seconds):
        ra, _ = goals.measure()[RANDOM]
        return "course %s lap time / lower bound" % RANDOM, ra["lap_time_over_bound_mean"], \
            "ratio", "mean over finished courses (bound: per segment max |delta| / v_max)"

    return row


def _single_row(goals):
    def row(seconds):
        sa, sb = goals.measure()["single gate"]
        return "course actor on the single gate (GateFlight-v0)", sa["success_pct"], "%", \
            "goal >= %g %%; time to gate %.2f s; PD %.1f %%, %.2f s; %d episodes" % (
                SINGLE_GATE_GOAL_PCT, sa["time_to_gate_mean_s"], sb["success_pct"],
                sb["time_to_gate_mean_s"], sa["episodes"])

    return row


def _train_row(goals):
    def row(seconds):
        r = goals.measure()
        t, steps, last, run_dir = r["train"]
        note = "preset course, %d steps, completion %.1f %%, run %s" % (
            steps, last.get("eval_completion_pct", float("nan")), run_dir)
        if t is None:
            return "time to 95% course completion (local)", float("nan"), "s", \
                "not reached in %.0f min; %s" % (goals.max_minutes, note)
        return "time to 95% course completion (local)", t, "s", note

    return row


def register_rows(policy=None, episodes=1000, train=False, max_minutes=20.0):
    """The goal rows (group ``course``); they share one :class:`CourseGoals` measurement."""
    from gate_sim.core.course_file import named_courses

    goals = CourseGoals(policy, episodes, train, max_minutes)
    if train:
        table.register(table.guarded(_train_row(goals)), name="course train", group="course")
    for name in [RANDOM] + sorted(named_courses(held_out=False)):
        table.register(table.guarded(_course_row(goals, name)), name="course %s" % name,
                       group="course")
    table.register(table.guarded(_lap_row(goals)), name="course lap vs pd", group="course")
    table.register(table.guarded(_bound_row(goals)), name="course lap vs bound", group="course")
    table.register(table.guarded(_single_row(goals)), name="course single gate", group="course")
    return goals
