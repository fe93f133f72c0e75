"""Command line trainer: ``rosrun gate_td3 train`` or ``python -m gate_td3.train``.

::

    train --preset default --backend local|ros --steps N --seed S --run-dir DIR
    train --resume DIR [--steps N]          # continue a run (N = new total)

A run folder (default ``~/.ros/gate_td3/<timestamp>/``, with a ``latest`` symlink beside it) holds:

* ``config.yaml`` - the resolved training and simulator configuration;
* ``checkpoint.pt`` - learner, optimisers, replay buffer and counters (``--resume``);
* ``progress.csv`` and ``tb/`` (TensorBoard) - return, success rate, outcome shares, losses,
  Q values, steps/s, one row per evaluation;
* ``learning_curve.png`` - return and evaluation success against steps, like the paper's plot;
* ``actor.pt``, ``actor.tflite`` and ``actor.json`` - the best actor so far (by evaluation
  success, then mean return), exported and verified against torch after every improvement;
* ``summary.json`` - best evaluation, wall time to first reach the target success rate.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import random
import signal
import sys
import time
from typing import Dict, List, Optional

import numpy as np
import torch
import yaml

from .config import PRESETS, TrainConfig, apply_overrides, make_config
from .runfiles import command_line_args, parse_key_values, writable_dir_problem
from .trainer import Trainer, TrainingDiverged

DEFAULT_ROOT = os.path.join(os.path.expanduser("~"), ".ros", "gate_td3")
CHECKPOINT = "checkpoint.pt"
CHECKPOINT_FORMAT = 1


class RunError(RuntimeError):
    """A problem with the run folder, its checkpoint or the arguments; printed without a trace."""


# ----------------------------------------------------------------------------------------------
def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="default", help="one of: %s" % ", ".join(sorted(PRESETS)))
    p.add_argument("--backend", default="local", choices=["local", "ros"],
                   help="local: vectorised core env in process; ros: the gate_sim node via the bridge")
    p.add_argument("--steps", type=int, default=None, help="total simulator steps (50 Hz periods)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--run-dir", default="", help="output folder (default %s/<timestamp>)" % DEFAULT_ROOT)
    p.add_argument("--resume", default="", metavar="DIR", help="continue the run in DIR")
    p.add_argument("--config", default="", metavar="YAML", help="YAML overlay of config keys")
    p.add_argument("--sim-config", default="", metavar="YAML",
                   help="gate_sim overrides (e.g. identified tau / latency from `rosrun gate_sim identify`)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config key (repeatable), e.g. --set num_envs=16")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--stochastic", dest="stochastic", action="store_true", default=None)
    g.add_argument("--deterministic", dest="stochastic", action="store_false")
    p.add_argument("--minutes", type=float, default=0.0,
                   help="stop after this much wall time (0 = no limit)")
    return p.parse_args(argv)


def _parse_sets(items):
    try:
        return parse_key_values(items, "--set")
    except ValueError as e:
        raise RunError(str(e))


def resolve_config(args) -> TrainConfig:
    overrides = _parse_sets(args.set)
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.steps is not None:
        overrides["total_steps"] = args.steps
    if args.stochastic is not None:
        overrides["stochastic"] = args.stochastic
    cfg = make_config(args.preset, args.config or None, overrides)
    if args.sim_config:
        cfg = cfg.replace(sim=dict(cfg.sim, **load_sim_overrides(args.sim_config)))
    return cfg


def load_sim_overrides(path):
    """gate_sim config keys from a YAML file (optionally under ``gate_sim:``), validated."""
    from gate_sim.config import SimConfig

    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except (OSError, yaml.YAMLError) as e:
        raise RunError("cannot read --sim-config %s: %s" % (path, e))
    if isinstance(data, dict) and isinstance(data.get("gate_sim"), dict):
        data = data["gate_sim"]
    if not isinstance(data, dict):
        raise RunError("--sim-config %s: expected a mapping of gate_sim config keys" % path)
    SimConfig.from_dict(data)  # unknown keys / bad values raise ValueError naming them
    return data


def prepare_run_dir(run_dir: str) -> str:
    """Create the run folder; fail early if it is not writable. A folder directly under
    :data:`DEFAULT_ROOT` (the default) also becomes ``DEFAULT_ROOT/latest``."""
    if not run_dir:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        run_dir = os.path.join(DEFAULT_ROOT, stamp)
    run_dir = os.path.abspath(os.path.expanduser(run_dir))
    problem = writable_dir_problem(run_dir)
    if problem:
        raise RunError("run_dir %s is not writable: %s" % (run_dir, problem))
    if os.path.dirname(run_dir) == os.path.abspath(DEFAULT_ROOT):
        update_latest(run_dir)
    return run_dir


def update_latest(run_dir: str):
    """Point ``<parent>/latest`` at ``run_dir`` (best effort, atomic replace)."""
    parent = os.path.dirname(run_dir)
    link = os.path.join(parent, "latest")
    tmp = link + ".tmp%d" % os.getpid()
    try:
        if os.path.lexists(link) and not os.path.islink(link):
            return  # a real folder called latest: leave it alone
        os.symlink(os.path.basename(run_dir), tmp)
        os.replace(tmp, link)
    except OSError:
        if os.path.lexists(tmp):
            os.remove(tmp)


# ----------------------------------------------------------------------------------------------
class RunLogger:
    """progress.csv, TensorBoard scalars, the learning curve, best-actor export and checkpoints."""

    def __init__(self, run_dir: str, cfg: TrainConfig, backend: str, quiet=False):
        self.run_dir, self.cfg, self.backend, self.quiet = run_dir, cfg, backend, quiet
        self.csv_path = os.path.join(run_dir, "progress.csv")
        self._fields: Optional[List[str]] = None
        self.best_key = (-1.0, -math.inf)
        self.last_ckpt = time.monotonic()
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(os.path.join(run_dir, "tb"))
        except Exception as e:  # tensorboard missing: keep training, say so
            print("[train] TensorBoard disabled: %s" % e, file=sys.stderr)
            self.tb = None

    def __call__(self, trainer: Trainer, row: Dict):
        self._write_csv(row)
        if self.tb is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and math.isfinite(v):
                    self.tb.add_scalar(k, v, row["steps"])
            self.tb.flush()
        key = (row["eval_success_pct"], row["eval_return_mean"])
        if key > self.best_key:
            self.best_key = key
            self.export_best(trainer, row)
        if time.monotonic() - self.last_ckpt >= self.cfg.checkpoint_every_s:
            save_checkpoint(self.run_dir, trainer, self.backend)
            self.last_ckpt = time.monotonic()
        plot_learning_curve(self.csv_path, os.path.join(self.run_dir, "learning_curve.png"))
        if not self.quiet:
            self.progress(trainer, row)

    def progress(self, trainer, row):
        total = trainer.cfg.total_steps
        sps = row["steps_per_s"]
        eta = (total - row["steps"]) / sps if sps > 0 else float("inf")
        print("[train] steps %d/%d  %.0f steps/s  ETA %s  eval success %.1f%%  return %.1f  "
              "time to gate %.2f s  (wall %.0f s)"
              % (row["steps"], total, sps, _fmt_eta(eta), row["eval_success_pct"],
                 row["eval_return_mean"], row["eval_time_to_gate_mean_s"], row["wall_s"]), flush=True)

    def _write_csv(self, row):
        new = self._fields is None and not os.path.exists(self.csv_path)
        if self._fields is None:
            if not new:
                with open(self.csv_path) as f:
                    self._fields = next(csv.reader(f), None) or list(row)
            else:
                self._fields = list(row)
        with open(self.csv_path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self._fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)

    def export_best(self, trainer, row):
        from .export import export_actor

        torch.save(trainer.agent.actor.state_dict(), os.path.join(self.run_dir, "actor.pt"))
        meta_cfg = dict(self.cfg.to_dict())
        meta_cfg["backend"] = self.backend
        meta_cfg["evaluation"] = {k: v for k, v in row.items() if k.startswith("eval_")}
        meta_cfg["steps"] = row["steps"]
        # the converter's first use in a process draws from the global generators: keep them out
        # of training, so a seed gives the same run in any process
        py_state, np_state = random.getstate(), np.random.get_state()
        with torch.random.fork_rng(devices=[]), _redirect_fds(os.path.join(self.run_dir, "export.log")):
            export_actor(trainer.agent.actor, os.path.join(self.run_dir, "actor.tflite"), meta_cfg)
        random.setstate(py_state)
        np.random.set_state(np_state)

    def close(self):
        if self.tb is not None:
            self.tb.close()


class _redirect_fds:
    """Send fd 1 and 2 (the converter's progress lines and C++ logs) to a file for a while."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        sys.stdout.flush()
        sys.stderr.flush()
        self.log = open(self.path, "a")
        self.saved = [os.dup(1), os.dup(2)]
        os.dup2(self.log.fileno(), 1)
        os.dup2(self.log.fileno(), 2)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, saved in zip((1, 2), self.saved):
            os.dup2(saved, fd)
            os.close(saved)
        self.log.close()
        return False


def _fmt_eta(seconds):
    if not math.isfinite(seconds):
        return "?"
    return str(datetime.timedelta(seconds=int(max(seconds, 0))))


def plot_learning_curve(csv_path, png_path):
    """Training / evaluation return and evaluation success against steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    steps = np.array([float(r["steps"]) for r in rows])
    get = lambda k: np.array([float(r.get(k) or "nan") for r in rows])  # noqa: E731
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(steps, get("train_return_mean"), label="training episodes (mean return)", color="tab:blue")
    ax.plot(steps, get("eval_return_mean"), label="evaluation (mean return)", color="tab:orange")
    ax.axhline(400, color="grey", lw=0.8, ls=":", label="perfect score ~400")
    ax.set_xlabel("time steps (50 Hz, all drones)")
    ax.set_ylabel("episode return (paper reward)")
    ax2 = ax.twinx()
    ax2.plot(steps, get("eval_success_pct"), color="tab:green", ls="--", label="evaluation success")
    ax2.set_ylabel("success %")
    ax2.set_ylim(-2, 102)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    ax.set_title("TD3 training")
    fig.tight_layout()
    tmp = png_path + ".tmp.png"
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, png_path)


# ----------------------------------------------------------------------------------------------
def save_checkpoint(run_dir, trainer: Trainer, backend):
    path = os.path.join(run_dir, CHECKPOINT)
    tmp = path + ".tmp"
    torch.save({"format": CHECKPOINT_FORMAT, "backend": backend, "trainer": trainer.state_dict()}, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(run_dir):
    path = os.path.join(run_dir, CHECKPOINT)
    if not os.path.isfile(path):
        raise RunError("cannot resume: %s has no %s" % (run_dir, CHECKPOINT))
    try:
        d = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:
        raise RunError("cannot resume: %s is not a readable checkpoint (%s)" % (path, e))
    if not isinstance(d, dict) or d.get("format") != CHECKPOINT_FORMAT or "trainer" not in d:
        raise RunError("cannot resume: %s is not a gate_td3 checkpoint of format %d"
                       % (path, CHECKPOINT_FORMAT))
    return d


def write_config(run_dir, cfg: TrainConfig, backend):
    from gate_sim.config import SimConfig

    sim = SimConfig.from_dict(cfg.sim, base=SimConfig(stochastic=cfg.stochastic))
    doc = {"backend": backend, "train": cfg.to_dict(), "gate_sim": sim.to_dict(),
           "versions": {"torch": str(torch.__version__), "numpy": str(np.__version__),
                        "python": sys.version.split()[0]}}
    with open(os.path.join(run_dir, "config.yaml"), "w") as f:
        yaml.safe_dump(doc, f, sort_keys=False)


# ----------------------------------------------------------------------------------------------
def run(args) -> int:
    from .backends import make_backend

    if args.resume:
        run_dir = os.path.abspath(os.path.expanduser(args.resume))
        ck = load_checkpoint(run_dir)
        try:
            saved = ck["trainer"]["config"]
            cfg = apply_overrides(TrainConfig(**{k: v for k, v in saved.items()}), _parse_sets(args.set))
        except (KeyError, TypeError, AttributeError, ValueError) as e:
            raise RunError("cannot resume %s: its config does not fit this version (%s)" % (run_dir, e))
        if args.steps is not None:
            cfg = cfg.replace(total_steps=args.steps)
        backend = ck.get("backend", args.backend)
        prepare_run_dir(run_dir)
    else:
        cfg = resolve_config(args)
        backend = args.backend
        run_dir = prepare_run_dir(args.run_dir)
        ck = None
    if backend == "ros" and cfg.num_envs != 1:
        print("[train] ros backend flies one drone through the bridge: num_envs %d -> 1" % cfg.num_envs)
        cfg = cfg.replace(num_envs=1)
    env = make_backend(backend, cfg)
    trainer = Trainer(cfg, env)
    if ck is not None:
        try:
            trainer.load_state_dict(ck["trainer"])
        except (KeyError, RuntimeError, ValueError, TypeError) as e:
            if hasattr(env, "close"):
                env.close()
            raise RunError("cannot resume %s: checkpoint does not match this trainer (%s)" % (run_dir, e))
    # only now that the checkpoint (if any) is known good: config file and loggers
    write_config(run_dir, cfg, backend)
    logger = RunLogger(run_dir, cfg, backend)
    trainer.callbacks.append(logger)
    if ck is not None:
        if trainer.history:  # the exported actor is the best of the whole run
            logger.best_key = max((r.get("eval_success_pct", -1.0), r.get("eval_return_mean", -math.inf))
                                  for r in trainer.history)
        print("[train] resumed %s at %d steps" % (run_dir, trainer.steps))
    print("[train] run folder %s  preset %s  backend %s  drones %d  steps %d"
          % (run_dir, args.preset if not args.resume else "(resumed)", backend, cfg.num_envs, cfg.total_steps),
          flush=True)

    stop_flag = {"stop": False}
    deadline = time.monotonic() + args.minutes * 60.0 if args.minutes > 0 else None

    def _on_signal(signum, frame):
        stop_flag["stop"] = True

    old = signal.signal(signal.SIGINT, _on_signal)
    status = 0
    try:
        trainer.train(stop=lambda: stop_flag["stop"] or (deadline is not None and time.monotonic() > deadline))
        save_checkpoint(run_dir, trainer, backend)
    except TrainingDiverged as e:
        print("[train] training stopped: %s. The last good checkpoint and the best exported actor "
              "in %s are kept." % (e, run_dir), file=sys.stderr)
        status = 3
    except TimeoutError:  # the node stopped answering: keep what was learnt, then report
        save_checkpoint(run_dir, trainer, backend)
        print("[train] checkpoint saved in %s; resume with --resume %s" % (run_dir, run_dir), file=sys.stderr)
        raise
    finally:
        signal.signal(signal.SIGINT, old)
        logger.close()
        if hasattr(env, "close"):
            env.close()
    summary = {
        "steps": trainer.steps, "wall_s": trainer.elapsed_s, "updates": trainer.agent.updates,
        "best_eval_success_pct": trainer.best_success,
        "first_reached_target_s": trainer.first_solved_s, "target_success": cfg.target_success,
        "last_eval": trainer.history[-1] if trainer.history else None,
    }
    with open(os.path.join(run_dir, "summary.json"), "w") as f:
        json.dump(_finite_or_none(summary), f, indent=2)
    print("[train] done: %d steps in %.0f s, best eval success %.1f%%%s"
          % (trainer.steps, trainer.elapsed_s, trainer.best_success,
             "" if trainer.first_solved_s is None else
             ", first reached %.0f%% after %.0f s" % (100 * cfg.target_success, trainer.first_solved_s)))
    print("artifacts: %s" % run_dir, flush=True)
    return status


def _finite_or_none(obj):
    """JSON-safe copy: NaN/inf become null, numpy scalars plain numbers."""
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def main(argv=None):
    if argv is None:
        argv = command_line_args()
    args = parse_args(argv)
    try:
        return run(args)
    except (RunError, ValueError) as e:
        print("train: error: %s" % e, file=sys.stderr)
        return 2
    except TimeoutError as e:  # gate_td3.bridge_env.BridgeTimeout: the gate_sim node is not answering
        print("train: error: %s" % e, file=sys.stderr)
        return 4


if __name__ == "__main__":
    sys.exit(main())
