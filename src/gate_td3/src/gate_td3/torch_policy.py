"""The torch actor as a controller: gate_policy's load_controller plus the trainer's ``actor.pt``.

``*.pt`` is an :class:`gate_td3.networks.Actor` state_dict as the trainer saves it, run as one
batched torch forward (kind ``"torch"``); its action repeat comes from the sibling
``config.yaml`` (``train.action_repeat``), else the sibling ``actor.json``, else 1 with a warning.
Its observation size (8, or 12 or 16 on a course) is the ``obs_dim`` of a ``{"actor": ...,
"obs_dim": N}`` file, else read off ``l1.weight``, else 8.
``"pd"`` and ``*.tflite`` go to gate_policy's loader. Used by the evaluator (docs/evaluation.md).
"""
from __future__ import annotations

import logging
import os
import warnings

import numpy as np

from gate_policy import controllers as base
from gate_policy.controllers import (
    Controller,
    ControllerError,
    PolicyLoadError,
    check_action_repeat,
)
from gate_sim.core import spec

_log = logging.getLogger(__name__)

#: Controller kinds of :func:`load_controller`.
KINDS = base.KINDS + ("torch",)

__all__ = ["KINDS", "Controller", "ControllerError", "PolicyLoadError", "load_controller",
           "load_torch", "action_repeat_from_run_config"]


def action_repeat_from_run_config(path_yaml):
    """``train.action_repeat`` of a run folder's ``config.yaml``; None if the file or the key is
    not there or the file cannot be read. A present but malformed value raises ValueError."""
    import yaml

    try:
        with open(path_yaml) as f:
            doc = yaml.safe_load(f)
    except (OSError, yaml.YAMLError):
        return None
    train = doc.get("train") if isinstance(doc, dict) else None
    if not isinstance(train, dict) or train.get("action_repeat") is None:
        return None
    return check_action_repeat(train["action_repeat"], "%s: train.action_repeat" % path_yaml)


def _action_repeat_beside(path):
    """(action repeat, source) for an actor.pt: config.yaml, then actor.json, then 1."""
    import json

    folder = os.path.dirname(os.path.abspath(path))
    repeat = action_repeat_from_run_config(os.path.join(folder, "config.yaml"))
    if repeat is not None:
        return repeat, "config.yaml"
    path_json = os.path.splitext(os.path.abspath(path))[0] + ".json"
    if os.path.isfile(path_json):
        try:
            with open(path_json) as f:
                meta = json.load(f)
        except (OSError, ValueError) as e:
            raise ValueError("%s is not readable JSON: %s" % (path_json, e))
        if not isinstance(meta, dict):
            raise ValueError("%s: expected a JSON object" % path_json)
        return base.action_repeat_from_metadata(meta, path_json), "actor.json"
    msg = "%s has no config.yaml or actor.json beside it; using action_repeat 1" % path
    warnings.warn(msg, stacklevel=3)
    _log.warning(msg)
    return 1, "default"


def load_torch(path, label=None, action_repeat=None):
    """An ``actor.pt`` (an Actor state_dict, or a dict holding one under ``"actor"``).

    :raises PolicyLoadError: a missing, unreadable or non-Actor file, or a malformed
        action_repeat beside it.
    """
    import torch

    from .networks import HIDDEN, OBS_DIMS, Actor, check_obs_dim

    if not os.path.isfile(path):
        raise PolicyLoadError("policy file not found: %s" % path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle / zip errors of a corrupt or foreign file
        raise PolicyLoadError("%s is not a readable torch file: %s"
                              % (path, str(e).splitlines()[0] if str(e) else e))
    obs_dim = None  # recorded beside the weights, else read off them, else 8
    if isinstance(state, dict) and "actor" in state and isinstance(state["actor"], dict):
        obs_dim = state.get("obs_dim")
        state = state["actor"]
    if not isinstance(state, dict):
        raise PolicyLoadError("%s does not hold an Actor state_dict (got %s)"
                              % (path, type(state).__name__))
    weight, weight2 = state.get("l1.weight"), state.get("l2.weight")
    if obs_dim is None and hasattr(weight, "shape") and len(weight.shape) == 2:
        obs_dim = int(weight.shape[1])
    hidden = HIDDEN  # the layer widths read off the weights (TrainConfig.actor_hidden)
    if all(hasattr(w, "shape") and len(w.shape) == 2 for w in (weight, weight2)):
        hidden = (int(weight.shape[0]), int(weight2.shape[0]))
    try:
        actor = Actor(check_obs_dim(spec.STATE_DIM if obs_dim is None else obs_dim),
                      hidden=hidden)
        actor.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError, ValueError) as e:
        raise PolicyLoadError("%s is not an %s-%d-%d-4 Actor state_dict: %s"
                              % (path, obs_dim if obs_dim in OBS_DIMS else spec.STATE_DIM,
                                 hidden[0], hidden[1], str(e).splitlines()[0]))
    actor.eval()
    if action_repeat is None:
        try:
            action_repeat, source = _action_repeat_beside(path)
        except ValueError as e:
            raise PolicyLoadError(str(e))
    else:
        source = "argument"

    def act(obs):
        with torch.no_grad():
            out = actor(torch.as_tensor(np.asarray(obs, dtype=np.float32)))
        return out.numpy().astype(np.float64)

    return Controller(label or path, "torch", act, action_repeat, {"action_repeat_from": source},
                      batched=True, layout=base.layout_for_dim(actor.obs_dim))


def load_controller(spec_str, pd_gains=None, action_repeat=None, label=None):
    """``"pd"``, ``"racer"``, a ``*.tflite`` or a ``*.pt`` path -> :class:`Controller` (label:
    the spec as given).

    :raises ControllerError: an unknown spec or bad PD gains.
    :raises PolicyLoadError: a missing or corrupt policy file.
    """
    s = str(spec_str).strip()
    ext = os.path.splitext(s)[1].lower()
    if s.lower() not in ("pd", "racer") and ext not in (".tflite", ".pt"):
        raise ControllerError("unknown policy %r: expected a .tflite file, an actor .pt file, "
                              "'pd' or 'racer'" % s)
    if ext == ".pt":
        path = os.path.expanduser(s)
        if not os.path.isfile(path):
            raise PolicyLoadError("policy file not found: %s" % os.path.abspath(path))
        return load_torch(path, label=label or s, action_repeat=action_repeat)
    ctl = base.load_controller(s, pd_gains=pd_gains, action_repeat=action_repeat,
                               label=label or (None if s.lower() in ("pd", "racer") else s))
    if ctl.kind == "tflite":  # the evaluator's summary.json records the full digest
        ctl.info["sha256"] = ctl.policy.sha256
    return ctl
