"""gate_policy.controllers: the one controller loader ("pd" / an actor .tflite) and the one
actor.json action_repeat reader. The .tflite is a random-weights actor exported once per session
with gate_td3.export (tests may use gate_td3; gate_policy itself never does)."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gate_policy.controllers import (
    Controller,
    ControllerError,
    PolicyLoadError,
    action_repeat_from_metadata,
    load_controller,
)

ROOT = Path(__file__).resolve().parents[1]
OBS = np.array([[-3.0, 0.4, -0.2, 0.3, 0.0, 0.0, 0.0, 0.0],
                [-1.0, -0.5, 0.3, -0.2, 1.0, 0.1, 0.0, 0.1]], dtype=np.float32)


@pytest.fixture(scope="session")
def actor_tflite(tmp_path_factory):
    """``(path, metadata)`` of a random actor exported with training_config.action_repeat 4."""
    pytest.importorskip("torch")
    export = pytest.importorskip("gate_td3.export")
    import torch

    from gate_td3.networks import Actor

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("actor") / "actor.tflite"
    meta = export.export_actor(Actor(), path, {"source": "random_init", "action_repeat": 4},
                               n_check=10)
    return path, meta


def _variant(actor_tflite, tmp_path, change):
    """A copy of the exported actor whose actor.json is edited by ``change(meta)``."""
    src, meta = actor_tflite
    model = tmp_path / "actor.tflite"
    shutil.copyfile(src, model)
    meta = json.loads(json.dumps(meta))
    change(meta)
    (tmp_path / "actor.json").write_text(json.dumps(meta))
    return str(model)


# -- the loader ------------------------------------------------------------------------------------

def test_pd():
    c = load_controller("pd")
    assert isinstance(c, Controller) and c.kind == "pd" and c.label == "pd"
    assert c.action_repeat == 1 and c.batched
    a = c(OBS[0])
    assert a.shape == (4,) and np.all(np.abs(a) <= 1.0)
    np.testing.assert_allclose(c.act_batch(OBS)[0], a)
    assert "pd" in c.describe() and "action_repeat 1" in c.describe()
    assert load_controller(" PD ", action_repeat=3).action_repeat == 3


def test_pd_gains_mapping_file_and_errors(tmp_path):
    assert load_controller("pd", pd_gains={"kp_x": 0.5}).policy.gains.kp_x == 0.5
    path = ROOT / "src" / "gate_policy" / "config" / "pd_gains.yaml"
    assert load_controller("pd", pd_gains=str(path)).kind == "pd"
    with pytest.raises(ControllerError, match="PD gains"):
        load_controller("pd", pd_gains={"nope": 1.0})
    with pytest.raises(ControllerError, match="not found"):
        load_controller("pd", pd_gains=str(tmp_path / "missing.yaml"))


def test_unknown_spec_and_missing_file(tmp_path):
    with pytest.raises(ControllerError, match="unknown controller"):
        load_controller("actor.onnx")
    with pytest.raises(PolicyLoadError, match="not found"):
        load_controller(str(tmp_path / "nope" / "actor.tflite"))
    with pytest.raises(ControllerError, match="action_repeat"):
        Controller("x", "pd", lambda obs: obs, action_repeat=0)


def test_tflite_with_its_action_repeat(actor_tflite):
    path, meta = actor_tflite
    c = load_controller(str(path))
    assert c.kind == "tflite" and c.action_repeat == 4 and not c.batched
    assert c.label == str(path)
    assert c.info["sha256"] == meta["sha256"][:12]
    a = c(OBS[0])
    assert a.shape == (4,) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
    batch = c.act_batch(OBS)
    assert batch.shape == (2, 4)
    np.testing.assert_allclose(batch[0], a, atol=1e-6)
    assert "tflite, action_repeat 4" in c.describe()
    assert load_controller(str(path), action_repeat=2, label="mine").action_repeat == 2


def test_tflite_without_action_repeat_warns(actor_tflite, tmp_path):
    model = _variant(actor_tflite, tmp_path,
                     lambda m: m["training_config"].pop("action_repeat"))
    with pytest.warns(UserWarning, match="action_repeat"):
        assert load_controller(model).action_repeat == 1


def test_tflite_malformed_action_repeat_or_scale(actor_tflite, tmp_path):
    (tmp_path / "a").mkdir()
    model = _variant(actor_tflite, tmp_path / "a",
                     lambda m: m["training_config"].update(action_repeat=0))
    with pytest.raises(PolicyLoadError, match="action_repeat"):
        load_controller(model)
    (tmp_path / "b").mkdir()
    model = _variant(actor_tflite, tmp_path / "b",
                     lambda m: m.update(action_scale=[1.0, 1.0, 1.0, 1.0]))
    with pytest.raises(PolicyLoadError, match="action_scale"):
        load_controller(model)


# -- actor.json's training_config.action_repeat ----------------------------------------------------

def test_action_repeat_from_metadata():
    assert action_repeat_from_metadata({"training_config": {"action_repeat": 5}}) == 5
    assert action_repeat_from_metadata({"training_config": {"action_repeat": 5.0}}) == 5
    for missing in ({}, None, {"training_config": {"source": "random_init"}},
                    {"training_config": None}):
        with pytest.warns(UserWarning, match="no training_config.action_repeat"):
            assert action_repeat_from_metadata(missing, "x/actor.json") == 1
    for bad in (0, -1, "x", 2.5, True, None):
        with pytest.raises(ValueError, match="action_repeat"):
            action_repeat_from_metadata({"training_config": {"action_repeat": bad}})
    with pytest.raises(ValueError, match="training_config"):
        action_repeat_from_metadata({"training_config": [1]})

