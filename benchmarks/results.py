"""``make results [QUICK=1]`` / ``python -m benchmarks --results [--quick]``: every measured claim
of the README in one run, written to ``docs/results.md`` (issue 24; README figures quote it).

Each step is a command of this repository run as a subprocess (:data:`STEPS`); its output is
shown as it comes and kept. ``docs/results.md`` opens with the commit, the date, the CPU model
and flags, the core count and the load average, then gives each command, its wall time, its
output and the figures read from it. A step that fails is reported with its exit status and the
others still run; the exit status is then 1. ``--quick`` runs every step at a small size (fewer
seeds, shorter runs, fewer episodes; 5 minutes on 2 cores) and writes ``docs/results_quick.md``
(not committed: .gitignore) unless ``--out`` says otherwise.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The course actor of the course table: issue 21's (the ``course`` preset, seed 0, 20 min;
#: docs/course.md "Measured"), shipped with the workspace so the table can be rerun anywhere.
COURSE_ACTOR = os.path.join(REPO, "src", "gate_policy", "actors", "course_issue21",
                            "actor.tflite")
#: CPU flags worth naming beside a timing (the update's speed depends on them).
CPU_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")


def machine():
    """``{"cpu", "flags", "cores", "load"}`` of this machine (``/proc/cpuinfo``)."""
    model, flags = platform.processor() or "?", set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name":
                    model = value.strip()
                elif key.strip() == "flags":
                    flags = set(value.split())
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"cpu": model, "flags": [f for f in CPU_FLAGS if f in flags],
            "cores": os.cpu_count(), "load": load}


def commit():
    """The checked-out commit, ``+ changes`` when the tree has uncommitted ones."""
    def git(*args):
        return subprocess.run(["git", "-C", REPO] + list(args), capture_output=True,
                              text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + (" + changes" if git("status", "--porcelain", "--untracked-files=no") else "")


def run_step(argv, log):
    """Run ``argv`` (output to the console as it comes); ``(exit status, output, seconds)``."""
    print("\n+ %s" % " ".join(shlex.quote(a) for a in argv), file=log, flush=True)
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, bufsize=1)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        log.write(line)
        log.flush()
    return proc.wait(), "".join(lines), time.monotonic() - t0


def table_lines(text):
    """The markdown table lines of ``text`` (a benchmark's printed table)."""
    return [ln for ln in text.splitlines() if ln.startswith("|")]


def read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


#: Issue 23's goal for ``scratch``: 95 % within this many seconds, and >= 99 % from then on.
SCRATCH_GOAL_S = 90.0


def _full_evals(run_dir):
    """``[(wall s, success %)]`` of the run's full evaluations (progress.csv), in order."""
    import csv

    path = os.path.join(run_dir, "progress.csv")
    if not os.path.exists(path):
        return []
    with open(path) as f:
        rows = list(csv.DictReader(f))
    full = max((int(float(r["eval_episodes"])) for r in rows), default=0)
    return [(float(r["wall_s"]), float(r["eval_success_pct"])) for r in rows
            if int(float(r["eval_episodes"])) >= full]


def _after_first(evals, target_pct=95.0):
    """Success % of the full evaluations after the first one at or above ``target_pct``."""
    i = next((k for k, (_, pct) in enumerate(evals) if pct >= target_pct), None)
    return [] if i is None else [pct for _, pct in evals[i + 1:]]


def _from(evals, wall_s):
    """Success % of the full evaluations after ``wall_s`` wall seconds."""
    return [pct for t, pct in evals if t > wall_s]


def _train_figures(run_dir):
    """The figures of a training run folder's summary.json (and progress.csv)."""
    s = read_json(os.path.join(run_dir, "summary.json")) or {}
    rep = s.get("exported_report") or {}
    first = s.get("first_reached_target_s")
    out = ["first reached 95 %%: %s; best evaluation %.1f %%; %d steps in %.0f s"
           % ("not reached" if first is None else "after %.0f s" % first,
              s.get("best_eval_success_pct", float("nan")), s.get("steps", 0),
              s.get("wall_s", float("nan")))]
    if first is not None:
        evals = _full_evals(run_dir)
        after, late = _after_first(evals), _from(evals, SCRATCH_GOAL_S)
        out.append("lowest full evaluation after it: %s of %d; from %.0f s on: %s of %d"
                   % ("%.1f %%" % min(after) if after else "-", len(after), SCRATCH_GOAL_S,
                      "%.1f %%" % min(late) if late else "-", len(late)))
    out.append("exported actor on %s fresh episodes: %.1f %% success, %.2f s to the gate"
               % (rep.get("episodes", "?"), rep.get("success_pct", float("nan")),
                  rep.get("time_to_gate_mean_s", float("nan"))))
    return out


def _scratch_summary(run_dirs):
    """Issue 23's goal over the ``scratch`` seeds' run folders: how many reached 95 % within
    :data:`SCRATCH_GOAL_S` and how many then stayed >= 99 % (every full evaluation from
    :data:`SCRATCH_GOAL_S` on)."""
    reached = held = 0
    for d in run_dirs:
        first = (read_json(os.path.join(d, "summary.json")) or {}).get("first_reached_target_s")
        if first is not None and first <= SCRATCH_GOAL_S:
            reached += 1
            late = _from(_full_evals(d), SCRATCH_GOAL_S)
            held += bool(late) and min(late) >= 99.0
    return ["**all %d seeds: %d reached 95 %% within %.0f s, %d of them stayed >= 99 %% in "
            "every full evaluation from %.0f s on**"
            % (len(run_dirs), reached, SCRATCH_GOAL_S, held, SCRATCH_GOAL_S)]


def steps(quick, work):
    """``[(title, argv, figures(output) -> [lines], what the README quotes from it)]``."""
    py = sys.executable
    seeds = ["0"] if quick else ["0", "1", "2"]
    scratch_seeds = ["0"] if quick else [str(s) for s in range(10)]  # issue 23: seeds 0-9
    run = os.path.join(work, "default_s0")
    minutes = "1" if quick else "3"
    out = [
        ("Benchmark table (`make bench`)",
         [py, "-m", "benchmarks"] + (["--quick"] if quick else []),
         table_lines, "single env, vectorised env, TD3 update, bridge and node latency rows"),
        ("`default` to 95 %, locally and through ROS (the preset's 32 drones on the per-drone "
         "topics, and with the bridge's batched option), evaluated on 1000 episodes every 3,200 "
         "steps",
         [py, "-m", "benchmarks", "--train", "--train-ros", "--seeds"] + seeds
         + ["--only", "time to policy", "--max-minutes", "3" if quick else "6"],
         table_lines, "time to 95 %, local and through ROS"),
        ("`default`, %s min (seed 0): the exported actor" % minutes,
         [py, "-m", "gate_td3.train", "--preset", "default", "--seed", "0", "--minutes",
          minutes, "--run-dir", run, "--set", "eval_every_s=10"],
         lambda text: _train_figures(run), "the exported actor's success and time to the gate"),
        ("The exported actor against PD on the single gate (1000 fresh stochastic episodes), "
         "with a short robustness sweep",
         [py, "-m", "gate_td3.evaluate", "--policy", "pd", "--policy",
          os.path.join(run, "actor.tflite"), "--episodes", "200" if quick else "1000",
          "--seed", "5000000", "--sweeps", "--sweep-episodes", "50" if quick else "200",
          "--plot-episodes", "0", "--out", os.path.join(work, "eval_single")],
         table_lines, "success and time to the gate against PD; the sweep"),
        ("... and as the one-gate course: time over the lower bound on time",
         [py, "-m", "gate_td3.evaluate", "--policy", os.path.join(run, "actor.tflite"),
          "--course", "single", "--episodes", "200" if quick else "1000", "--seed", "5000000",
          "--plot-episodes", "0", "--out", os.path.join(work, "eval_bound")],
         table_lines, "time to the gate over the lower bound"),
    ]
    dirs = [os.path.join(work, "scratch_s%s" % s) for s in scratch_seeds]
    for s, d in zip(scratch_seeds, dirs):
        last = d == dirs[-1]  # the last seed's figures also count all seeds

        def figures(text, d=d, last=last):
            return _train_figures(d) + (_scratch_summary(dirs) if last else [])

        out.append(("`scratch` (no demonstrations), seed %s, %s min (evaluations every 5 s)"
                    % (s, "1.5" if quick else "2.5"),
                    [py, "-m", "gate_td3.train", "--preset", "scratch", "--seed", s,
                     "--minutes", "1.5" if quick else "2.5", "--run-dir", d, "--set",
                     "eval_every_s=5", "--set", "report_episodes=%d" % (200 if quick else 1000)],
                    figures, "scratch per seed" + (" and over all seeds" if last else "")))
    out.append(("The course table for the shipped actor `course_issue21`",
                [py, "-m", "benchmarks", "--course", "--course-policy", COURSE_ACTOR,
                 "--course-episodes", "50" if quick else "300"],
                table_lines, "course completion on random, shipped and held-out courses"))
    return out


def write(path, quick, info, results, total_s):
    m = info["machine"]
    lines = [
        "# Results%s" % (" (quick run)" if quick else ""),
        "",
        "Written by `%s` (benchmarks/results.py); every figure the README quotes is below, "
        "with the command it came from." % ("make results QUICK=1" if quick else
                                             "make results"),
        "",
        "| | |", "|---|---|",
        "| commit | %s |" % info["commit"],
        "| date | %s |" % info["date"],
        "| CPU | %s |" % m["cpu"],
        "| CPU flags (of %s) | %s |" % (", ".join(CPU_FLAGS), ", ".join(m["flags"]) or "none"),
        "| cores | %s |" % m["cores"],
        "| load average at the start (1, 5, 15 min) | %.2f, %.2f, %.2f |" % tuple(m["load"]),
        "| Python | %s |" % platform.python_version(),
        "| whole run | %.1f min |" % (total_s / 60.0),
        "",
    ]
    for k, (title, argv, rc, text, secs, figures, quoted) in enumerate(results, 1):
        cmd = " ".join(shlex.quote("python" if a == sys.executable else
                                   os.path.relpath(a, REPO) if a.startswith(REPO) else a)
                       for a in argv)
        lines += ["## %d. %s" % (k, title), "",
                  "`%s` — %.0f s, exit status %d. README: %s." % (cmd, secs, rc, quoted), ""]
        if figures:
            lines += figures if figures[0].startswith("|") else ["- %s" % f for f in figures]
            lines.append("")
        tail = text.strip().splitlines()[-12:]
        if rc != 0 or not figures:
            lines += ["Last lines of its output:", "", "```"] + tail + ["```", ""]
    with open(path, "w") as f:
        f.write("\n".join(lines))


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks --results",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="every step at a small size (< 10 min)")
    p.add_argument("--out", default="", help="the markdown file (default docs/results.md, "
                                             "docs/results_quick.md with --quick)")
    p.add_argument("--work", default="", help="folder for the run folders (default: a "
                                              "temporary one)")
    args = p.parse_args(argv)
    out = args.out or os.path.join(REPO, "docs", "results_quick.md" if args.quick
                                   else "results.md")
    info = {"commit": commit(), "machine": machine(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}
    work = args.work or tempfile.mkdtemp(prefix="gate_results_")
    print("results: %s, %s, %s cores, load %.2f; run folders in %s; writing %s"
          % (info["commit"], info["machine"]["cpu"], info["machine"]["cores"],
             info["machine"]["load"][0], work, out), flush=True)
    t0, results, failed = time.monotonic(), [], 0
    for title, cmd, figures_of, quoted in steps(args.quick, work):
        rc, text, secs = run_step(cmd, sys.stdout)
        try:
            figures = figures_of(text) if rc == 0 else []
        except Exception as e:  # a figure that cannot be read is reported, not fatal
            figures = ["(figures not read: %s)" % e]
        failed += rc != 0
        results.append((title, cmd, rc, text, secs, figures, quoted))
        write(out, args.quick, info, results, time.monotonic() - t0)  # kept as it goes
    print("\nresults: %d steps, %d failed, %.1f min; wrote %s"
          % (len(results), failed, (time.monotonic() - t0) / 60.0, out))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
