"""The run folder's ``checkpoint.pt``: learner, optimisers, replay buffer and counters (resume)."""
from __future__ import annotations

import os

import torch

from .run_folder import RunError

CHECKPOINT = "checkpoint.pt"
CHECKPOINT_FORMAT = 1


def save_checkpoint(run_dir, trainer, backend):
    """Write ``trainer.state_dict()`` atomically; returns the path."""
    path = os.path.join(run_dir, CHECKPOINT)
    tmp = path + ".tmp"
    torch.save({"format": CHECKPOINT_FORMAT, "backend": backend, "trainer": trainer.state_dict()},
               tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(run_dir):
    """The checkpoint dict of ``run_dir``; :class:`RunError` if missing, unreadable or foreign."""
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
