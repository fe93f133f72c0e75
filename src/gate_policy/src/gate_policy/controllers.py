"""The one controller loader: ``"pd"`` or an exported ``actor.tflite`` -> :class:`Controller`.

Used by the flight node, replay and (extended with ``actor.pt`` by :mod:`gate_td3.controllers`)
the evaluator. Also the one reader of ``actor.json``'s ``training_config.action_repeat`` and of
its observation layout (:func:`layout_from_metadata`); :func:`adapt_observation` turns a course
observation (8, 12 or 16 values) into the one a controller takes, so 8-input actors fly courses
gate by gate, 12-input actors fly the single gate and 16-input observations serve 12- and 8-input
actors. A 16-input actor (``"gate+next+passed"``: the passed gate too) needs a course's 16 values;
nothing is made up for it. numpy only (Python 3.8, the vehicle); no torch.
"""
from __future__ import annotations

import logging
import os
import warnings

import numpy as np

from gate_sim.core import spec
from gate_sim.core.course_file import VIRTUAL_GATE_DISTANCE_M
from gate_sim.core.course_obs import OBS_LAYOUTS

from .tflite_policy import PolicyLoadError

_log = logging.getLogger(__name__)

#: Controller kinds this module loads (gate_td3 adds "torch").
KINDS = ("tflite", "pd", "racer")


class ControllerError(ValueError):
    """A controller spec or PD gains that cannot be used (not a file problem)."""


def action_repeat_from_metadata(metadata, source="actor.json"):
    """``training_config.action_repeat`` of an actor.json dict: setpoint periods per decision.

    A missing field (older exports, ``export --random``) means 1, with a warning naming
    ``source``; a malformed value (not an integer >= 1) raises ValueError.
    """
    cfg = (metadata or {}).get("training_config")
    if cfg is not None and not isinstance(cfg, dict):
        raise ValueError("%s: training_config must be a mapping, got %r" % (source, cfg))
    if not cfg or "action_repeat" not in cfg:
        msg = "%s has no training_config.action_repeat; using 1 (one decision per period)" % source
        warnings.warn(msg, stacklevel=2)
        _log.warning(msg)
        return 1
    return check_action_repeat(cfg["action_repeat"], "%s: training_config.action_repeat" % source)


def check_action_repeat(value, where):
    """``value`` as an int >= 1 (an integral float is accepted), else ValueError naming
    ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value \
            or int(value) < 1:
        raise ValueError("%s must be an integer >= 1, got %r" % (where, value))
    return int(value)


#: The next-gate pose ``[x, y, z, yaw]`` a 12-input actor sees on the single gate (no course):
#: the virtual gate straight beyond it (gate_sim.course.VIRTUAL_GATE_DISTANCE_M), m and rad.
SINGLE_GATE_NEXT = (VIRTUAL_GATE_DISTANCE_M, 0.0, 0.0, 0.0)


def layout_dim(layout):
    """Number of inputs of observation layout ``layout`` (ValueError naming an unknown one)."""
    if layout not in OBS_LAYOUTS:
        raise ValueError("observation layout must be one of %s, got %r"
                         % (", ".join(sorted(OBS_LAYOUTS)), layout))
    return len(OBS_LAYOUTS[layout])


def layout_for_dim(dim):
    """The observation layout with ``dim`` inputs (8: ``"gate"``, 12: ``"gate+next"``, 16:
    ``"gate+next+passed"``)."""
    by_dim = {len(v): k for k, v in OBS_LAYOUTS.items()}
    if dim not in by_dim:
        raise ValueError("no observation layout has %r inputs (known: %s)"
                         % (dim, ", ".join("%s %d" % (k, len(v))
                                           for k, v in sorted(OBS_LAYOUTS.items()))))
    return by_dim[dim]


def adapt_observation(obs, layout):
    """The observation a controller of ``layout`` takes, from a course or single-gate one.

    ``obs``: (..., 8) (the paper's gate-frame state; on the single gate), (..., 12) (a course
    observation, ``"gate+next"``) or (..., 16) (``"gate+next+passed"``). A smaller layout takes
    the first values (an 8-input actor flies a course gate by gate; a 12-input one drops the
    passed gate); ``"gate+next"`` appends :data:`SINGLE_GATE_NEXT` to an 8-value one. Returns the
    input unchanged when it already fits.

    :raises ValueError: an unknown layout, an observation of another size, or a 16-input
        controller given 8 or 12 values (the passed gate is the course's: only a
        ``"gate+next+passed"`` observation has it).
    """
    dim = layout_dim(layout)
    a = np.asarray(obs)
    n = a.shape[-1] if a.ndim else 0
    if n == dim:
        return a
    if n in (12, 16) and dim < n:
        return a[..., :dim]
    if n == 8 and dim == 12:
        nxt = np.broadcast_to(np.asarray(SINGLE_GATE_NEXT, dtype=a.dtype), a.shape[:-1] + (4,))
        return np.concatenate([a, nxt], axis=-1)
    if dim == 16 and n in (8, 12):
        raise ValueError(
            "observation has %d values; a 16-input controller (%r) needs a \"gate+next+passed\" "
            "observation: the course's passed gate (its tables, CourseBatch.pas), which %s"
            % (n, layout, "the single gate's 8 values do not have (fly it on a course)" if n == 8
               else "a \"gate+next\" observation does not carry"))
    raise ValueError("observation has %d values; a %r controller takes %d (from 8, 12 or 16)"
                     % (n, layout, dim))


def layout_from_metadata(metadata, source="actor.json"):
    """Observation layout of an actor.json dict: ``input.layout``, checked against
    ``input.names`` and ``input.shape`` where present; a file without ``layout`` is ``"gate"``
    when it declares 8 inputs (older exports), ``"gate+next"`` for 12, ``"gate+next+passed"`` for
    16.

    :raises ValueError: an unknown layout, or names / shape that do not match it (named).
    """
    entry = (metadata or {}).get("input")
    if not isinstance(entry, dict):
        raise ValueError("%s has no 'input' entry" % source)
    shape = entry.get("shape")
    dim = shape[-1] if isinstance(shape, list) and shape else None
    layout = entry.get("layout")
    if layout is None:
        try:
            layout = layout_for_dim(dim)
        except ValueError:
            raise ValueError("%s: input.shape %r has no known observation layout" % (source, shape))
    if layout not in OBS_LAYOUTS:
        raise ValueError("%s: input.layout must be one of %s, got %r"
                         % (source, ", ".join(sorted(OBS_LAYOUTS)), layout))
    want = list(OBS_LAYOUTS[layout])
    if dim is not None and dim != len(want):
        raise ValueError("%s: input.layout %r has %d inputs but input.shape is %r"
                         % (source, layout, len(want), shape))
    names = entry.get("names")
    if names is not None and list(names) != want:
        raise ValueError("%s: input.names %r do not match input.layout %r (%s)"
                         % (source, names, layout, want))
    return layout


class Controller(object):
    """A loaded controller: ``controller(obs) -> (4,)`` normalised action in [-1, 1].

    ``obs`` may be 8, 12 or 16 values (single gate or course); it is adapted to the controller's
    layout (:func:`adapt_observation`; a 16-input controller takes only 16).

    :ivar label: name for logs and tables. :ivar kind: ``"tflite"``, ``"pd"`` (or ``"torch"``).
    :ivar action_repeat: setpoint periods each decision is held (the trained value).
    :ivar info: extra facts (sha256, runtime, gains, where action_repeat came from).
    :ivar batched: True when ``policy`` accepts (N, D) at once.
    :ivar layout: the observation layout ``policy`` takes (``"gate"``: 8, ``"gate+next"``: 12,
        ``"gate+next+passed"``: 16).
    """

    def __init__(self, label, kind, policy, action_repeat=1, info=None, batched=False,
                 layout="gate"):
        repeat = int(action_repeat)
        if repeat < 1 or repeat != action_repeat:
            raise ControllerError("%s: action_repeat must be an integer >= 1, got %r"
                                  % (label, action_repeat))
        try:
            self.obs_dim = layout_dim(layout)
        except ValueError as e:
            raise ControllerError("%s: %s" % (label, e))
        self.label, self.kind, self.policy = label, kind, policy
        self.action_repeat = repeat
        self.info = dict(info or {})
        self.batched = bool(batched)
        self.layout = layout

    def __call__(self, obs):
        return self.policy(adapt_observation(obs, self.layout))

    def act_batch(self, obs):
        """(N, 8, 12 or 16) observations -> (N, 4) actions (one call per row where not batched)."""
        obs = adapt_observation(np.asarray(obs, dtype=np.float32), self.layout)
        if self.batched:
            return np.asarray(self.policy(obs), dtype=np.float64)
        out = np.empty((obs.shape[0], spec.ACTION_DIM))
        for i in range(obs.shape[0]):
            out[i] = self.policy(obs[i])
        return out

    def describe(self):
        extra = ", ".join("%s %s" % kv for kv in sorted(self.info.items()) if kv[0] != "gains")
        return "%s [%s, action_repeat %d, %d inputs%s]" % (
            self.label, self.kind, self.action_repeat, self.obs_dim, ", " + extra if extra else "")


def load_pd(gains=None, label="pd", action_repeat=1):
    """The PD baseline; ``gains``: None (defaults), a mapping, or a YAML path
    (:meth:`gate_policy.pd.PDGains.from_yaml`). Bad gains raise :class:`ControllerError`."""
    from .pd import PDController, PDGains

    try:
        if gains is None or gains == {}:
            g = PDGains()
        elif isinstance(gains, dict):
            g = PDGains.from_dict(gains)
        else:
            if not os.path.isfile(str(gains)):
                raise ControllerError("PD gains file not found: %s" % gains)
            g = PDGains.from_yaml(str(gains))
    except (TypeError, ValueError) as e:
        if isinstance(e, ControllerError):
            raise
        raise ControllerError("PD gains: %s" % e)
    return Controller(label, "pd", PDController(g), action_repeat, {"gains": g.to_dict()},
                      batched=True)


def load_racer(gains=None, label="racer", action_repeat=1):
    """The course racer (:class:`gate_policy.racer.Racer`, 16 inputs ``gate+next+passed``);
    ``gains``: None (defaults) or a mapping. Bad gains raise :class:`ControllerError`."""
    from .racer import RACER_LAYOUT, Racer, RacerGains

    try:
        g = RacerGains() if not gains else RacerGains.from_dict(dict(gains))
    except (TypeError, ValueError) as e:
        raise ControllerError("racer gains: %s" % e)
    return Controller(label, "racer", Racer(g), action_repeat, {"gains": g.to_dict()},
                      batched=True, layout=RACER_LAYOUT)


def load_tflite(path, label=None, action_repeat=None):
    """An exported actor through :class:`gate_policy.tflite_policy.TFLitePolicy`.

    ``action_repeat`` None: from its actor.json. Refuses an actor exported with another action
    scale than :data:`gate_sim.core.spec.ACTION_SCALE`.
    :raises PolicyLoadError: missing, corrupt or mismatched files.
    """
    from .tflite_policy import TFLitePolicy

    policy = TFLitePolicy(path)
    if action_repeat is None:
        try:
            action_repeat = action_repeat_from_metadata(policy.metadata, policy.path_json)
        except ValueError as e:
            raise PolicyLoadError(str(e))
    if not np.allclose(policy.action_scale, spec.ACTION_SCALE):
        raise PolicyLoadError("policy %s was exported with action_scale %s, this workspace flies "
                              "%s" % (policy.path, policy.action_scale.tolist(),
                                      spec.ACTION_SCALE.tolist()))
    try:
        layout = layout_from_metadata(policy.metadata, policy.path_json)
    except ValueError as e:
        raise PolicyLoadError(str(e))
    info = {"sha256": policy.sha256[:12], "interpreter": policy.interpreter_module}
    return Controller(label or policy.path, "tflite", policy, action_repeat, info, layout=layout)


def load_controller(spec_str, pd_gains=None, action_repeat=None, label=None):
    """``"pd"``, ``"racer"`` (16 inputs: courses only) or a ``*.tflite`` path ->
    :class:`Controller`.

    :param action_repeat: None: the trained value (actor.json; 1 for PD).
    :raises ControllerError: an unknown spec or bad PD gains.
    :raises PolicyLoadError: a missing or corrupt policy file.
    """
    s = str(spec_str).strip()
    if s.lower() == "pd":
        return load_pd(pd_gains, label=label or "pd", action_repeat=action_repeat or 1)
    if s.lower() == "racer":
        return load_racer(None, label=label or "racer", action_repeat=action_repeat or 1)
    if os.path.splitext(s)[1].lower() != ".tflite":
        raise ControllerError("unknown controller %r: expected 'pd', 'racer' or an actor .tflite "
                              "file" % s)
    path = os.path.abspath(os.path.expanduser(s))
    if not os.path.isfile(path):
        raise PolicyLoadError("policy file not found: %s" % path)
    return load_tflite(path, label=label, action_repeat=action_repeat)
