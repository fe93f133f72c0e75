"""The paper run (issue 12 item 4): the ``paper`` preset trained toward ``--steps`` (evaluated every
25k steps on 200 episodes), its milestones next to the paper's, and the figure
``docs/paper_curve.png``.

``python -m benchmarks.paper [--run-dir DIR] [--steps N] [--resume] [--plot-only] [--seed S]
[--set KEY=VALUE ...] [--figure PNG]`` (also ``python -m benchmarks --paper ...``); see
docs/benchmarks.md, "Paper run". The table and the figure are read from the run folder's
``progress.csv`` only, so a run started with ``rosrun gate_td3 train --preset paper`` works too.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from typing import Dict, List, Optional

#: The paper's milestones (Thomas, Schroeder and Black, "Implementing TD3 to train a Neural Network
#: to fly a Quadcopter through an FPV Gate", AIAA conference paper; README, "The paper"),
#: section "Training Results", quoted:
#: "training typically took a minimum of ~500e3 steps to reach a point of learning a policy that
#: would successfully fly through the gate"
PAPER_FIRST_SUCCESS_STEPS = 500_000
#: "it takes at least 1.5e6 simulation steps to learn a policy that was excellent at reaching the
#: gate while facing towards the gate along the way"
PAPER_EXCELLENT_STEPS = 1_500_000
#: figure caption: "Learning across 2.5e6 time steps. This amounts to about 15000 'games' played.
#: A perfect score would be slightly higher than 400."
PAPER_TOTAL_STEPS = 2_500_000
PAPER_EPISODES = 15_000
PAPER_PERFECT_RETURN = 400.0

#: Default run folder (under the trainer's default root, so it also becomes ``latest``).
DEFAULT_RUN_DIR = os.path.join(os.path.expanduser("~"), ".ros", "gate_td3", "paper_run")
DEFAULT_FIGURE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                              "docs", "paper_curve.png")
DEFAULT_STEPS = 600_000
#: Success rate (percent) the table reports "steps to" for, besides the first success (> 0 %).
TARGET_PCT = 95.0


class PaperRunError(RuntimeError):
    """Bad arguments or run folder; printed without a trace (exit 2)."""


# ---------------------------------------------------------------------------- progress.csv
def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def read_progress(run_dir: str) -> List[Dict[str, float]]:
    """The evaluation rows of ``run_dir/progress.csv`` as floats, in step order; a step evaluated
    twice (rows written after the last checkpoint of a killed run, then trained again) keeps its
    last row."""
    path = os.path.join(run_dir, "progress.csv")
    if not os.path.isfile(path):
        raise PaperRunError("%s has no progress.csv (no evaluation yet)" % run_dir)
    with open(path, newline="") as f:
        rows = [{k: _num(v) for k, v in r.items() if k is not None} for r in csv.DictReader(f)]
    by_steps = {}
    for r in rows:
        if not math.isfinite(r.get("steps", float("nan"))):
            raise PaperRunError("%s: a row without a numeric 'steps' column" % path)
        by_steps[int(r["steps"])] = r
    return [by_steps[s] for s in sorted(by_steps)]


def truncate_progress(run_dir: str, steps: int) -> int:
    """Drop the rows of ``progress.csv`` after ``steps`` (the checkpoint being resumed: those
    steps are trained and evaluated again); returns how many were dropped."""
    path = os.path.join(run_dir, "progress.csv")
    if not os.path.isfile(path):
        return 0
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return 0
    i = rows[0].index("steps")
    keep = rows[:1] + [r for r in rows[1:] if len(r) > i and _num(r[i]) <= steps]
    dropped = len(rows) - len(keep)
    if dropped:
        tmp = path + ".tmp"
        with open(tmp, "w", newline="") as f:
            csv.writer(f).writerows(keep)
        os.replace(tmp, path)
    return dropped


def milestones(rows: List[Dict[str, float]], target_pct: float = TARGET_PCT) -> Dict:
    """What the table reports, from the evaluation rows (:func:`read_progress`)."""
    if not rows:
        raise PaperRunError("progress.csv has no evaluation rows")

    def first(pred):
        return next((r for r in rows if pred(r)), None)

    def finite(k):
        return [r for r in rows if math.isfinite(r.get(k, float("nan")))]

    first_ok = first(lambda r: r.get("eval_success_pct", 0.0) > 0.0)
    first_target = first(lambda r: r.get("eval_success_pct", 0.0) >= target_pct)
    by_succ = finite("eval_success_pct")
    by_ret = finite("eval_return_mean")
    best_s = max(by_succ, key=lambda r: r["eval_success_pct"]) if by_succ else None
    best_r = max(by_ret, key=lambda r: r["eval_return_mean"]) if by_ret else None
    last = rows[-1]
    sps = sorted(r["steps_per_s"] for r in finite("steps_per_s"))
    wall = last.get("wall_s", float("nan"))
    return {
        "target_pct": target_pct,
        "evaluations": len(rows),
        "eval_episodes": last.get("eval_episodes", float("nan")),
        "steps": int(last["steps"]),
        "episodes": last.get("episodes", float("nan")),
        "wall_s": wall,
        "first_success_steps": None if first_ok is None else int(first_ok["steps"]),
        "first_success_pct": None if first_ok is None else first_ok["eval_success_pct"],
        "target_steps": None if first_target is None else int(first_target["steps"]),
        "best_success_pct": None if best_s is None else best_s["eval_success_pct"],
        "best_success_steps": None if best_s is None else int(best_s["steps"]),
        "best_return": None if best_r is None else best_r["eval_return_mean"],
        "best_return_steps": None if best_r is None else int(best_r["steps"]),
        "train_steps_per_s": sps[len(sps) // 2] if sps else float("nan"),
        "overall_steps_per_s": last["steps"] / wall if wall and wall > 0 else float("nan"),
    }


def _steps(v):
    return "not reached" if v is None else "{:,}".format(int(v))


def format_table(m: Dict) -> str:
    """Markdown table: this run's milestones next to the paper's."""
    steps_per_ep = m["steps"] / m["episodes"] if m["episodes"] and m["episodes"] > 0 else math.nan
    rows = [
        ("steps to first success (> 0 %)", _steps(m["first_success_steps"]) + (
            "" if m["first_success_pct"] is None else " (%.1f %%)" % m["first_success_pct"]),
         "a minimum of ~{:,}".format(PAPER_FIRST_SUCCESS_STEPS)),
        ("steps to %.0f %% success" % m["target_pct"], _steps(m["target_steps"]),
         "not given; \"excellent\" after >= {:,}".format(PAPER_EXCELLENT_STEPS)),
        ("best success", "-" if m["best_success_pct"] is None else "%.1f %% at %s steps" % (
            m["best_success_pct"], _steps(m["best_success_steps"])), "not given"),
        ("best mean evaluation return", "-" if m["best_return"] is None else "%.1f at %s steps" % (
            m["best_return"], _steps(m["best_return_steps"])),
         "perfect score slightly > %.0f" % PAPER_PERFECT_RETURN),
        ("episodes so far", "{:,.0f} in {:,} steps ({:.0f} steps per episode)".format(
            m["episodes"], m["steps"], steps_per_ep),
         "~{:,} in {:,} steps ({:.0f} steps per episode)".format(
             PAPER_EPISODES, PAPER_TOTAL_STEPS, PAPER_TOTAL_STEPS / PAPER_EPISODES)),
        ("steps/s (training, median between evaluations)", "%.0f" % m["train_steps_per_s"],
         "not given"),
        ("steps per wall second (evaluations included)", "%.0f over %.0f s" % (
            m["overall_steps_per_s"], m["wall_s"]), "not given"),
        ("evaluations", "%d (%.0f episodes each)" % (m["evaluations"], m["eval_episodes"]),
         "not given"),
    ]
    lines = ["| quantity | this run | the paper |", "|---|---|---|"]
    lines += ["| %s | %s | %s |" % r for r in rows]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- figure
def run_seed(run_dir: str) -> Optional[int]:
    """The run's seed from its config.yaml (None when unreadable)."""
    try:
        import yaml

        with open(os.path.join(run_dir, "config.yaml")) as f:
            return int(yaml.safe_load(f)["train"]["seed"])
    except Exception:
        return None


def plot(rows: List[Dict[str, float]], png_path: str, seed: Optional[int] = None,
         target_pct: float = TARGET_PCT):
    """The run's evaluation return and success (top) and episodes (bottom) against steps, with
    the paper's milestones drawn; written atomically to ``png_path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    m = milestones(rows, target_pct)
    steps = np.array([r["steps"] for r in rows])

    def col(k):
        return np.array([r.get(k, float("nan")) for r in rows])

    fig, (ax, axe) = plt.subplots(2, 1, figsize=(9, 7), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.4]})
    ax.plot(steps, col("train_return_mean"), color="tab:blue", lw=0.8, alpha=0.6,
            label="this run: training episodes (mean return)")
    ax.plot(steps, col("eval_return_mean"), color="tab:orange", marker=".",
            label="this run: evaluation (mean return, %.0f episodes)" % m["eval_episodes"])
    ax.axhline(PAPER_PERFECT_RETURN, color="grey", lw=1.0, ls=":",
               label="paper: perfect score slightly > %.0f" % PAPER_PERFECT_RETURN)
    ax.set_ylabel("episode return (paper reward)")
    top = np.nanmax(np.r_[col("eval_return_mean"), col("train_return_mean"), 0.0])
    ax.set_ylim(top=max(1.08 * PAPER_PERFECT_RETURN, 1.05 * top))
    ax2 = ax.twinx()
    ax2.plot(steps, col("eval_success_pct"), color="tab:green", ls="--",
             label="this run: evaluation success %")
    ax2.set_ylabel("evaluation success %")
    ax2.set_ylim(-2, 102)
    for a in (ax, axe):
        for x, ls, text in ((PAPER_FIRST_SUCCESS_STEPS, "--", "paper: first success ~5e5"),
                            (PAPER_EXCELLENT_STEPS, "-.", "paper: excellent >= 1.5e6"),
                            (PAPER_TOTAL_STEPS, "-", "paper: end 2.5e6")):
            a.axvline(x, color="black", lw=0.9, ls=ls, label=text if a is ax else None)
        for x, ls, text in ((m["first_success_steps"], "--", "this run: first success"),
                            (m["target_steps"], "-", "this run: %.0f %%" % target_pct)):
            if x is not None:
                a.axvline(x, color="tab:green", lw=1.2, ls=ls, alpha=0.6,
                          label=("%s (%s steps)" % (text, "{:,}".format(x))) if a is ax else None)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="center right", fontsize=7, framealpha=0.85)

    axe.plot(steps, col("episodes"), color="tab:purple", label="this run: episodes")
    axe.plot([0, PAPER_TOTAL_STEPS], [0, PAPER_EPISODES], color="grey", ls=":",
             label="paper: ~15,000 episodes in 2.5e6 steps (average)")
    axe.plot([PAPER_TOTAL_STEPS], [PAPER_EPISODES], "o", color="grey")
    axe.annotate("paper: ~15,000 'games' in 2.5e6 steps", (PAPER_TOTAL_STEPS, PAPER_EPISODES),
                 textcoords="offset points", xytext=(-6, 0), ha="right", va="center", fontsize=8)
    axe.set_ylabel("episodes")
    axe.set_xlabel("time steps (50 Hz)")
    axe.legend(loc="upper left", fontsize=7)
    axe.set_xlim(0, max(PAPER_TOTAL_STEPS, float(steps.max())) * 1.03)
    ax.set_title("TD3, 'paper' preset%s, %s steps so far, vs the paper's milestones\n"
                 "(the paper's own training plot is not in its text: only its stated milestones "
                 "are drawn)" % ("" if seed is None else " (seed %d)" % seed,
                                 "{:,}".format(m["steps"])), fontsize=10)
    fig.tight_layout()
    folder = os.path.dirname(os.path.abspath(png_path))
    os.makedirs(folder, exist_ok=True)
    tmp = png_path + ".tmp.png"
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, png_path)
    return png_path


# ---------------------------------------------------------------------------- the run
def checkpoint_steps(run_dir: str) -> int:
    """Simulator steps of the run folder's checkpoint (:class:`PaperRunError` if there is none)."""
    from gate_td3.checkpoints import load_checkpoint
    from gate_td3.run_folder import RunError

    try:
        return int(load_checkpoint(run_dir)["trainer"]["steps"])
    except RunError as e:
        raise PaperRunError(str(e))


def train_argv(args, run_dir: str) -> List[str]:
    """``gate_td3.train`` arguments: a fresh ``paper`` run or ``--resume`` of ``run_dir``."""
    if args.resume:
        argv = ["--resume", run_dir]
    else:
        argv = ["--preset", "paper", "--backend", "local", "--run-dir", run_dir]
        if args.seed is not None:
            argv += ["--seed", str(args.seed)]
    argv += ["--steps", str(args.steps),
             "--set", "checkpoint_every_s=%s" % args.checkpoint_every_s]
    if args.minutes > 0:
        argv += ["--minutes", str(args.minutes)]
    for item in args.set:
        argv += ["--set", item]
    return argv


def run_training(args, run_dir: str) -> int:
    """Train (fresh or resumed) toward ``args.steps``; the trainer's exit status."""
    from gate_td3 import train

    has_run = any(os.path.exists(os.path.join(run_dir, f))
                  for f in ("checkpoint.pt", "progress.csv"))
    if args.resume:
        done = checkpoint_steps(run_dir)
        if done >= args.steps:
            print("[paper] %s is at %s steps >= --steps %s: nothing to train"
                  % (run_dir, "{:,}".format(done), "{:,}".format(args.steps)), flush=True)
            return 0
        dropped = truncate_progress(run_dir, done)
        if dropped:
            print("[paper] progress.csv: %d row(s) after the checkpoint (%s steps) dropped; "
                  "those steps are trained again" % (dropped, "{:,}".format(done)), flush=True)
    elif has_run:
        raise PaperRunError("%s already holds a run: --resume continues it, --plot-only redraws "
                            "its figure, or choose another --run-dir" % run_dir)
    argv = train_argv(args, run_dir)
    print("[paper] python -m gate_td3.train %s" % " ".join(argv), flush=True)
    return train.main(argv)


def report(run_dir: str, figure: str) -> str:
    """Print the table (also written to ``run_dir/paper_table.md``) and draw the figure."""
    rows = read_progress(run_dir)
    table = format_table(milestones(rows))
    with open(os.path.join(run_dir, "paper_table.md"), "w") as f:
        f.write(table + "\n")
    print(table)
    print("figure: %s" % plot(rows, figure, run_seed(run_dir)), flush=True)
    return table


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.paper",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--run-dir", default=DEFAULT_RUN_DIR, help="run folder (default %(default)s)")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS,
                   help="train toward this many simulator steps (default %d; the paper trained %d)"
                   % (DEFAULT_STEPS, PAPER_TOTAL_STEPS))
    p.add_argument("--resume", action="store_true",
                   help="continue the run folder's checkpoint toward --steps")
    p.add_argument("--plot-only", action="store_true",
                   help="no training: redraw the figure (and print the table) from the run folder")
    p.add_argument("--seed", type=int, default=None, help="seed of a fresh run (preset: 0)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="passed through to gate_td3.train (repeatable)")
    p.add_argument("--checkpoint-every-s", type=float, default=0.0,
                   help="checkpoint_every_s of the run; checkpoints are written at evaluations "
                        "only (every 25k steps), so the default 0 writes one at every "
                        "evaluation and a killed run loses at most 25k steps")
    p.add_argument("--minutes", type=float, default=0.0,
                   help="stop this session after this much wall time (0 = no limit); "
                        "--resume continues it")
    p.add_argument("--figure", default=DEFAULT_FIGURE, help="PNG path (default %(default)s)")
    args = p.parse_args(argv)
    if args.steps <= 0:
        p.error("--steps must be > 0, got %d" % args.steps)
    if args.checkpoint_every_s < 0:
        p.error("--checkpoint-every-s must be >= 0, got %r" % args.checkpoint_every_s)
    if args.resume and args.seed is not None:
        p.error("--seed applies to a fresh run; a resumed run keeps its checkpoint's seed")
    if args.plot_only and (args.resume or args.set):
        p.error("--plot-only trains nothing: drop --resume / --set")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    run_dir = os.path.abspath(os.path.expanduser(args.run_dir))
    status = 0
    try:
        if not args.plot_only:
            status = run_training(args, run_dir)
            if status and not os.path.isfile(os.path.join(run_dir, "progress.csv")):
                return status  # the trainer said why; nothing to report
        report(run_dir, args.figure)
    except PaperRunError as e:
        print("paper: error: %s" % e, file=sys.stderr)
        return 2
    return status


if __name__ == "__main__":
    sys.exit(main())
