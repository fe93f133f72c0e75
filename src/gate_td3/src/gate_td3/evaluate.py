"""Policy evaluation and sim-to-real robustness sweeps: ``rosrun gate_td3 evaluate``.

``evaluate --policy actor.tflite|actor.pt|pd [--policy ...] [--sweeps] ...`` (``--help``,
docs/evaluation.md): policies load through :mod:`gate_td3.controllers`, episodes run in
:mod:`gate_td3.rollouts`, :mod:`gate_td3.report` writes the tables and plots.
``evaluate --course FILE|NAME|random:N [--course ...] --policy ...`` flies race courses instead
(the PD baseline chained gate by gate is added side by side; docs/course.md "Evaluation"): the
same loop on other tasks (:class:`gate_td3.rollouts.Task`), reported in their format
(:data:`FORMATS`). ``--plant second_order|mix|FILE`` flies either on the second plant
(:mod:`gate_sim.core.plant`, docs/plant.md). Exit status: 0 done, 2 bad arguments, a bad course,
a bad plant or a policy that cannot be loaded, with the reason on stderr.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time
from typing import List

from gate_sim.core.course_file import CourseError
from gate_sim.core.plant import NAMED_PLANTS, describe, plant_overrides
from gate_sim.core.sim_config import SimConfig

from . import report
from .cli_args import command_line_args, parse_key_values
from .rollouts import (
    PAPER,
    SWEEP_DEFAULTS,
    build_sweeps,
    course_task,
    lap_time_vs,
    run_controller,
    run_sweeps,
    summarize,
)
from .run_folder import writable_dir_problem
from .torch_policy import Controller, ControllerError, PolicyLoadError, load_controller


class EvalError(RuntimeError):
    """Bad arguments or a policy that cannot be loaded; printed without a trace, exit 2."""


#: The output format of each task kind (:attr:`gate_td3.rollouts.Task.kind`): the intro, a
#: policy's log line (``%(label)s`` cut to ``width``, its row's keys), the heading of the printed
#: tables, the table rows and their sections (``by``), the reference policy added beside the
#: others (and the ``lap_time_vs_pd`` keys), whether the summary names the policies' inputs,
#: whether sweeps run, and the trajectories plot of the panels (:func:`_panels`).
FORMATS = {
    "gate": dict(
        intro="%(policies)d policies", width=40,
        line="%(label)-40s (%(kind)s, action repeat %(repeat)d): success %(success_pct).1f%%, "
             "time to gate %(time_to_gate_mean_s).2f s, return %(return_mean).1f",
        title="Evaluation: %d %s episodes per policy", metrics=report.METRICS, by=None,
        reference=None, inputs=False, sweeps=True,
        plot=lambda path, panels: report.plot_trajectories(path, panels[0][2],
                                                           panels[0][1].flight_volume)),
    "course": dict(
        intro="%(policies)d policies on %(tasks)d course source(s)", width=36,
        line="%(task)-10s %(label)-36s (%(kind)s, %(inputs)d inputs, action repeat %(repeat)d): "
             "completion %(completion_pct).1f%%, gates %(gates_passed_mean).2f, lap time "
             "%(lap_time_mean_s).2f s (x%(lap_time_over_bound_mean).2f the lower bound, "
             "x%(lap_time_vs_pd).3f PD's), return %(return_mean).1f",
        title="Course evaluation: %d %s episodes per policy and course",
        metrics=report.COURSE_METRICS, by="course", reference="pd (chained)", inputs=True,
        sweeps=False, plot=report.plot_course_trajectories),
}


def _floats(text):
    try:
        vals = tuple(float(t) for t in str(text).split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError("expected comma-separated numbers, got %r" % text)
    if not vals:
        raise argparse.ArgumentTypeError("expected at least one number")
    return vals


def _csv(vals):
    return ",".join("%g" % v for v in vals)


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="evaluate", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", action="append", nargs="+", required=True, metavar="SPEC",
                   help="actor.tflite, actor.pt or pd (repeatable)")
    p.add_argument("--episodes", type=int, default=1000)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--stochastic", dest="stochastic", action="store_true", default=True,
                   help="the paper's stochastic model (default)")
    g.add_argument("--deterministic", dest="stochastic", action="store_false")
    p.add_argument("--seed", type=int, default=10_000, help="drone i of a run is seeded seed + i")
    p.add_argument("--out", default="", help="output folder (default ./eval_<timestamp>)")
    p.add_argument("--sweeps", action="store_true", help="also run the robustness sweeps")
    p.add_argument("--sweep-episodes", type=int, default=200, help="episodes per sweep point")
    p.add_argument("--sweep-tau", type=_floats, default=None, metavar="K,K,...",
                   help="tau_scale settings (default %s)" % _csv(SWEEP_DEFAULTS["tau_scale"]))
    p.add_argument("--sweep-latency-ms", type=_floats, default=None, metavar="MS,MS,...",
                   help="added latencies, multiples of 20 ms (default %s)"
                   % _csv(SWEEP_DEFAULTS["latency_ms"]))
    p.add_argument("--sweep-noise", type=_floats, default=None, metavar="K,K,...",
                   help="noise_scale settings (default %s)" % _csv(SWEEP_DEFAULTS["noise_scale"]))
    p.add_argument("--pd-gains", default="", metavar="YAML", help="PD gains for the 'pd' policy")
    p.add_argument("--plot-episodes", type=int, default=30,
                   help="episodes per policy in trajectories.png (0 = no plot)")
    p.add_argument("--sim", action="append", default=[], metavar="KEY=VALUE",
                   help="gate_sim SimConfig override for every run, e.g. --sim latency_steps_max=3")
    p.add_argument("--plant", default="", metavar="NAME|FILE",
                   help="the plant every run flies (docs/plant.md): %s (first_order: the "
                        "paper's, the default; second_order: the second plant at moderate "
                        "settings; mix: the course_plants preset's randomised mix) or a YAML "
                        "file of gate_sim plant keys; --sim items go on top"
                   % ", ".join(NAMED_PLANTS))
    p.add_argument("--course", action="append", default=[], metavar="FILE|NAME|random:N",
                   help="fly race courses instead of the single gate (repeatable): a course "
                        "file, a shipped name or random:N (a new random N-gate course per "
                        "episode); the PD baseline chained gate by gate is added")
    p.add_argument("--plot-courses", type=int, default=6,
                   help="random courses: episodes (each its own course) drawn in "
                        "trajectories.png")
    return p.parse_args(argv)


def _sim_overrides(items, stochastic, plant=""):
    """The runs' gate_sim overrides: ``--plant``'s keys, then the ``--sim`` items."""
    out = {}
    if plant:
        try:
            out.update(plant_overrides(plant))
        except ValueError as e:
            raise EvalError("bad --plant: %s" % e)
    try:
        out.update(parse_key_values(items, "--sim"))
    except ValueError as e:
        raise EvalError(str(e))
    try:
        SimConfig.from_dict(out, base=SimConfig(stochastic=stochastic))
    except (TypeError, ValueError) as e:
        raise EvalError("bad --sim: %s" % e)
    return out


def _prepare_out(out):
    if not out:
        out = "eval_" + datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = os.path.abspath(os.path.expanduser(out))
    problem = writable_dir_problem(out)
    if problem:
        raise EvalError("output folder %s is not writable: %s" % (out, problem))
    return out


def _load(spec, pd_gains):
    try:
        return load_controller(spec, pd_gains=pd_gains)
    except (ControllerError, PolicyLoadError) as e:
        raise EvalError(str(e))


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def _log_sweep_point(row, seconds):
    _log("  sweep %-11s %-7s %-40s success %5.1f%%  time to gate %5.2f s  (%.1f s)"
         % (row["sweep"], row["setting"], report.short_label(row["policy"]), row["success_pct"],
            row["time_to_gate_mean_s"], seconds))


def _print(text):
    """Print to stdout; if stdout is a closed pipe (``| head``), go on without it."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def run(args) -> int:
    if args.episodes < 1 or args.sweep_episodes < 1 or args.plot_episodes < 0:
        raise EvalError("--episodes and --sweep-episodes must be >= 1, --plot-episodes >= 0")
    specs = [s for group in args.policy for s in group]
    try:
        sweeps = build_sweeps({k: v for k, v in (("tau_scale", args.sweep_tau),
                                                 ("latency_ms", args.sweep_latency_ms),
                                                 ("noise_scale", args.sweep_noise)) if v})
    except ValueError as e:
        raise EvalError(str(e))
    sim = _sim_overrides(args.sim, args.stochastic, args.plant)
    tasks = []
    for c in args.course:
        try:
            tasks.append(course_task(c))
        except CourseError as e:
            raise EvalError("bad --course %s: %s" % (c, e))
    tasks = tasks or [PAPER]
    fmt = FORMATS[tasks[0].kind]
    if args.sweeps and not fmt["sweeps"]:
        raise EvalError("--sweeps runs on the single gate; leave out --course for it")
    policies: List[Controller] = []
    for s in specs:
        pol = _load(s, args.pd_gains or None)
        base, k = pol.label, 2
        while pol.label in [q.label for q in policies]:  # the same spec twice: keep columns apart
            pol.label = "%s #%d" % (base, k)
            k += 1
        policies.append(pol)
    if tasks[0].kind != "course":
        for pol in policies:
            if getattr(pol, "layout", "gate") == "gate+next+passed":
                raise EvalError("policy %s takes 16 inputs (gate+next+passed): the passed gate is "
                                "a course's, so it flies courses only (give --course)" % pol.label)
    if fmt["reference"] and not any(p.kind == "pd" for p in policies):
        policies.append(_load("pd", args.pd_gains or None))
        policies[-1].label = fmt["reference"]
    out = _prepare_out(args.out)
    try:
        import torch

        torch.set_num_threads(1)  # batches of a few hundred rows: one thread is fastest
    except ImportError:
        pass
    labels = [p.label for p in policies]
    cfg = SimConfig.from_dict(sim, base=SimConfig(stochastic=args.stochastic))
    model = "stochastic" if args.stochastic else "deterministic"
    _log("[evaluate] %s, %d %s episodes each (seeds %d..%d), output %s"
         % (fmt["intro"] % dict(policies=len(policies), tasks=len(tasks)), args.episodes, model,
            args.seed, args.seed + args.episodes - 1, out))
    if cfg.plant_active:
        _log("[evaluate] plant: %s" % describe(cfg))
    # the reference (the first pd) flies first on each task, so each line has its ratio
    ref = next(p for p in policies if p.kind == "pd") if fmt["reference"] else None
    rows_by, sources, panels, timing = {}, [], [], {}
    for task in tasks:
        src = task.source(cfg)
        sources.append(src.label)
        results, rows = {}, {}
        for pol in policies:
            for p in [q for q in (ref, pol) if q is not None and q.label not in results]:
                t0 = time.monotonic()
                results[p.label] = run_controller(p, args.episodes, task, args.seed,
                                                  args.stochastic, sim)
                timing[(src.label, p.label)] = time.monotonic() - t0
            r = rows[pol.label] = summarize(results[pol.label])
            if ref is not None:
                vs = lap_time_vs(results[pol.label], results[ref.label])
                r.update(lap_time_vs_pd=vs["lap_time_vs_ref"],
                         lap_time_vs_pd_mean=vs["lap_time_vs_ref_mean"],
                         both_finished=vs["both_finished"])
            _log("[evaluate] %s  (%.1f s)" % (fmt["line"] % dict(
                r, task=src.label, label=report.short_label(pol.label, fmt["width"]),
                kind=pol.kind, inputs=pol.obs_dim, repeat=pol.action_repeat),
                timing[(src.label, pol.label)]))
        rows_by[src.label] = rows
        if args.plot_episodes:
            panels += _panels(args, task, src, policies, sim)
    md = report.write_results(out, labels, rows_by, fmt["metrics"], fmt["by"])
    _print("## %s, seed %d\n\n%s" % (fmt["title"] % (args.episodes, model), args.seed, md))
    if panels:
        fmt["plot"](os.path.join(out, "trajectories.png"), panels)

    sweep_rows = []
    if args.sweeps:
        _log("[evaluate] sweeps: %d episodes per point" % args.sweep_episodes)
        sweep_rows = run_sweeps(policies, args.sweep_episodes, args.seed, sim,
                                on_point=_log_sweep_point, sweeps=sweeps)
        smd = report.write_sweeps(out, labels, sweep_rows, sweeps)
        report.plot_sweeps(os.path.join(out, "sweeps.png"), labels, sweep_rows, sweeps)
        _print("\n## Robustness sweeps: %d stochastic episodes per point\n\n%s"
               % (args.sweep_episodes, smd))

    summary = {"args": {k: v for k, v in vars(args).items()}, "sim": cfg.to_dict()}
    if fmt["by"]:
        summary["courses"] = sources
    summary["policies"] = [dict(
        label=p.label, kind=p.kind, action_repeat=p.action_repeat,
        **(dict(inputs=p.obs_dim, layout=p.layout) if fmt["inputs"] else {}),
        eval_seconds=round(sum(v for k, v in timing.items() if k[1] == p.label), 2), **p.info)
        for p in policies]
    summary["results"] = rows_by if fmt["by"] else rows_by[sources[0]]
    if fmt["sweeps"]:
        summary["sweeps"] = sweep_rows
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2, default=float)
    _print("\noutputs: %s" % out)
    return 0


def _panels(args, task, src, policies, sim):
    """Plot panels ``(title, course, [(policy label, traj, outcomes), ...])`` of one task: a
    fixed course is one panel with ``--plot-episodes`` episodes per policy; random courses give
    ``--plot-courses`` panels, one episode (its own course) each, every policy on it."""
    fixed = src.fixed is not None
    n = min(args.plot_episodes if fixed else args.plot_courses, args.episodes)
    if n < 1:
        return []
    flights = [(p.label, run_controller(p, n, task, args.seed, args.stochastic, sim,
                                        record_every=1)) for p in policies]
    if fixed:
        return [("%s (%d episodes)" % (src.label, n), src.fixed,
                 [(lab, r["traj"], r["outcome"]) for lab, r in flights])]
    return [("%s, seed %d" % (src.label, args.seed + i), flights[0][1]["courses"][i],
             [(lab, r["traj"][:, i:i + 1], r["outcome"][i:i + 1]) for lab, r in flights])
            for i in range(n)]


def main(argv=None):
    if argv is None:
        argv = command_line_args()
    try:
        args = parse_args(argv)
    except SystemExit as e:  # argparse: usage errors exit 2, --help exits 0
        return int(e.code) if isinstance(e.code, int) else 2
    try:
        return run(args)
    except EvalError as e:
        print("evaluate: error: %s" % e, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
