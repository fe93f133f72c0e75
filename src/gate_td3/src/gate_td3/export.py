"""Export the trained actor to TFLite (litert-torch), verified, with its ``actor.json`` beside it.

The model's contract (raw float32 [1, D] observation in, D = the actor's ``obs_dim``: 8, the
paper's gate-frame state, 12 on a course, 16 with the passed gate; [1, 4] normalised action out,
before ``spec.ACTION_SCALE``) is :mod:`gate_td3.networks`; ``actor.json`` names the inputs
(``input.layout``, ``input.names``, ``input.shape``); the vehicle loads it with
:class:`gate_policy.tflite_policy.TFLitePolicy`. An export is checked against torch before it is
moved into place, so a failed one never leaves a file at the target.
``python -m gate_td3.export --random --out actor.tflite`` exports a fresh actor (tests, benches).
"""
from __future__ import annotations

import argparse
import copy
import datetime
import hashlib
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np
import torch

from gate_sim.core import spec
from gate_sim.core.course_obs import OBS_LAYOUTS, OBS_UNITS

from .networks import OBS_DIMS

#: Default maximum absolute difference between the TFLite and torch actors (normalised actions,
#: so 2e-4 m/s at most). Both run float32 with different kernels (XNNPACK / torch), whose
#: summation orders differ: over the whole check range a trained 400-300 actor's outputs differ
#: by up to ~1e-5 (1.006e-5 seen on 2026-12-18, which failed the earlier 1e-5), while a wrong
#: conversion (a layer, an activation, the weights) is off by 1e-2 or more.
DEFAULT_TOL = 1e-4
#: Default number of random observations of the export check.
DEFAULT_N_CHECK = 1000
#: Identifies the metadata layout for readers.
METADATA_FORMAT = "gate_td3.actor/1"


class ExportError(RuntimeError):
    """The conversion failed, or the converted model does not match the torch actor."""


def metadata_path(out_path):
    """``dir/actor.tflite`` -> ``dir/actor.json`` (same rule as the flight-side loader)."""
    return os.path.splitext(os.fspath(out_path))[0] + ".json"


#: Box of the export check's next-gate pose (12-input actors): x, y, z (m) and yaw (rad) of the
#: next gate in the current gate's frame, a superset of what a course gives (gates 3-6 m apart).
NEXT_GATE_CHECK_LOW = np.array([-8.0, -8.0, -3.0, -np.pi])
NEXT_GATE_CHECK_HIGH = np.array([8.0, 8.0, 3.0, np.pi])
#: Box of the export check's passed-gate values (16-input actors): the drone's x, y, z (m) in the
#: passed gate's frame and that gate's yaw (rad) in the target's, a superset of what a course gives
#: (PD on random:5: x -7.4 .. 12 m, y +- 7.2 m, z +- 1.1 m, yaw +- 3.1 rad).
PASSED_GATE_CHECK_LOW = np.array([-10.0, -10.0, -3.0, -np.pi])
PASSED_GATE_CHECK_HIGH = np.array([16.0, 10.0, 3.0, np.pi])


def layout_of(obs_dim):
    """The observation layout name (gate_sim.course.OBS_LAYOUTS) with ``obs_dim`` inputs (8:
    ``"gate"``, 12: ``"gate+next"``, 16: ``"gate+next+passed"``)."""
    for name, names in OBS_LAYOUTS.items():
        if len(names) == obs_dim:
            return name
    raise ValueError("no observation layout has %r inputs (known: %s)" % (
        obs_dim, ", ".join("%s %d" % (k, len(v)) for k, v in OBS_LAYOUTS.items())))


def check_observation_range(obs_dim=spec.STATE_DIM):
    """(low, high) float32 (obs_dim,) box of the export check's observations.

    Positions within :data:`gate_sim.core.spec.BOUNDS_M`, yaw within [-pi, pi], linear and yaw rates
    within twice the command limits (:data:`gate_sim.core.spec.ACTION_SCALE`), the same velocity
    range as the simulator's observation space: a superset of what a flight sees. For 12 and 16
    inputs the next gate's pose within :data:`NEXT_GATE_CHECK_LOW` / ``_HIGH`` follows, for 16
    then the passed gate's values within :data:`PASSED_GATE_CHECK_LOW` / ``_HIGH``.
    """
    high_v = 2.0 * spec.ACTION_SCALE
    low = np.concatenate([spec.BOUNDS_M[:, 0], [-np.pi], -high_v])
    high = np.concatenate([spec.BOUNDS_M[:, 1], [np.pi], high_v])
    layout = layout_of(obs_dim)
    if layout != "gate":
        low, high = np.r_[low, NEXT_GATE_CHECK_LOW], np.r_[high, NEXT_GATE_CHECK_HIGH]
    if layout == "gate+next+passed":
        low, high = np.r_[low, PASSED_GATE_CHECK_LOW], np.r_[high, PASSED_GATE_CHECK_HIGH]
    return low.astype(np.float32), high.astype(np.float32)


def sample_observations(n, seed=0, obs_dim=spec.STATE_DIM):
    """(n, obs_dim) float32 observations drawn uniformly over :func:`check_observation_range`."""
    low, high = check_observation_range(obs_dim)
    rng = np.random.default_rng(seed)
    return rng.uniform(low, high, size=(int(n), len(low))).astype(np.float32)


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _jsonable(obj):
    """json.dumps default: numpy scalars / arrays and paths to plain JSON types."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError("training config value %r (%s) is not JSON serialisable"
                    % (obj, type(obj).__name__))


def _torch_reference(actor):
    """A float32 CPU eval-mode copy of the actor (the caller's module is left untouched)."""
    ref = copy.deepcopy(actor).to("cpu").float().eval()
    for p in ref.parameters():
        p.requires_grad_(False)
    return ref


def write_tflite(actor, sample, path):
    """Convert ``actor`` with litert-torch and write the flatbuffer to ``path``."""
    import litert_torch

    edge_model = litert_torch.convert(actor, (sample,))
    edge_model.export(path)


def _interpreter_outputs(path, obs):
    """Run the file at ``path`` with the LiteRT interpreter on each row of ``obs`` (n, D)."""
    from ai_edge_litert.interpreter import Interpreter

    interp = Interpreter(model_path=path, num_threads=1)
    interp.allocate_tensors()
    inp, out = interp.get_input_details(), interp.get_output_details()
    if len(inp) != 1 or len(out) != 1:
        raise ExportError("converted model has %d inputs / %d outputs, expected 1 / 1"
                          % (len(inp), len(out)))
    inp, out = inp[0], out[0]
    for d, shape in ((inp, [1, obs.shape[1]]), (out, [1, spec.ACTION_DIM])):
        if list(d["shape"]) != shape or np.dtype(d["dtype"]) != np.float32:
            raise ExportError("converted model tensor %r is %s %s, expected float32 %s"
                              % (d["name"], np.dtype(d["dtype"]).name, list(d["shape"]), shape))
    buf = np.zeros((1, obs.shape[1]), dtype=np.float32)
    result = np.empty((len(obs), spec.ACTION_DIM), dtype=np.float32)
    for i in range(len(obs)):
        buf[0] = obs[i]
        interp.set_tensor(inp["index"], buf)
        interp.invoke()
        result[i] = interp.get_tensor(out["index"])[0]
    io = {"input": {"name": inp["name"], "shape": [int(s) for s in inp["shape"]],
                    "dtype": np.dtype(inp["dtype"]).name},
          "output": {"name": out["name"], "shape": [int(s) for s in out["shape"]],
                     "dtype": np.dtype(out["dtype"]).name}}
    return result, io


def compare_with_torch(path, actor, obs):
    """(max abs diff, tensor io details) of the TFLite file vs the torch actor on ``obs``."""
    tfl, io = _interpreter_outputs(path, obs)
    with torch.no_grad():
        ref = actor(torch.as_tensor(obs)).numpy()
    if not np.isfinite(tfl).all():
        return float("inf"), io
    return float(np.max(np.abs(tfl.astype(np.float64) - ref.astype(np.float64)))), io


def _tool_versions():
    import ai_edge_litert
    import litert_torch

    return {
        "torch": torch.__version__,
        "litert_torch": litert_torch.__version__,
        "ai_edge_litert": getattr(ai_edge_litert, "__version__", "unknown"),
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def _file_mode():
    """0o666 less the process umask: what a plain open() would have created (mkstemp: 0o600)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def _fsync_write(path, data):
    with open(path, "w") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def export_actor(actor, out_path, config, n_check=DEFAULT_N_CHECK, tol=DEFAULT_TOL, seed=0):
    """Convert ``actor`` to TFLite at ``out_path``, verify it, and write ``actor.json`` beside it.

    :param actor: a :class:`gate_td3.networks.Actor` (any device / mode; it is copied, not
        changed); its ``obs_dim`` (8, 12 or 16) sets the input size and layout.
    :param out_path: target ``.tflite`` path; the metadata goes to :func:`metadata_path`.
    :param config: training configuration dict, stored verbatim in the metadata (JSON types,
        numpy values are converted).
    :param n_check: number of random observations (:func:`sample_observations`) to compare.
    :param tol: maximum allowed absolute difference between the TFLite and torch outputs.
    :param seed: seed of the check observations.
    :return: the metadata dict (also written as JSON).
    :raises ExportError: conversion failure or a check failure; nothing is then left at
        ``out_path`` or its json (a previous export there stays as it was).
    """
    if not isinstance(config, dict):
        raise TypeError("config must be a dict, got %s" % type(config).__name__)
    if int(n_check) < 1:
        raise ValueError("n_check must be >= 1")
    config_json = json.loads(json.dumps(config, default=_jsonable))

    t0 = time.perf_counter()
    out_path = os.path.abspath(os.fspath(out_path))
    json_path = metadata_path(out_path)
    out_dir = os.path.dirname(out_path)
    os.makedirs(out_dir, exist_ok=True)
    ref = _torch_reference(actor)
    obs_dim = int(getattr(actor, "obs_dim", spec.STATE_DIM))
    layout = layout_of(obs_dim)
    sample = torch.zeros((1, obs_dim), dtype=torch.float32)

    base = os.path.basename(out_path)
    fd, tmp_model = tempfile.mkstemp(prefix="." + base + ".", suffix=".tmp", dir=out_dir)
    os.close(fd)
    fd, tmp_json = tempfile.mkstemp(prefix="." + base + ".", suffix=".json.tmp", dir=out_dir)
    os.close(fd)
    try:
        t_convert = time.perf_counter()
        try:
            write_tflite(ref, sample, tmp_model)
        except Exception as e:
            raise ExportError("litert-torch conversion of the actor failed: %s: %s"
                              % (type(e).__name__, e)) from e
        t_verify = time.perf_counter()
        obs = sample_observations(n_check, seed, obs_dim)
        try:
            max_diff, io = compare_with_torch(tmp_model, ref, obs)
        except ExportError:
            raise
        except Exception as e:
            raise ExportError("the converted model cannot be run by the LiteRT interpreter: "
                              "%s: %s" % (type(e).__name__, e)) from e
        if not max_diff <= tol:
            raise ExportError(
                "TFLite export check failed: max |tflite - torch| = %.3g > tol %.3g over %d "
                "observations; %s not written" % (max_diff, tol, len(obs), out_path))

        t_done = time.perf_counter()
        sha = _sha256(tmp_model)
        low, high = check_observation_range(obs_dim)
        metadata = {
            "format": METADATA_FORMAT,
            "model_file": base,
            "sha256": sha,
            "file_size_bytes": os.path.getsize(tmp_model),
            "input": {
                "layout": layout,
                "names": list(OBS_LAYOUTS[layout]),
                "units": list(OBS_UNITS[layout]),
                "frame": "gate",
                "description": "raw observation, SI units, in the (current target) gate's frame"
                               + ("" if layout == "gate" else "; then the next gate's pose in "
                                  "that frame")
                               + ("; then the drone's position in the passed gate's frame and "
                                  "that gate's yaw in the target's" if layout == "gate+next+passed"
                                  else ""),
                "shape": io["input"]["shape"],
                "dtype": io["input"]["dtype"],
                "tensor_name": io["input"]["name"],
            },
            "output": {
                "names": list(spec.ACTION_NAMES),
                "units_after_scaling": list(spec.ACTION_UNITS),
                "range": [-1.0, 1.0],
                "description": "normalised action (tanh); multiply by action_scale for SI "
                               "commands",
                "shape": io["output"]["shape"],
                "dtype": io["output"]["dtype"],
                "tensor_name": io["output"]["name"],
            },
            "action_scale": [float(v) for v in spec.ACTION_SCALE],
            "training_config": config_json,
            "verification": {
                "interpreter": "ai_edge_litert",
                "n_observations": int(len(obs)),
                "seed": int(seed),
                "obs_low": [float(v) for v in low],
                "obs_high": [float(v) for v in high],
                "max_abs_diff": max_diff,
                "tol": float(tol),
            },
            "tools": _tool_versions(),
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec="seconds"),
            "export_seconds": {
                "convert": round(t_verify - t_convert, 3),
                "verify": round(t_done - t_verify, 3),
                "total": round(t_done - t0, 3),
            },
        }
        _fsync_write(tmp_json, json.dumps(metadata, indent=2, sort_keys=False) + "\n")
        with open(tmp_model, "rb") as f:
            os.fsync(f.fileno())
        mode = _file_mode()
        os.chmod(tmp_model, mode)
        os.chmod(tmp_json, mode)
        # Model first, then its json: a reader never sees a new json with an old model, and a
        # crash between the two leaves a sha256 mismatch, which the loader refuses.
        os.replace(tmp_model, out_path)
        os.replace(tmp_json, json_path)
        return metadata
    finally:
        for tmp in (tmp_model, tmp_json):
            if os.path.exists(tmp):
                os.remove(tmp)


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m gate_td3.export",
        description="Export an actor to TFLite with its verified actor.json metadata.")
    parser.add_argument("--random", action="store_true",
                        help="export a freshly initialised actor (the only source for now)")
    parser.add_argument("--out", required=True, help="target .tflite path")
    parser.add_argument("--seed", type=int, default=0, help="torch seed of the random actor")
    parser.add_argument("--obs-dim", type=int, default=spec.STATE_DIM, choices=OBS_DIMS,
                        help="inputs of the random actor: 8 (gate), 12 (gate+next, a course) or "
                        "16 (gate+next+passed, a course)")
    parser.add_argument("--n-check", type=int, default=DEFAULT_N_CHECK)
    parser.add_argument("--tol", type=float, default=DEFAULT_TOL)
    args = parser.parse_args(argv)
    if not args.random:
        parser.error("--random is required (checkpoint export is not defined yet)")

    from .networks import Actor

    torch.manual_seed(args.seed)
    actor = Actor(args.obs_dim)
    try:
        meta = export_actor(actor, args.out, {"source": "random_init", "seed": args.seed},
                            n_check=args.n_check, tol=args.tol)
    except ExportError as e:
        print("export failed: %s" % e, file=sys.stderr)
        return 1
    print("wrote %s (%d bytes, sha256 %s) and %s; max abs diff %.3g over %d obs; %.2f s"
          % (os.path.abspath(args.out), meta["file_size_bytes"], meta["sha256"],
             metadata_path(os.path.abspath(args.out)), meta["verification"]["max_abs_diff"],
             meta["verification"]["n_observations"], meta["export_seconds"]["total"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
