"""The course evaluation table, ``python -m benchmarks --course [--course-policy PATH ...]
[--course-train]`` (issue 20 item 6; docs/course.md "Evaluation").

Rows (:func:`conditions`): random 5- and 10-gate courses of the wide generator and of issue 11's
(``random:N:v1``), each shipped course, each held-out course, and random 5-gate courses with the
gates off their survey (surveyed poses only, and revealed within 1.5 m) and on the second plant.
Columns: each actor given (default: the latest run folder trained on a course) and the PD
chained gate by gate. Each cell: completion, the failure outcomes' shares, mean lap time over
the lower bound, mean gates passed, over the same stochastic episodes (seeds from
:data:`SEED`). ``--course-train`` first trains the ``course`` preset (local backend) to 95 %
completion and adds its actor.
"""
from __future__ import annotations

import glob
import os
import sys
import tempfile
import time

#: Seeds of the table's episodes (disjoint from the trainer's evaluation, selection and report
#: seeds).
SEED = 3_000_003
#: ``--course-train``'s goal: completion (%) over 1000 evaluation courses.
COMPLETION_GOAL_PCT = 95.0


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


#: Gates off their survey in the table's rows (issue 20: lsy_drone_racing's harder levels).
OFF_SURVEY = {"gate_offsets": True, "gate_offset_m": 0.15, "gate_offset_yaw_rad": 0.2}


def conditions():
    """The table's rows: ``(label, course argument, gate_sim overrides)``: random 5- and 10-gate
    courses of the wide generator and of issue 11's (``v1``), each shipped course, each
    held-out course, and random 5-gate courses (wide, and v1: what today's ``course`` preset
    trains on) with the gates off their survey (surveyed poses only / revealed within 1.5 m) and
    on the second plant, and random 5-gate courses on the randomised mix of both plants (the
    ``course_plants`` preset's)."""
    from gate_sim.core.course_file import held_out_courses, named_courses
    from gate_sim.core.plant import NAMED_PLANTS

    rows = [("random 5-gate (wide)", "random:5", {}), ("random 10-gate (wide)", "random:10", {}),
            ("random 5-gate (v1)", "random:5:v1", {}),
            ("random 10-gate (v1)", "random:10:v1", {})]
    rows += [("shipped %s" % n, n, {}) for n in sorted(named_courses(held_out=False))]
    rows += [("held-out %s" % n, n, {}) for n in sorted(held_out_courses())]
    for gen, arg in (("wide", "random:5"), ("v1", "random:5:v1")):
        rows += [("random 5-gate (%s), gates off survey, surveyed only" % gen, arg,
                  dict(OFF_SURVEY, gate_reveal_m=0.0)),
                 ("random 5-gate (%s), gates off survey, revealed within 1.5 m" % gen, arg,
                  dict(OFF_SURVEY, gate_reveal_m=1.5)),
                 ("random 5-gate (%s), second plant" % gen, arg,
                  dict(NAMED_PLANTS["second_order"]))]
    rows.append(("random 5-gate (wide), both plants randomised (mix)", "random:5",
                 dict(NAMED_PLANTS["mix"])))
    return rows


def cell(res):
    """The four figures of one controller on one row, from :func:`gate_td3.rollouts.run_episodes`:
    completion %, outcome shares (%), mean lap time over the lower bound, mean gates passed."""
    import numpy as np

    from gate_td3.rollouts import summarize

    s = summarize(res)
    names = res["task"].rules.outcome_names
    shares = {names[c]: 100.0 * float(np.mean(res["outcome"] == c))
              for c in range(1, len(names)) if names[c] != "finished"}
    return {"completion_pct": s["completion_pct"], "outcomes_pct": shares,
            "lap_over_bound": s["lap_time_over_bound_mean"],
            "gates_passed": s["gates_passed_mean"], "episodes": s["episodes"],
            "crash_sites_pct": crash_sites(res)}


#: where a gate crash happened, by the gate hit relative to the target then (:func:`crash_sites`)
CRASH_SITES = ("target", "passed", "next", "unseen")


def crash_sites(res):
    """% of episodes ending in a gate crash, by the gate whose frame the drone hit: the target,
    the gate just passed, the next one (the three the 16-input observation holds) or another
    ("unseen": two or more ahead, or an earlier one). The gate is the one whose box, grown by
    the drone's half box, holds the final position (the nearest such), from ``run_episodes``'
    ``final_state``, ``gates_passed`` (= the target index) and ``courses``."""
    import numpy as np

    from gate_sim.core.course_rules import _drone_touches_gate
    from gate_sim.core.reward import GATE_CRASH

    out = dict.fromkeys(CRASH_SITES, 0)
    rows = np.flatnonzero(res["outcome"] == GATE_CRASH)
    for i in rows:
        course, p, target = res["courses"][i], res["final_state"][i], int(res["gates_passed"][i])
        best = None
        for j, g in enumerate(course.gates):
            if _drone_touches_gate(p, g):
                d = float(np.hypot(p[0] - g.x, p[1] - g.y))
                if best is None or d < best[0]:
                    best = (d, j)
        j = None if best is None else best[1]
        site = ("target" if j == target else "passed" if j == target - 1 else
                "next" if j == target + 1 else "unseen")
        out[site] += 1
    n = max(len(res["outcome"]), 1)
    return {k: 100.0 * v / n for k, v in out.items()}


class CourseTable:
    """The course evaluation table (issue 20 item 6): every :func:`conditions` row flown by each
    given actor and by the PD chained gate by gate, ``episodes`` stochastic episodes each on the
    seeds from :data:`SEED` (disjoint from training's), the same seeds for every controller (so
    the same courses)."""

    def __init__(self, policies=(), episodes=1000, train=False, max_minutes=20.0, verbose=True):
        self.policies, self.episodes, self.train = list(policies or []), int(episodes), train
        self.max_minutes, self.verbose = max_minutes, verbose
        self.trained = None

    def _log(self, msg):
        if self.verbose:
            print("  " + msg, file=sys.stderr, flush=True)

    def controllers(self):
        """``[(label, Controller)]``: the actors (``--course-policy``; with ``--course-train``
        the one it trains; none given: the latest course run's), then the racer (the ``course``
        preset's demonstrator) and the chained PD."""
        from gate_td3.torch_policy import load_controller

        paths = list(self.policies)
        if self.train:
            run_dir = os.path.join(tempfile.gettempdir(), "course_bench_%d" % os.getpid())
            self.trained = train_course(run_dir, self.max_minutes, verbose=self.verbose)
            paths.append(os.path.join(run_dir, "actor.tflite"))
        if not paths:
            latest = latest_course_run()
            if latest is not None:
                paths.append(latest)
        for path in paths:
            if not os.path.isfile(path):
                raise FileNotFoundError("course actor %s: no such file" % path)
        out = [(path, load_controller(path)) for path in paths]
        return out + [("racer", load_controller("racer")),
                      ("pd (chained)", load_controller("pd", label="pd (chained)"))]

    def measure(self):
        """``(controller labels, [(row label, [cell per controller])])``."""
        from gate_sim.core.course_source import parse_course_arg
        from gate_td3.rollouts import run_controller

        ctrls = self.controllers()
        rows = []
        for label, arg, sim in conditions():
            src = parse_course_arg(arg)
            t0 = time.monotonic()
            cells = [cell(run_controller(c, self.episodes, src, SEED, stochastic=True,
                                         sim=sim or None)) for _, c in ctrls]
            rows.append((label, cells))
            self._log("%-55s %s (%.0f s)" % (label, "  ".join(
                "%5.1f%%" % c["completion_pct"] for c in cells), time.monotonic() - t0))
        return [name for name, _ in ctrls], rows


def _fmt_cell(c):
    nan = c["lap_over_bound"] != c["lap_over_bound"]
    def share(k, v):
        sites = c.get("crash_sites_pct") if k == "gate_crash" else None
        where = ", ".join("%s %.1f" % kv for kv in sites.items() if kv[1] > 0) if sites else ""
        return "%s %.1f%s" % (k.replace("_", " "), v, " (%s)" % where if where else "")

    outs = ", ".join(share(k, v) for k, v in c["outcomes_pct"].items() if v > 0)
    return "**%.1f %%**; %s; %s; %.2f gates" % (
        c["completion_pct"], outs or "no failures", "lap -" if nan else
        "lap x%.2f bound" % c["lap_over_bound"], c["gates_passed"])


def format_table(names, rows, episodes):
    """Markdown: a row per condition, a column per controller; each cell completion %, the
    failure outcomes (% of episodes; gate crashes by the gate hit, :func:`crash_sites`), mean lap
    time over the lower bound, mean gates passed."""
    lines = ["| course (%d stochastic episodes each, seeds from %d) | %s |"
             % (episodes, SEED, " | ".join(names)),
             "|---|%s" % ("---|" * len(names))]
    for label, cells in rows:
        lines.append("| %s | %s |" % (label, " | ".join(_fmt_cell(c) for c in cells)))
    return "\n".join(lines)


def main(policies=(), episodes=1000, train=False, max_minutes=20.0):
    """``python -m benchmarks --course``: measure and print the table (and the training row)."""
    from gate_policy.controllers import ControllerError, PolicyLoadError

    t = CourseTable(policies, episodes, train, max_minutes)
    try:
        names, rows = t.measure()
    except (OSError, ValueError, ControllerError, PolicyLoadError) as e:  # a bad actor: exit 2
        print("python -m benchmarks --course: error: %s" % e, file=sys.stderr)
        return 2
    print(format_table(names, rows, episodes))
    if t.trained is not None:
        secs, steps, last = t.trained
        print("\ntrained preset course to %s in %s (%d steps, last evaluation %.1f %% completion)"
              % (COMPLETION_GOAL_PCT, "not reached" if secs is None else "%.0f s" % secs, steps,
                 last.get("eval_completion_pct", float("nan"))))
    return 0
