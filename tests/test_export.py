"""TFLite export of the actor (gate_td3.export) and the flight-side loader
(gate_policy.tflite_policy).

The conversion takes a few seconds, so one export is shared by the module. The last tests build
(once, cached at ``<repo>/.venv-tflite``) a venv with the Raspberry Pi's runtime,
tflite-runtime 2.14, and run the loader there: on the Pi image's Python 3.8 with numpy 1.24.4
where a Python 3.8 interpreter is found, else on /usr/bin/python3 with numpy 1.26.4 (the test
summary says which). Offline, the venv cannot be built: the test fails and says how to build it.
"""
import ast
import datetime
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from gate_policy import tflite_policy
from gate_policy.tflite_policy import PolicyLoadError, TFLitePolicy, bench_inference
from gate_sim.core import spec
from gate_td3 import export as export_mod
from gate_td3.export import ExportError, export_actor, metadata_path, sample_observations
from gate_td3.networks import Actor

REPO = Path(__file__).resolve().parents[1]

#: this untrained actor's TFLite and torch outputs agree far closer than the export check's
#: tolerance (export_mod.DEFAULT_TOL, set for trained actors)
TOL = 1e-5
TRAIN_CONFIG = {"preset": "test", "actor_lr": 1e-3, "hidden": [400, 300],
                "np_scalar": np.float32(0.5), "np_array": np.arange(3), "nested": {"a": None}}


def make_actor(seed):
    """An actor with seeded, larger-than-default weights: outputs spread over (-1, 1)."""
    torch.manual_seed(seed)
    actor = Actor()
    with torch.no_grad():
        for layer in (actor.l1, actor.l2, actor.l3):
            nn.init.normal_(layer.weight, 0.0, 1.5 / np.sqrt(layer.in_features))
            nn.init.uniform_(layer.bias, -0.1, 0.1)
    return actor.eval()


def torch_actions(actor, obs):
    with torch.no_grad():
        return actor(torch.as_tensor(np.asarray(obs, dtype=np.float32))).numpy().astype(np.float64)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    actor = make_actor(1234)
    path = tmp_path_factory.mktemp("export") / "actor.tflite"
    meta = export_actor(actor, path, TRAIN_CONFIG)
    return {"actor": actor, "path": path, "json": Path(metadata_path(path)), "meta": meta}


def copy_export(exported, dest_dir, name="actor"):
    dest_dir.mkdir(parents=True, exist_ok=True)
    model, meta = dest_dir / (name + ".tflite"), dest_dir / (name + ".json")
    shutil.copyfile(exported["path"], model)
    shutil.copyfile(exported["json"], meta)
    return model, meta


def rewrite_json_sha(json_path, model_path):
    meta = json.loads(json_path.read_text())
    meta["sha256"] = hashlib.sha256(model_path.read_bytes()).hexdigest()
    json_path.write_text(json.dumps(meta))


# ------------------------------------------------------------------------------ export


def test_export_writes_model_and_metadata(exported):
    path, meta = exported["path"], exported["meta"]
    assert exported["json"] == path.with_name("actor.json")
    on_disk = json.loads(exported["json"].read_text())
    assert on_disk == meta

    data = path.read_bytes()
    assert meta["sha256"] == hashlib.sha256(data).hexdigest() == tflite_policy.file_sha256(path)
    assert meta["file_size_bytes"] == len(data)
    assert meta["model_file"] == "actor.tflite"

    assert meta["input"]["names"] == list(spec.STATE_NAMES)
    assert meta["input"]["units"] == list(spec.STATE_UNITS)
    assert meta["input"]["shape"] == [1, spec.STATE_DIM] and meta["input"]["dtype"] == "float32"
    assert meta["output"]["names"] == list(spec.ACTION_NAMES)
    assert meta["output"]["units_after_scaling"] == list(spec.ACTION_UNITS)
    assert meta["output"]["shape"] == [1, spec.ACTION_DIM]
    assert meta["output"]["dtype"] == "float32"
    assert meta["output"]["range"] == [-1.0, 1.0]
    np.testing.assert_array_equal(meta["action_scale"], spec.ACTION_SCALE)

    assert meta["training_config"] == {"preset": "test", "actor_lr": 1e-3, "hidden": [400, 300],
                                       "np_scalar": 0.5, "np_array": [0, 1, 2],
                                       "nested": {"a": None}}
    ver = meta["verification"]
    assert ver["n_observations"] == 1000 and ver["tol"] == export_mod.DEFAULT_TOL == 1e-4
    assert 0.0 <= ver["max_abs_diff"] <= TOL
    low, high = np.array(ver["obs_low"]), np.array(ver["obs_high"])
    np.testing.assert_allclose(low[:3], spec.BOUNDS_M[:, 0])
    np.testing.assert_allclose(high[:3], spec.BOUNDS_M[:, 1])
    np.testing.assert_allclose(high[3], np.pi, rtol=1e-6)
    assert np.all(high[4:] > 0) and np.all(low[4:] == -high[4:])

    import litert_torch
    assert meta["tools"]["torch"] == torch.__version__
    assert meta["tools"]["litert_torch"] == litert_torch.__version__
    created = datetime.datetime.fromisoformat(meta["created"])
    assert created.tzinfo is not None
    assert abs((datetime.datetime.now(datetime.timezone.utc) - created).total_seconds()) < 3600
    assert meta["export_seconds"]["total"] > 0
    # nothing but the model and its json in the directory (no temporary files left behind)
    assert sorted(p.name for p in path.parent.iterdir()) == ["actor.json", "actor.tflite"]


def test_policy_matches_torch(exported):
    policy = TFLitePolicy(exported["path"])
    assert policy.interpreter_module in ("ai_edge_litert.interpreter",
                                         "tflite_runtime.interpreter")
    assert policy.sha256 == exported["meta"]["sha256"]
    np.testing.assert_array_equal(policy.action_scale, spec.ACTION_SCALE)
    obs = sample_observations(500, seed=7)
    ref = torch_actions(exported["actor"], obs)
    got = np.array([policy(o) for o in obs])
    assert got.dtype == np.float64 and got.shape == (500, 4)
    assert np.max(np.abs(got - ref)) <= TOL
    # the test actor is not trivially ~0: the comparison means something
    assert np.all(got.std(axis=0) > 0.1) and np.all(np.abs(got) <= 1.0)
    # (1, 8) input, float64 lists, and an explicit json path work too
    np.testing.assert_allclose(policy(obs[:1]), ref[0], atol=TOL)
    np.testing.assert_allclose(TFLitePolicy(exported["path"], exported["json"])(
        obs[1].astype(np.float64).tolist()), ref[1], atol=TOL)
    out = policy(obs[2])
    out[:] = 99.0  # returned arrays are the caller's own
    np.testing.assert_allclose(policy(obs[2]), ref[2], atol=TOL)


def test_export_fails_loudly_when_check_fails(exported, tmp_path):
    out = tmp_path / "bad.tflite"
    with pytest.raises(ExportError, match="check failed"):
        export_actor(exported["actor"], out, {}, n_check=10, tol=-1.0)
    assert list(tmp_path.iterdir()) == []  # no model, no json, no temporary files


def test_export_of_mismatching_model_keeps_previous_export(exported, tmp_path, monkeypatch):
    """The converter 'produces' another actor's model: detected, and the previous export at the
    target stays byte for byte."""
    model, meta = copy_export(exported, tmp_path)
    before = (model.read_bytes(), meta.read_bytes())
    good_bytes = before[0]
    monkeypatch.setattr(export_mod, "write_tflite",
                        lambda actor, sample, path: Path(path).write_bytes(good_bytes))
    with pytest.raises(ExportError, match=r"max \|tflite - torch\|"):
        export_actor(make_actor(99), model, {})
    assert (model.read_bytes(), meta.read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["actor.json", "actor.tflite"]


def test_export_fails_on_unrunnable_or_failed_conversion(exported, tmp_path, monkeypatch):
    out = tmp_path / "actor.tflite"
    monkeypatch.setattr(export_mod, "write_tflite",
                        lambda actor, sample, path: Path(path).write_bytes(b"garbage" * 100))
    with pytest.raises(ExportError, match="cannot be run"):
        export_actor(exported["actor"], out, {}, n_check=5)
    assert list(tmp_path.iterdir()) == []

    def boom(actor, sample, path):
        raise RuntimeError("converter exploded")
    monkeypatch.setattr(export_mod, "write_tflite", boom)
    with pytest.raises(ExportError, match="converter exploded"):
        export_actor(exported["actor"], out, {}, n_check=5)
    assert list(tmp_path.iterdir()) == []


def test_export_rejects_bad_config(exported, tmp_path):
    with pytest.raises(TypeError):
        export_actor(exported["actor"], tmp_path / "a.tflite", {"bad": object()})
    with pytest.raises(TypeError):
        export_actor(exported["actor"], tmp_path / "a.tflite", ["not", "a", "dict"])
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------ loader errors


def test_policy_missing_files(exported, tmp_path):
    with pytest.raises(PolicyLoadError, match="model file not found"):
        TFLitePolicy(tmp_path / "nope.tflite")
    model = tmp_path / "actor.tflite"
    shutil.copyfile(exported["path"], model)
    with pytest.raises(PolicyLoadError, match="metadata file not found"):
        TFLitePolicy(model)
    with pytest.raises(PolicyLoadError, match="metadata file not found"):
        TFLitePolicy(exported["path"], tmp_path / "other.json")
    assert issubclass(PolicyLoadError, RuntimeError)


def test_policy_hash_mismatch(exported, tmp_path):
    model, meta = copy_export(exported, tmp_path)
    data = bytearray(model.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one weight byte: structurally fine, only the hash tells
    model.write_bytes(bytes(data))
    with pytest.raises(PolicyLoadError, match="sha256 mismatch"):
        TFLitePolicy(model)


@pytest.mark.parametrize("keep", [0, 7, 16, 1000, 100_000, -1000, -1])
def test_policy_truncated(exported, tmp_path, keep):
    model, meta = copy_export(exported, tmp_path)
    data = model.read_bytes()
    model.write_bytes(data[:keep] if keep >= 0 else data[:len(data) + keep])
    with pytest.raises(PolicyLoadError, match="sha256 mismatch"):  # stale json
        TFLitePolicy(model)
    rewrite_json_sha(meta, model)  # json rewritten to match: the file itself is checked
    with pytest.raises(PolicyLoadError, match="corrupt"):
        TFLitePolicy(model)


@pytest.mark.parametrize("garbage", [b"\x00" * 600, b"hello world" * 100,
                                     b"\x1c\x00\x00\x00TFL3" + bytes(range(256)) * 40])
def test_policy_garbage(exported, tmp_path, garbage):
    model, meta = copy_export(exported, tmp_path)
    model.write_bytes(garbage)
    with pytest.raises(PolicyLoadError, match="sha256 mismatch"):
        TFLitePolicy(model)
    rewrite_json_sha(meta, model)
    with pytest.raises(PolicyLoadError, match="corrupt"):
        TFLitePolicy(model)


def test_policy_bad_metadata(exported, tmp_path):
    model, meta = copy_export(exported, tmp_path)
    meta.write_text("{not json")
    with pytest.raises(PolicyLoadError, match="not valid JSON"):
        TFLitePolicy(model)
    good = dict(exported["meta"])
    del good["sha256"]
    meta.write_text(json.dumps(good))
    with pytest.raises(PolicyLoadError, match="no sha256"):
        TFLitePolicy(model)
    good = json.loads(exported["json"].read_text())
    good["input"]["shape"] = [1, 9]
    meta.write_text(json.dumps(good))
    with pytest.raises(PolicyLoadError, match="declares input"):
        TFLitePolicy(model)


def test_policy_wrong_model_shapes(exported, tmp_path):
    """A valid TFLite model of the wrong signature ([1, 8] -> [1, 3]) with matching metadata."""
    import litert_torch

    model = tmp_path / "actor.tflite"
    litert_torch.convert(nn.Linear(8, 3).eval(), (torch.zeros(1, 8),)).export(str(model))
    meta = tmp_path / "actor.json"
    shutil.copyfile(exported["json"], meta)
    rewrite_json_sha(meta, model)
    with pytest.raises(PolicyLoadError, match=r"output tensor is float32 \[1, 3\]"):
        TFLitePolicy(model)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_policy_rejects_bad_observations(exported):
    policy = TFLitePolicy(exported["path"])
    good = sample_observations(1, seed=3)[0]
    for bad_value in (np.nan, np.inf, -np.inf, 1e39):  # 1e39 overflows float32
        obs = good.astype(np.float64)
        obs[4] = bad_value
        with pytest.raises(ValueError, match="non-finite"):
            policy(obs)
    for shape in ((7,), (9,), (2, 8), (8, 1), ()):
        with pytest.raises(ValueError, match="shape"):
            policy(np.zeros(shape))
    with pytest.raises(ValueError):
        policy(["a"] * 8)
    np.testing.assert_allclose(policy(good), torch_actions(exported["actor"], good[None])[0],
                               atol=TOL)  # still works after the rejections


def test_loader_is_python38_numpy_only():
    """tflite_policy.py parses as Python 3.8 and imports only stdlib, numpy and a runtime."""
    src = Path(tflite_policy.__file__).read_text()
    tree = ast.parse(src, feature_version=(3, 8))
    allowed = {"hashlib", "json", "os", "struct", "time", "numpy", "tflite_runtime",
               "ai_edge_litert"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "no relative imports (package __init__ stays out of it)"
            names = [node.module]
        else:
            continue
        for name in names:
            assert name.split(".")[0] in allowed, name


def test_bench_inference(exported, monkeypatch):
    """bench_inference times ``n`` real policy calls after ``warmup`` untimed ones and returns
    the mean in microseconds (a fake clock: no timing thresholds)."""
    import types

    from gate_policy import tflite_policy as tp

    calls, clock = [], iter([2.0, 2.5])  # the timed loop starts at 2.0 s and ends at 2.5 s
    real_call = tp.TFLitePolicy.__call__

    def counting_call(self, obs):
        calls.append(np.array(obs, copy=True))
        return real_call(self, obs)

    monkeypatch.setattr(tp.TFLitePolicy, "__call__", counting_call)
    monkeypatch.setattr(tp, "time", types.SimpleNamespace(perf_counter=lambda: next(clock)))
    us = bench_inference(exported["path"], n=300, warmup=20)
    assert us == pytest.approx(0.5 / 300 * 1e6)
    assert len(calls) == 320  # warm-up included, each call through the validating policy
    obs = np.array(calls)
    assert obs.shape == (320, 8) and np.all(np.abs(obs) <= 1.0)
    timed = obs[20:]
    np.testing.assert_array_equal(timed[:20], obs[:20])  # the same observations, from the first
    np.testing.assert_array_equal(timed[256:], timed[:44])  # 256 of them, cycled
    assert len(np.unique(timed[:256], axis=0)) == 256


# ------------------------------------------------------------------------------ tflite-runtime 2.14

SYSTEM_PYTHON = "/usr/bin/python3"
TFLITE_VENV = REPO / ".venv-tflite"
TFLITE_RUNTIME = "tflite-runtime==2.14.0"
#: the Pi image's (docker/pi.Dockerfile): Python 3.8 and numpy 1.24.4, the last for 3.8
PI_NUMPY = "1.24.4"
#: where no Python 3.8 is found: this machine's /usr/bin/python3 and the numpy of its wheels
FALLBACK_NUMPY = "1.26.4"


def pi_runtime():
    """``(python, numpy version, words)`` of the Pi-runtime venv: the Pi image's Python 3.8 and
    numpy 1.24.4 where a Python 3.8 interpreter is found (tests/test_python38.py's search),
    else /usr/bin/python3 with numpy 1.26.4."""
    from test_python38 import find_python38

    py38 = find_python38()
    if py38:
        return py38, PI_NUMPY, "the Pi image's Python 3.8 (%s) + numpy %s" % (py38, PI_NUMPY)
    return SYSTEM_PYTHON, FALLBACK_NUMPY, (
        "no Python 3.8 found, so %s + numpy %s, not the Pi image's 3.8 + %s"
        % (SYSTEM_PYTHON, FALLBACK_NUMPY, PI_NUMPY))


def _clean_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env.update(extra)
    return env


def _run(cmd, timeout=900, **kw):
    return subprocess.run([str(c) for c in cmd], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          universal_newlines=True, timeout=timeout, env=_clean_env(), **kw)


@pytest.fixture(scope="module")
def tflite_venv_python():
    """``(python, words)``: ``<repo>/.venv-tflite`` with tflite-runtime 2.14 (made once, from
    :func:`pi_runtime`'s Python; stamp-checked, and a hand-built one with the right versions is
    used as it is)."""
    from workspace import SUMMARY_LINES, venv_build_failed

    base, numpy_version, words = pi_runtime()
    if not os.access(base, os.X_OK):
        pytest.fail("%s is needed to build the tflite-runtime venv and is missing" % base)
    requirements = (TFLITE_RUNTIME, "numpy==" + numpy_version)
    version = _run([base, "-c", "import sys; print(sys.version)"]).stdout.strip()
    stamp_text = json.dumps({"python": str(base), "version": version,
                             "requirements": list(requirements)}, sort_keys=True)
    stamp = TFLITE_VENV / ".gate-stamp.json"
    python = TFLITE_VENV / "bin" / "python"
    check = [python, "-c",
             "import sys, tflite_runtime.interpreter, numpy, tflite_runtime as t; "
             "assert sys.version == %r, sys.version; "
             "assert t.__version__ == '2.14.0', t.__version__; "
             "assert numpy.__version__ == %r, numpy.__version__" % (version, numpy_version)]
    SUMMARY_LINES.append("Pi-runtime check (tflite-runtime 2.14, .venv-tflite): " + words)
    if stamp.is_file() and stamp.read_text() == stamp_text and python.exists():
        return python, words
    if python.exists() and _run(check).returncode == 0:  # built by hand, as the message says
        stamp.write_text(stamp_text)
        return python, words
    if TFLITE_VENV.exists():
        shutil.rmtree(str(TFLITE_VENV))
    how = ["%s -m venv %s" % (base, TFLITE_VENV),
           "%s -m pip install %s" % (python, " ".join(requirements))]
    steps = [[base, "-m", "venv", TFLITE_VENV],
             [python, "-m", "pip", "install", "--no-input"] + list(requirements), check]
    for cmd in steps:
        res = _run(cmd)
        if res.returncode != 0:
            venv_build_failed(TFLITE_VENV, cmd, res.stdout, how)
    stamp.write_text(stamp_text)
    return python, words


PI_SCRIPT = r"""
import json, sys
req = json.load(sys.stdin)
from gate_policy.tflite_policy import (TFLitePolicy, PolicyLoadError, bench_inference,
                                       load_interpreter_class)
import numpy, tflite_runtime
policy = TFLitePolicy(req["model"])
outputs = [policy(o).tolist() for o in req["obs"]]
corrupt = {}
for path in req["corrupt"]:
    try:
        TFLitePolicy(path)
        corrupt[path] = "loaded"
    except PolicyLoadError as e:
        corrupt[path] = "PolicyLoadError: " + str(e)
try:
    import ai_edge_litert
    has_litert = True
except ImportError:
    has_litert = False
print(json.dumps({
    "interpreter_module": policy.interpreter_module,
    "interpreter_class_module": load_interpreter_class()[0].__module__,
    "tflite_runtime": tflite_runtime.__version__,
    "numpy": numpy.__version__,
    "python": sys.version.split()[0],
    "torch_loaded": "torch" in sys.modules,
    "has_ai_edge_litert": has_litert,
    "outputs": outputs,
    "corrupt": corrupt,
    "bench_us": bench_inference(req["model"], n=2000),
}))
"""


def test_tflite_runtime_214_loads_export(exported, tflite_venv_python, tmp_path):
    obs = sample_observations(64, seed=11)
    # corrupt models whose json was rewritten to match: must be refused, never crash the process
    corrupt = []
    data = exported["path"].read_bytes()
    for i, keep in enumerate((16, 1000, 60_000, len(data) // 2, len(data) - 64)):
        model, meta = copy_export(exported, tmp_path / ("c%d" % i))
        model.write_bytes(data[:keep])
        rewrite_json_sha(meta, model)
        corrupt.append(str(model))
    request = {"model": str(exported["path"]), "obs": obs.astype(np.float64).tolist(),
               "corrupt": corrupt}
    res = subprocess.run(
        [str(tflite_venv_python[0]), "-s", "-c", PI_SCRIPT], input=json.dumps(request),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True, timeout=300,
        cwd=str(REPO), env=_clean_env(PYTHONPATH=str(REPO / "src" / "gate_policy" / "src")))
    assert res.returncode == 0, "Pi-side loader failed (rc %d):\n%s\n%s" % (
        res.returncode, res.stdout[-4000:], res.stderr[-4000:])
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["interpreter_module"] == "tflite_runtime.interpreter"
    assert out["interpreter_class_module"].startswith("tflite_runtime")
    python, numpy_version, words = pi_runtime()
    print("Pi runtime: " + words)
    assert out["tflite_runtime"] == "2.14.0" and out["numpy"] == numpy_version, out
    want_python = _run([python, "-c", "import sys; print(sys.version.split()[0])"]).stdout.strip()
    assert out["python"] == want_python, (out["python"], words)
    assert not out["torch_loaded"] and not out["has_ai_edge_litert"]
    got = np.array(out["outputs"])
    ref = torch_actions(exported["actor"], obs)
    assert got.shape == (64, 4)
    assert np.max(np.abs(got - ref)) <= TOL
    for path in corrupt:
        assert out["corrupt"][path].startswith("PolicyLoadError:") and "corrupt" in \
            out["corrupt"][path], (path, out["corrupt"][path])
    print("tflite_runtime 2.14 TFLitePolicy call: %.1f us" % out["bench_us"])


def test_check_observations_for_12_inputs():
    from gate_td3.export import (
        NEXT_GATE_CHECK_HIGH,
        check_observation_range,
        layout_of,
        sample_observations,
    )

    assert layout_of(8) == "gate" and layout_of(12) == "gate+next"
    with pytest.raises(ValueError, match="9 inputs"):
        layout_of(9)
    low8, high8 = check_observation_range()
    low, high = check_observation_range(12)
    assert low.shape == (12,) and np.array_equal(low[:8], low8) and np.array_equal(high[:8], high8)
    np.testing.assert_allclose(high[8:], NEXT_GATE_CHECK_HIGH.astype(np.float32))
    obs = sample_observations(500, seed=1, obs_dim=12)
    assert obs.shape == (500, 12) and np.all(obs >= low) and np.all(obs <= high)
    assert obs[:, 8].min() < 0.0 < obs[:, 8].max()  # the next gate's x both sides


def test_check_observations_for_16_inputs():
    from gate_td3.export import (
        NEXT_GATE_CHECK_HIGH,
        PASSED_GATE_CHECK_HIGH,
        PASSED_GATE_CHECK_LOW,
        check_observation_range,
        layout_of,
    )

    assert layout_of(16) == "gate+next+passed"
    low12, high12 = check_observation_range(12)
    low, high = check_observation_range(16)
    assert low.shape == (16,) and np.array_equal(low[:12], low12)
    assert np.array_equal(high[:12], high12)
    np.testing.assert_allclose(high[8:12], NEXT_GATE_CHECK_HIGH.astype(np.float32))
    np.testing.assert_allclose(low[12:], PASSED_GATE_CHECK_LOW.astype(np.float32))
    np.testing.assert_allclose(high[12:], PASSED_GATE_CHECK_HIGH.astype(np.float32))
    obs = sample_observations(500, seed=1, obs_dim=16)
    assert obs.shape == (500, 16) and np.all(obs >= low) and np.all(obs <= high)


def test_16_input_actor_exports_and_loads(tmp_path, capsys):
    """``export --random --obs-dim 16``: its actor.json names the ``gate+next+passed`` inputs
    (gate_sim's OBS_LAYOUTS), and gate_policy loads it with that layout (16 values only)."""
    from gate_policy.controllers import load_tflite
    from gate_sim.core.course_obs import OBS_LAYOUTS, OBS_UNITS

    out = tmp_path / "actor16.tflite"
    assert export_mod.main(["--random", "--obs-dim", "16", "--out", str(out),
                            "--n-check", "20"]) == 0
    meta = json.loads(Path(metadata_path(out)).read_text())
    entry = meta["input"]
    assert entry["layout"] == "gate+next+passed" and entry["shape"] == [1, 16]
    assert entry["names"] == list(OBS_LAYOUTS["gate+next+passed"])
    assert entry["units"] == list(OBS_UNITS["gate+next+passed"])
    assert "passed gate" in entry["description"]
    with pytest.warns(UserWarning, match="action_repeat"):
        c = load_tflite(str(out))
    assert c.layout == "gate+next+passed" and c.obs_dim == 16 and c.policy.obs_dim == 16
    obs = sample_observations(4, seed=2, obs_dim=16)
    a = c.act_batch(obs)
    assert a.shape == (4, 4) and np.all(np.abs(a) <= 1.0)
    with pytest.raises(ValueError, match="gate\\+next\\+passed"):
        c.act_batch(obs[:, :12])  # a 12-value observation has no passed gate


def test_layout_from_metadata_refuses_unknown_layouts_and_wrong_names():
    from gate_policy.controllers import layout_from_metadata
    from gate_sim.core.course_obs import OBS_LAYOUTS

    names = list(OBS_LAYOUTS["gate+next+passed"])
    ok = {"input": {"layout": "gate+next+passed", "names": names, "shape": [1, 16]}}
    assert layout_from_metadata(ok) == "gate+next+passed"
    assert layout_from_metadata({"input": {"shape": [1, 16]}}) == "gate+next+passed"
    bad = {
        "unknown": ({"layout": "gate+prev", "shape": [1, 16]},
                    "x.json: input.layout must be one of gate, gate\\+next, gate\\+next\\+passed, "
                    "got 'gate\\+prev'"),
        "names": ({"layout": "gate+next+passed", "names": names[:12] + ["a", "b", "c", "d"],
                   "shape": [1, 16]},
                  "x.json: input.names .* do not match input.layout 'gate\\+next\\+passed'"),
        "12 names": ({"layout": "gate+next+passed", "names": list(OBS_LAYOUTS["gate+next"])},
                     "do not match input.layout 'gate\\+next\\+passed'"),
        "shape": ({"layout": "gate+next+passed", "shape": [1, 12]},
                  "input.layout 'gate\\+next\\+passed' has 16 inputs but input.shape is "
                  "\\[1, 12\\]"),
        "no layout": ({"shape": [1, 10]}, "input.shape \\[1, 10\\] has no known observation"),
    }
    for key, (entry, msg) in bad.items():
        with pytest.raises(ValueError, match=msg):
            layout_from_metadata({"input": entry}, "x.json")
