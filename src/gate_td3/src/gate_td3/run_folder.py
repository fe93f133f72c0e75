"""The training run folder: location, ``latest`` link, writable check, config.yaml, summary.json.

What a run folder holds: docs/training.md. The checkpoint is :mod:`gate_td3.checkpoints`, the
per-evaluation files :mod:`gate_td3.logs`.
"""
from __future__ import annotations

import datetime
import json
import math
import os
import sys
from typing import Optional

import numpy as np

#: Parent of the default run folders (``<DEFAULT_ROOT>/<timestamp>``, ``<DEFAULT_ROOT>/latest``).
DEFAULT_ROOT = os.path.join(os.path.expanduser("~"), ".ros", "gate_td3")


class RunError(RuntimeError):
    """A problem with the run folder, its checkpoint or the arguments; printed without a trace."""


def writable_dir_problem(path: str) -> Optional[str]:
    """Create ``path`` if needed and write a probe file there: None if that works, else why not."""
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".write_test")
        with open(probe, "w") as f:
            f.write("ok")
        os.remove(probe)
    except OSError as e:
        return str(e)
    return None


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


def write_config(run_dir, cfg, backend):
    """``config.yaml``: backend, the training config, the resolved simulator config, versions."""
    import torch
    import yaml

    from .backends import sim_config

    doc = {"backend": backend, "train": cfg.to_dict(), "gate_sim": sim_config(cfg).to_dict(),
           "versions": {"torch": str(torch.__version__), "numpy": str(np.__version__),
                        "python": sys.version.split()[0]}}
    with open(os.path.join(run_dir, "config.yaml"), "w") as f:
        yaml.safe_dump(doc, f, sort_keys=False)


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


def write_summary(run_dir, summary):
    """``summary.json`` (NaN and inf written as null)."""
    with open(os.path.join(run_dir, "summary.json"), "w") as f:
        json.dump(_finite_or_none(summary), f, indent=2)
