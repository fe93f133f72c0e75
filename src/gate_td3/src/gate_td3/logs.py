"""The trainer's per-evaluation outputs: console line, progress.csv, TensorBoard, learning curve,
best-actor export and periodic checkpoints (:class:`RunLogger`); fd redirection for the converter.

File layout of a run folder: docs/training.md.
"""
from __future__ import annotations

import csv
import datetime
import math
import os
import random
import shutil
import sys
import time
from typing import Dict, List, Optional

import numpy as np
import torch

from .checkpoints import save_checkpoint
from .selection import Selector


class redirect_fds:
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


#: The console line and the learning curve of each task kind (gate_td3.rollouts.Task.kind): the
#: evaluation's part of the line (a row's keys), the curve's reward, its ``eval_success_pct``
#: label, the return of a perfect episode (a dotted line; None: none) and the title.
FORMATS = {
    "gate": dict(line="eval success %(eval_success_pct).1f%%  return %(eval_return_mean).1f  "
                      "time to gate %(eval_time_to_gate_mean_s).2f s",
                 reward="paper reward", success="success", perfect=400, title="TD3 training"),
    "course": dict(line="eval completion %(eval_completion_pct).1f%%  gates passed "
                        "%(eval_gates_passed_mean).2f  lap time %(eval_lap_time_mean_s).2f s  "
                        "return %(eval_return_mean).1f",
                   reward="course reward", success="completion", perfect=None,
                   title="TD3 training on race courses"),
}


def _fmt_eta(seconds):
    if not math.isfinite(seconds):
        return "?"
    return str(datetime.timedelta(seconds=int(max(seconds, 0))))


class RunLogger:
    """Trainer callback: progress.csv, TensorBoard scalars, the learning curve, best-actor export
    (``cfg.select_by``, :class:`gate_td3.selection.Selector`) and checkpoints every
    ``checkpoint_every_s``."""

    def __init__(self, run_dir: str, cfg, backend: str, quiet=False):
        self.run_dir, self.cfg, self.backend, self.quiet = run_dir, cfg, backend, quiet
        self.csv_path = os.path.join(run_dir, "progress.csv")
        self._fields: Optional[List[str]] = None
        self.selector = Selector(getattr(cfg, "select_by", "time"))
        self.kind = cfg.task().kind
        self.last_ckpt = time.monotonic()
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(os.path.join(run_dir, "tb"))
        except Exception as e:  # tensorboard missing: keep training, say so
            print("[train] TensorBoard disabled: %s" % e, file=sys.stderr)
            self.tb = None

    def __call__(self, trainer, row: Dict):
        self._write_csv(row)
        if self.tb is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and math.isfinite(v):
                    self.tb.add_scalar(k, v, row["steps"])
            self.tb.flush()
        before = self.selector.best
        if self.selector.offer(row):
            self._export_or_keep(trainer, row, before)
        self.snapshot(row)
        if time.monotonic() - self.last_ckpt >= self.cfg.checkpoint_every_s:
            save_checkpoint(self.run_dir, trainer, self.backend)
            self.last_ckpt = time.monotonic()
        plot_learning_curve(self.csv_path, os.path.join(self.run_dir, "learning_curve.png"),
                            self.kind)
        if not self.quiet:
            self.progress(trainer, row)

    def progress(self, trainer, row):
        total = trainer.cfg.total_steps
        sps = row["steps_per_s"]
        eta = (total - row["steps"]) / sps if sps > 0 else float("inf")
        print("[train] steps %d/%d  %.0f steps/s  ETA %s  %s  (wall %.0f s)"
              % (row["steps"], total, sps, _fmt_eta(eta), FORMATS[self.kind]["line"] % row,
                 row["wall_s"]), flush=True)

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

    def snapshot(self, row):
        """For each ``snapshot_minutes`` m not yet passed (``row["wall_s"]`` <= 60 m): copy the
        exported actor (``actor.pt``, ``actor.tflite``, ``actor.json``) into ``at_<m>min/``, so
        that folder holds the actor the run would have exported had it stopped at m minutes."""
        src = [os.path.join(self.run_dir, n) for n in ("actor.pt", "actor.tflite", "actor.json")]
        if not all(os.path.isfile(p) for p in src):
            return
        for m in self.cfg.snapshot_minutes:
            if row["wall_s"] <= 60.0 * float(m):
                out = os.path.join(self.run_dir, "at_%gmin" % float(m))
                os.makedirs(out, exist_ok=True)
                for p in src:
                    shutil.copy2(p, os.path.join(out, os.path.basename(p)))

    def _export_or_keep(self, trainer, row, before):
        """:meth:`export_best`; if its check fails (ExportError), training goes on with the
        actor exported before still the exported one (its files untouched, the selection back
        to its row; the row is marked ``export_failed`` so a resume's replay skips it), and the
        error is printed."""
        from .export import ExportError

        try:
            self.export_best(trainer, row)
        except ExportError as e:
            self.selector.best = before
            row["export_failed"] = True
            print("[train] warning: the actor at %d steps was not exported: %s; the exported "
                  "actor is still %s" % (row["steps"], e, "none" if before is None else
                                         "the one at %d steps" % before["steps"]),
                  file=sys.stderr, flush=True)

    def export_best(self, trainer, row):
        """``actor.tflite`` and ``actor.json`` of the current actor (checked against torch by
        :func:`gate_td3.export.export_actor`), then ``actor.pt``: the three change together or
        not at all (ExportError)."""
        from .export import export_actor

        meta_cfg = dict(self.cfg.to_dict())
        meta_cfg["backend"] = self.backend
        meta_cfg["evaluation"] = {k: v for k, v in row.items() if k.startswith("eval_")}
        meta_cfg["steps"] = row["steps"]
        # the converter's first use in a process draws from the global generators: keep them out
        # of training, so a seed gives the same run in any process
        py_state, np_state = random.getstate(), np.random.get_state()
        with torch.random.fork_rng(devices=[]), \
                redirect_fds(os.path.join(self.run_dir, "export.log")):
            try:
                export_actor(trainer.agent.actor, os.path.join(self.run_dir, "actor.tflite"),
                             meta_cfg)
            finally:
                random.setstate(py_state)
                np.random.set_state(np_state)
        torch.save(trainer.agent.actor.state_dict(), os.path.join(self.run_dir, "actor.pt"))

    def close(self):
        if self.tb is not None:
            self.tb.close()


def plot_learning_curve(csv_path, png_path, kind="gate"):
    """Training / evaluation return and evaluation success (on a course: completion) against
    steps (the paper's plot); ``kind``: the task's (:data:`FORMATS`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    steps = np.array([float(r["steps"]) for r in rows])

    def get(k):
        return np.array([float(r.get(k) or "nan") for r in rows])

    fmt = FORMATS[kind]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(steps, get("train_return_mean"), label="training episodes (mean return)",
            color="tab:blue")
    ax.plot(steps, get("eval_return_mean"), label="evaluation (mean return)", color="tab:orange")
    if fmt["perfect"] is not None:
        ax.axhline(fmt["perfect"], color="grey", lw=0.8, ls=":",
                   label="perfect score ~%d" % fmt["perfect"])
    ax.set_xlabel("time steps (50 Hz, all drones)")
    ax.set_ylabel("episode return (%s)" % fmt["reward"])
    ax2 = ax.twinx()
    ax2.plot(steps, get("eval_success_pct"), color="tab:green", ls="--",
             label="evaluation %s" % fmt["success"])
    ax2.set_ylabel("%s %%" % fmt["success"])
    ax2.set_ylim(-2, 102)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    ax.set_title(fmt["title"])
    fig.tight_layout()
    tmp = png_path + ".tmp.png"
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, png_path)
