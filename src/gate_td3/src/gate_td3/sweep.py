"""Seed and preset sweeps on Ray Tune: ``rosrun gate_td3 sweep`` or ``python -m gate_td3.sweep``.

``sweep --presets default,scratch --seeds 0-4 [--minutes M] [--address ADDR] [--out DIR]
[--set [PRESET:]KEY=VALUE ...] [--resume]`` (``--help``, docs/sweep.md). Each (preset, seed) is
one Ray Tune trial that runs the trainer (``python -m gate_td3.train``, local backend) into its
own run folder ``<out>/runs/<preset>-seed<S>``; the sweep folder gets ``sweep.csv``, ``sweep.md``
and ``sweep_curves.png``. Ray's experiment state is in ``<out>/ray``: a re-run on the same
``--out`` (or ``--resume``) continues the unfinished and killed trials with Tuner.restore and the
trainer's own checkpoint. Exit status: 0 every trial ok, 1 some trial failed / killed / not run
(all are reported), 2 bad arguments.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional

import numpy as np

from .cli_args import command_line_args
from .config import TrainConfig

#: Parent of the default sweep folders (``<DEFAULT_ROOT>/<timestamp>``).
DEFAULT_ROOT = os.path.join(os.path.expanduser("~"), ".ros", "gate_td3", "sweeps")
#: Ray Tune experiment name (``<out>/ray/<EXPERIMENT>``).
EXPERIMENT = "sweep"
#: The sweep's own arguments, written on the first run and checked on every re-run.
SWEEP_JSON = "sweep.json"
#: What a trial writes into its run folder when it ends (status, error, exit code).
TRIAL_JSON = "sweep_trial.json"
#: Seconds the trainer gets to save its checkpoint after SIGINT before it is killed.
KILL_GRACE_S = 30.0

#: Columns of sweep.csv.
CSV_FIELDS = ("preset", "seed", "status", "error", "time_to_95_s", "best_success_pct",
              "final_success_pct", "min_full_success_after_95_pct", "exported_report_success_pct",
              "final_time_to_gate_s", "steps", "wall_s", "run_dir")

# The trainer runs as a child process (its SIGINT handler needs a main thread, a Tune trial has
# none). The child unblocks SIGINT (a Ray worker's threads block it, and the mask is inherited)
# and asks the kernel for SIGINT when the trial's thread dies, so a killed Ray worker stops its
# trainer, which then saves a checkpoint.
_CHILD_PRELUDE = (
    "import ctypes, os, runpy, signal, sys\n"
    "signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT, signal.SIGTERM])\n"
    "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
    "ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGINT))  # PR_SET_PDEATHSIG\n"
    "if os.getppid() != int(sys.argv[1]): sys.exit(130)\n"
    "sys.argv = ['train'] + sys.argv[2:]\n"
    "runpy.run_module('gate_td3.train', run_name='__main__')\n"
)


class SweepError(ValueError):
    """Bad sweep arguments or sweep folder: printed without a trace, exit 2."""


class TrialKilled(RuntimeError):
    """The trainer was stopped from outside (signal or hard time limit): resumable."""


# --- arguments --------------------------------------------------------------------------------


def parse_seeds(text: str) -> List[int]:
    """``"0-4"``, ``"0,3,7"`` or ``"1-3,8"`` to a list of distinct non-negative seeds."""
    seeds: List[int] = []
    for part in (p.strip() for p in str(text).split(",")):
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise SweepError("--seeds range %r is empty (%d > %d); write it low-high"
                                     % (part, lo, hi))
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError as e:
            if isinstance(e, SweepError):
                raise
            raise SweepError("--seeds expects N, LO-HI or a comma list of them (non-negative "
                             "integers), got %r" % text)
    if not seeds:
        raise SweepError("--seeds is empty")
    dup = sorted({s for s in seeds if seeds.count(s) > 1})
    if dup:
        raise SweepError("--seeds lists seed(s) %s twice" % ", ".join(map(str, dup)))
    return seeds


def parse_presets(text: str) -> List[str]:
    """Comma list of trainer presets; an unknown one is a :class:`SweepError` naming the known."""
    from .config import PRESETS

    presets = [p.strip() for p in str(text).split(",") if p.strip()]
    if not presets:
        raise SweepError("--presets is empty (known: %s)" % ", ".join(sorted(PRESETS)))
    unknown = [p for p in presets if p not in PRESETS]
    if unknown:
        raise SweepError("unknown preset(s) %s (known: %s)"
                         % (", ".join(map(repr, unknown)), ", ".join(sorted(PRESETS))))
    if len(set(presets)) != len(presets):
        raise SweepError("--presets lists a preset twice: %s" % text)
    return presets


def parse_sets(items: List[str], presets: List[str]) -> Dict[str, List[str]]:
    """``--set [PRESET:]KEY=VALUE`` items to the ``--set KEY=VALUE`` items of each preset; every
    resulting config (and its simulator config) is built once here, so a bad key or value fails
    before any trial starts."""
    from .backends import sim_config
    from .cli_args import parse_key_values
    from .config import make_config

    per: Dict[str, List[str]] = {p: [] for p in presets}
    for item in items:
        head = item.split("=", 1)[0]
        if ":" in head:
            scope, rest = item.split(":", 1)
            if scope not in per:
                raise SweepError("--set %r: preset %r is not in --presets (%s)"
                                 % (item, scope, ", ".join(presets)))
            per[scope].append(rest)
        else:
            for p in presets:
                per[p].append(item)
    for p, sets in per.items():
        try:
            sim_config(make_config(p, None, parse_key_values(sets, "--set")))
        except ValueError as e:
            raise SweepError("preset %s: %s" % (p, e))
    return per


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="sweep", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--presets", default="default", help="comma list of trainer presets")
    p.add_argument("--seeds", default="0-4", help="N, LO-HI or a comma list (default 0-4)")
    p.add_argument("--minutes", type=float, default=5.0,
                   help="wall-time budget of each trial's training in minutes (the trainer's "
                        "--minutes; 0 = until total_steps)")
    p.add_argument("--trial-timeout", type=float, default=None, metavar="S",
                   help="hard limit per trial in seconds; past it the trainer gets SIGINT, then "
                        "SIGKILL after %.0f s, and the trial is reported killed (default 2 x the "
                        "budget + 300 s; 0 = none)" % KILL_GRACE_S)
    p.add_argument("--address", default="",
                   help="Ray cluster to join (e.g. auto or HOST:6379); default: start a local "
                        "Ray instance on this machine's cores")
    p.add_argument("--out", default="", help="sweep folder (default %s/<timestamp>); on a "
                   "cluster a path every node sees (shared storage)" % DEFAULT_ROOT)
    p.add_argument("--set", action="append", default=[], metavar="[PRESET:]KEY=VALUE",
                   help="trainer config override for every trial, or only PRESET's (repeatable)")
    p.add_argument("--max-concurrent", type=int, default=1,
                   help="trials at once (default 1, so wall times compare on a small machine)")
    p.add_argument("--cpus-per-trial", type=float, default=float(TrainConfig().torch_threads),
                   help="Ray CPUs reserved per trial (default: the trainer's torch_threads, %d)"
                   % TrainConfig().torch_threads)
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out (its presets, seeds and settings)")
    return p.parse_args(argv)


def sweep_spec(args) -> Dict:
    """The settings that define a sweep (saved in sweep.json, compared on a re-run)."""
    presets = parse_presets(args.presets)
    seeds = parse_seeds(args.seeds)
    if args.minutes < 0:
        raise SweepError("--minutes must be >= 0, got %r" % args.minutes)
    if args.max_concurrent < 1:
        raise SweepError("--max-concurrent must be >= 1, got %r" % args.max_concurrent)
    if args.cpus_per_trial <= 0:
        raise SweepError("--cpus-per-trial must be > 0, got %r" % args.cpus_per_trial)
    timeout = args.trial_timeout
    if timeout is None:
        timeout = 2 * 60.0 * args.minutes + 300.0 if args.minutes > 0 else 0.0
    if timeout < 0:
        raise SweepError("--trial-timeout must be >= 0, got %r" % timeout)
    return {"presets": presets, "seeds": seeds, "minutes": float(args.minutes),
            "sets": parse_sets(args.set, presets), "trial_timeout_s": float(timeout),
            "max_concurrent": int(args.max_concurrent),
            "cpus_per_trial": float(args.cpus_per_trial)}


def trial_name(preset: str, seed: int) -> str:
    return "%s-seed%d" % (preset, seed)


# --- one trial (runs inside a Ray worker) -----------------------------------------------------


def _tail_error(log_path: str) -> str:
    """The last meaningful line of the trainer's log (its error message or exception)."""
    try:
        with open(log_path, errors="replace") as f:
            lines = [ln.strip() for ln in f.read().splitlines()[-200:] if ln.strip()]
    except OSError:
        return ""
    for ln in reversed(lines):
        if ln.startswith("train: error:") or "Error" in ln.split(":", 1)[0]:
            return ln[:300]
    return lines[-1][:300] if lines else ""


def _remaining_s(run_dir: str, budget_s: float) -> Optional[float]:
    """On resume: the budget left after the checkpoint's training time; progress.csv is cut back
    to the checkpoint (rows after it are trained again). None when there is no checkpoint."""
    from .checkpoints import CHECKPOINT, load_checkpoint

    if not os.path.isfile(os.path.join(run_dir, CHECKPOINT)):
        return None
    tr = load_checkpoint(run_dir)["trainer"]
    csv_path = os.path.join(run_dir, "progress.csv")
    if os.path.isfile(csv_path):
        with open(csv_path, newline="") as f:
            rows = list(csv.reader(f))
        keep = rows[:1] + [r for r in rows[1:len(tr.get("history", [])) + 1]]
        with open(csv_path, "w", newline="") as f:
            csv.writer(f).writerows(keep)
    return budget_s - float(tr.get("elapsed_s", 0.0))


def _train_argv(cfg: Dict, run_dir: str, budget_s: float) -> Optional[List[str]]:
    """Trainer arguments: a fresh run, or ``--resume`` of the run folder's checkpoint; None when
    a resumed run has no budget left."""
    remaining = _remaining_s(run_dir, budget_s) if os.path.isdir(run_dir) else None
    if remaining is None:  # fresh start: an earlier attempt without a checkpoint is dropped
        if os.path.isdir(run_dir):
            shutil.rmtree(run_dir)
        argv = ["--preset", cfg["preset"], "--seed", str(cfg["seed"]), "--backend", "local",
                "--run-dir", run_dir]
        for item in cfg["sets"]:
            argv += ["--set", item]
        minutes = budget_s / 60.0
    else:
        if budget_s > 0 and remaining <= 0:
            return None
        argv = ["--resume", run_dir]
        minutes = remaining / 60.0 if budget_s > 0 else 0.0
    return argv + ["--minutes", repr(max(minutes, 0.0))]


def _run_child(argv: List[str], log_path: str, timeout_s: float) -> (int, bool):
    """Run the trainer; (exit code, whether the hard limit stopped it)."""
    with open(log_path, "a") as log:
        log.write("\n# %s  train %s\n" % (datetime.datetime.now().isoformat(timespec="seconds"),
                                          " ".join(argv)))
        log.flush()
        proc = subprocess.Popen([sys.executable, "-c", _CHILD_PRELUDE, str(os.getpid())] + argv,
                                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            return proc.wait(timeout=timeout_s if timeout_s > 0 else None), False
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)  # the trainer stops, saves its checkpoint, exits
            try:
                proc.wait(timeout=KILL_GRACE_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            return proc.returncode, True
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def _tune_trial_name(trial) -> str:
    t = trial.config["trial"]
    return trial_name(t["preset"], t["seed"])


def run_trial(config: Dict):
    """Ray Tune function trainable: one (preset, seed) training into its run folder; reports the
    run folder's summary (:func:`collect_run`) with ``status`` ok / failed / killed. A killed
    trial raises :class:`TrialKilled` after reporting, so Ray records it as errored and
    Tuner.restore(resume_errored=True) continues it from the trainer's checkpoint."""
    from ray import tune

    from .run_folder import RunError

    config = config["trial"]  # preset, seed, sets, run_dir, minutes, trial_timeout_s
    run_dir = config["run_dir"]
    os.makedirs(os.path.dirname(run_dir), exist_ok=True)
    status, error, rc = "ok", "", 0
    try:
        argv = _train_argv(config, run_dir, 60.0 * config["minutes"])
    except (RunError, OSError) as e:  # e.g. an unreadable checkpoint: not worth retrying
        argv, status, error = None, "failed", "cannot continue the run folder: %s" % e
    os.makedirs(run_dir, exist_ok=True)
    trial_json = os.path.join(run_dir, TRIAL_JSON)
    if os.path.exists(trial_json):  # it describes an earlier attempt
        os.remove(trial_json)
    log_path = os.path.join(run_dir, "train.log")
    if argv is not None:
        rc, timed_out = _run_child(argv, log_path, config["trial_timeout_s"])
        if timed_out:
            status, error = "killed", "hard time limit of %.0f s reached" % \
                config["trial_timeout_s"]
        elif rc < 0:
            status = "killed"
            error = "trainer killed by signal %s" % signal.Signals(-rc).name
        elif rc != 0:
            status = "failed"
            error = "exit %d: %s" % (rc, _tail_error(log_path) or "(no message)")
    row = collect_run(run_dir)
    row.update(preset=config["preset"], seed=config["seed"], status=status, error=error,
               exit_code=rc)
    with open(trial_json, "w") as f:
        json.dump({k: None if isinstance(v, float) and not math.isfinite(v) else v
                   for k, v in row.items() if k != "curve"}, f, indent=2)
    tune.report(row)
    if status == "killed":
        raise TrialKilled("%s: %s" % (trial_name(config["preset"], config["seed"]), error))


# --- reading a run folder ---------------------------------------------------------------------


def _num(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def collect_run(run_dir: str) -> Dict:
    """The sweep row of one run folder (progress.csv, config.yaml, summary.json) and its curve
    ``[[wall_s, success_pct, eval_episodes], ...]``. Missing files give NaN / empty fields."""
    import yaml

    rows: List[Dict] = []
    try:
        with open(os.path.join(run_dir, "progress.csv"), newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError:
        pass
    target_pct, full_n = 95.0, None
    try:
        with open(os.path.join(run_dir, "config.yaml")) as f:
            train_cfg = (yaml.safe_load(f) or {}).get("train", {})
        target_pct = 100.0 * float(train_cfg.get("target_success", 0.95))
        full_n = int(train_cfg.get("eval_episodes"))
    except (OSError, TypeError, ValueError, AttributeError, yaml.YAMLError):
        pass
    summary: Dict = {}
    try:
        with open(os.path.join(run_dir, "summary.json")) as f:
            summary = json.load(f) or {}
    except (OSError, ValueError):
        pass
    curve = [[_num(r.get("wall_s")), _num(r.get("eval_success_pct")),
              _num(r.get("eval_episodes"))] for r in rows]
    succ = [c[1] for c in curve]
    full = [c for c in curve if full_n is None or c[2] >= full_n]
    solved = [c for c in full if c[1] >= target_pct]
    t95 = solved[0][0] if solved else float("nan")
    after = [c[1] for c in full if solved and c[0] >= t95]
    last = rows[-1] if rows else {}
    rep = summary.get("exported_report") or {}
    return {
        "time_to_95_s": t95,
        "best_success_pct": max(succ) if succ else float("nan"),
        "final_success_pct": succ[-1] if succ else float("nan"),
        "min_full_success_after_95_pct": min(after) if after else float("nan"),
        "exported_report_success_pct": _num(rep.get("success_pct")),
        "final_time_to_gate_s": _num(last.get("eval_time_to_gate_mean_s")),
        "steps": int(summary["steps"]) if summary.get("steps") is not None else (
            int(_num(last["steps"])) if math.isfinite(_num(last.get("steps"))) else None),
        "wall_s": _num(summary.get("wall_s", last.get("wall_s"))),
        "run_dir": run_dir,
        "curve": curve,
    }


# --- outputs ----------------------------------------------------------------------------------


def _fmt(v, fmt="%.1f"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return fmt % v if isinstance(v, (int, float)) else str(v)


def write_csv(path: str, rows: List[Dict]):
    fmts = {"time_to_95_s": "%.1f", "final_time_to_gate_s": "%.3f", "wall_s": "%.1f",
            "seed": "%d", "steps": "%d"}
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_FIELDS)
        for r in rows:
            w.writerow([_fmt(r.get(k), fmts.get(k, "%.1f")) if k not in ("preset", "status",
                        "error", "run_dir") else (r.get(k) or "") for k in CSV_FIELDS])


def preset_stats(rows: List[Dict]) -> Dict:
    """Per-preset aggregates over the trials that produced evaluations."""
    def arr(k, sel=None):
        return np.array([_num(r.get(k)) for r in (sel if sel is not None else rows)], float)

    t95 = arr("time_to_95_s")
    t95 = t95[np.isfinite(t95)]
    ok = [r for r in rows if r.get("status") == "ok"]

    def mean_min(k):
        a = arr(k)
        a = a[np.isfinite(a)]
        return (float(a.mean()), float(a.min())) if a.size else (float("nan"), float("nan"))

    ttg = arr("final_time_to_gate_s")
    ttg = ttg[np.isfinite(ttg)]
    return {
        "trials": len(rows), "ok": len(ok), "reached": int(t95.size),
        "t95_mean": float(t95.mean()) if t95.size else float("nan"),
        "t95_sd": float(t95.std(ddof=1)) if t95.size > 1 else float("nan"),
        "best": mean_min("best_success_pct"), "final": mean_min("final_success_pct"),
        "min_after": mean_min("min_full_success_after_95_pct"),
        "ttg_mean": float(ttg.mean()) if ttg.size else float("nan"),
    }


def write_markdown(path: str, rows: List[Dict], spec: Dict):
    lines = ["# Sweep: presets %s, seeds %s" % (", ".join(spec["presets"]),
                                                 ", ".join(map(str, spec["seeds"]))), "",
             "Budget %s per trial; time to 95 %% = wall time of the first full evaluation at or "
             "above the target (mean +- sd over the seeds that reached it). Written %s." %
             ("%.1f min" % spec["minutes"] if spec["minutes"] > 0 else "total_steps",
              datetime.datetime.now().isoformat(timespec="seconds")), "",
             "| preset | trials ok | reached 95 % | time to 95 % (s) | best success % mean / min "
             "| final success % mean / min | min full eval after 95 % (mean / min) "
             "| final time to gate (s), mean |",
             "|---|---|---|---|---|---|---|---|"]
    for p in spec["presets"]:
        st = preset_stats([r for r in rows if r["preset"] == p])
        t95 = "-" if not st["reached"] else (
            "%.1f +- %.1f" % (st["t95_mean"], st["t95_sd"]) if st["reached"] > 1
            else "%.1f" % st["t95_mean"])

        def mm(pair):
            return "-" if not math.isfinite(pair[0]) else "%.1f / %.1f" % pair

        lines.append("| %s | %d/%d | %d/%d | %s | %s | %s | %s | %s |" % (
            p, st["ok"], st["trials"], st["reached"], st["trials"], t95, mm(st["best"]),
            mm(st["final"]), mm(st["min_after"]), _fmt(st["ttg_mean"], "%.2f") or "-"))
    bad = [r for r in rows if r.get("status") != "ok"]
    if bad:
        lines += ["", "Trials not ok (reported, their evaluations so far are included above):", ""]
        for r in bad:
            lines.append("- %s: **%s** %s" % (trial_name(r["preset"], r["seed"]), r["status"],
                                              r.get("error") or ""))
    lines += ["", "Per trial: sweep.csv; curves: sweep_curves.png; run folders: runs/.", ""]
    with open(path, "w") as f:
        f.write("\n".join(lines))


def plot_curves(path: str, rows: List[Dict], presets: List[str]):
    """Success % against wall time per preset: the mean over seeds, a min-max band, each seed
    faint (a seed's value holds from one evaluation to the next, up to its last one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, p in enumerate(presets):
        col = colours[i % len(colours)]
        curves = [np.array(r["curve"], float).reshape(-1, 3) for r in rows
                  if r["preset"] == p and r.get("curve")]
        curves = [c[np.isfinite(c[:, 0]) & np.isfinite(c[:, 1])] for c in curves]
        curves = [c for c in curves if len(c)]
        if not curves:
            continue
        t_end = max(c[-1, 0] for c in curves)
        grid = np.linspace(0.0, t_end, 400)
        vals = np.full((len(curves), grid.size), np.nan)
        for j, c in enumerate(curves):
            idx = np.searchsorted(c[:, 0], grid, side="right") - 1
            ok = (idx >= 0) & (grid <= c[-1, 0])
            vals[j, ok] = c[idx[ok], 1]
            ax.step(c[:, 0], c[:, 1], where="post", color=col, alpha=0.25, lw=0.8)
        have = np.isfinite(vals).any(axis=0)
        g, v = grid[have], vals[:, have]
        ax.fill_between(g, np.nanmin(v, axis=0), np.nanmax(v, axis=0), color=col, alpha=0.15,
                        step="post")
        ax.plot(g, np.nanmean(v, axis=0), color=col, lw=2,
                label="%s (mean of %d seeds, band min-max)" % (p, len(curves)))
    ax.axhline(95.0, color="grey", lw=0.8, ls=":", label="95 %")
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("evaluation success %")
    ax.set_ylim(-2, 102)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("TD3 sweep: success vs wall time")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# --- the driver ---------------------------------------------------------------------------------


def _check_out(out: str, spec: Dict, resume: bool) -> Dict:
    """Create / check the sweep folder; on a re-run the saved spec wins (and must match)."""
    path = os.path.join(out, SWEEP_JSON)
    if os.path.isfile(path):
        with open(path) as f:
            saved = json.load(f)
        if resume:
            return saved
        mismatch = [k for k in ("presets", "seeds", "minutes", "sets") if saved.get(k) != spec[k]]
        if mismatch:
            raise SweepError("%s holds a different sweep (%s differ: saved %s); use a new --out, "
                             "or --resume to continue it as it was"
                             % (out, ", ".join(mismatch),
                                ", ".join("%s=%s" % (k, saved.get(k)) for k in mismatch)))
        return saved
    if resume:
        raise SweepError("cannot resume: %s has no %s" % (out, SWEEP_JSON))
    try:
        os.makedirs(out, exist_ok=True)
        with open(path, "w") as f:
            json.dump(spec, f, indent=2)
    except OSError as e:
        raise SweepError("sweep folder %s is not writable: %s" % (out, e))
    return spec


def _worker_pythonpath() -> str:
    """PYTHONPATH for local Ray workers and the trainers they start: this process's one plus the
    folders gate_td3, gate_policy and gate_sim were imported from."""
    import gate_policy
    import gate_sim
    import gate_td3

    parts = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    for mod in (gate_td3, gate_policy, gate_sim):
        for d in getattr(mod, "__path__", []):
            parent = os.path.dirname(os.path.abspath(d))
            if parent not in parts:
                parts.append(parent)
    return os.pathsep.join(parts)


def _init_ray(address: str):
    import ray

    if address:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    else:
        os.environ["PYTHONPATH"] = _worker_pythonpath()  # workers inherit the environment
        ray.init(num_cpus=os.cpu_count() or 1, include_dashboard=False, log_to_driver=False)


def _row_from_folder(run_dir: str, key, status: str) -> Dict:
    """A trial's row from its run folder alone: the status of its last finished attempt
    (``sweep_trial.json``) if there is one, else ``status``."""
    row = collect_run(run_dir)
    row.update(preset=key[0], seed=key[1], status=status, error="")
    try:
        with open(os.path.join(run_dir, TRIAL_JSON)) as f:
            done = json.load(f)
        row.update(status=done["status"], error=done.get("error") or "")
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return row


def _result_rows(results, spec: Dict, runs_dir: str) -> List[Dict]:
    """One row per (preset, seed) of the grid, from Ray's results, else from the run folder."""
    got: Dict = {}
    for res in results:
        trial = (res.config or {}).get("trial") or {}
        key = (trial.get("preset"), trial.get("seed"))
        m = dict(res.metrics or {})
        if "status" in m and "preset" in m:
            row = m
        elif None not in key:  # no report reached Ray (interrupted, worker died): the run folder
            row = _row_from_folder(os.path.join(runs_dir, trial_name(*key)), key,
                                   "killed" if res.error else "not run")
        else:
            continue
        if res.error is not None and not row.get("error"):
            row["error"] = str(res.error).strip().splitlines()[-1][:300]
        got[key] = row
    rows = []
    for p in spec["presets"]:
        for s in spec["seeds"]:
            row = got.get((p, s))
            if row is None:
                row = _row_from_folder(os.path.join(runs_dir, trial_name(p, s)), (p, s), "not run")
            rows.append(row)
    return rows


def run(args) -> int:
    spec = sweep_spec(args) if not args.resume else None
    out = args.out or (os.path.join(DEFAULT_ROOT, datetime.datetime.now().strftime(
        "%Y%m%d-%H%M%S")) if not args.resume else "")
    if not out:
        raise SweepError("--resume needs --out DIR (the sweep folder to continue)")
    out = os.path.abspath(os.path.expanduser(out))
    spec = _check_out(out, spec, args.resume)
    runs_dir = os.path.join(out, "runs")
    ray_dir = os.path.join(out, "ray")

    from ray import tune

    cpus = spec["cpus_per_trial"]
    if not args.address:  # a local instance has os.cpu_count() CPUs: never ask for more
        cpus = min(cpus, float(os.cpu_count() or 1))
    trainable = tune.with_resources(run_trial, {"cpu": cpus})
    exp_dir = os.path.join(ray_dir, EXPERIMENT)
    _init_ray(args.address)
    t0 = time.monotonic()
    try:
        if tune.Tuner.can_restore(exp_dir):
            print("[sweep] continuing %s (finished trials are kept)" % out, flush=True)
            tuner = tune.Tuner.restore(exp_dir, trainable=trainable, resume_unfinished=True,
                                       resume_errored=True)
        else:
            trials = [{"preset": p, "seed": s, "sets": spec["sets"][p],
                       "run_dir": os.path.join(runs_dir, trial_name(p, s)),
                       "minutes": spec["minutes"], "trial_timeout_s": spec["trial_timeout_s"]}
                      for p in spec["presets"] for s in spec["seeds"]]
            space = {"trial": tune.grid_search(trials)}
            print("[sweep] %d trials (%s x seeds %s), %s per trial, %d at a time -> %s"
                  % (len(trials), ",".join(spec["presets"]), ",".join(map(str, spec["seeds"])),
                     "%.1f min" % spec["minutes"] if spec["minutes"] > 0 else "total_steps",
                     spec["max_concurrent"], out), flush=True)
            tuner = tune.Tuner(
                trainable, param_space=space,
                tune_config=tune.TuneConfig(
                    max_concurrent_trials=spec["max_concurrent"],
                    trial_name_creator=_tune_trial_name, trial_dirname_creator=_tune_trial_name),
                run_config=tune.RunConfig(name=EXPERIMENT, storage_path=ray_dir, verbose=1,
                                          failure_config=tune.FailureConfig(max_failures=0)))
        results = tuner.fit()
    finally:
        import ray

        ray.shutdown()
    rows = _result_rows(results, spec, runs_dir)
    write_csv(os.path.join(out, "sweep.csv"), rows)
    write_markdown(os.path.join(out, "sweep.md"), rows, spec)
    plot_curves(os.path.join(out, "sweep_curves.png"), rows, spec["presets"])
    n_ok = sum(r["status"] == "ok" for r in rows)
    print("[sweep] %d/%d trials ok in %.0f s; %s/sweep.md, sweep.csv, sweep_curves.png"
          % (n_ok, len(rows), time.monotonic() - t0, out), flush=True)
    with open(os.path.join(out, "sweep.md")) as f:
        print(f.read())
    return 0 if n_ok == len(rows) else 1


def main(argv=None):
    if argv is None:
        argv = command_line_args()
    args = parse_args(argv)
    try:
        return run(args)
    except SweepError as e:
        print("sweep: error: %s" % e, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
