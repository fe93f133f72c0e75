"""gate_policy.controllers: the one controller loader ("pd" / an actor .tflite) and the one
actor.json action_repeat reader. The .tflite is a random-weights actor exported once per session
with gate_td3.export (tests may use gate_td3; gate_policy itself never does)."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from workspace import require

from gate_policy.controllers import (
    SINGLE_GATE_NEXT,
    Controller,
    ControllerError,
    PolicyLoadError,
    action_repeat_from_metadata,
    adapt_observation,
    load_controller,
)

ROOT = Path(__file__).resolve().parents[1]
OBS = np.array([[-3.0, 0.4, -0.2, 0.3, 0.0, 0.0, 0.0, 0.0],
                [-1.0, -0.5, 0.3, -0.2, 1.0, 0.1, 0.0, 0.1]], dtype=np.float32)


@pytest.fixture(scope="session")
def actor_tflite(tmp_path_factory):
    """``(path, metadata)`` of a random actor exported with training_config.action_repeat 4."""
    require("torch")
    export = require("gate_td3.export")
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



# -- observation size and layout (race courses, issue 11) ----------------------------------------

@pytest.fixture(scope="session")
def actor12_tflite(tmp_path_factory):
    """``(path, metadata)`` of a random 12-input (course) actor, action_repeat 5."""
    require("torch")
    export = require("gate_td3.export")
    import torch

    from gate_td3.networks import Actor

    torch.manual_seed(1)
    path = tmp_path_factory.mktemp("actor12") / "actor.tflite"
    meta = export.export_actor(Actor(12), path, {"action_repeat": 5}, n_check=10)
    return path, meta


def test_exported_inputs_are_named(actor_tflite, actor12_tflite):
    from gate_sim.core.course_obs import OBS_LAYOUTS

    for (_, meta), layout, n in ((actor_tflite, "gate", 8), (actor12_tflite, "gate+next", 12)):
        assert meta["input"]["layout"] == layout and meta["input"]["shape"] == [1, n]
        assert meta["input"]["names"] == list(OBS_LAYOUTS[layout])
        assert len(meta["input"]["units"]) == n


def test_12_input_tflite_flies_courses_and_the_single_gate(actor12_tflite):
    path, _ = actor12_tflite
    c = load_controller(str(path))
    assert c.layout == "gate+next" and c.obs_dim == 12 and c.policy.obs_dim == 12
    assert "12 inputs" in c.describe()
    course_obs = np.concatenate([OBS, [[4.0, 1.0, 0.5, 0.3], [3.0, -2.0, 0.0, -0.5]]], axis=1)
    a12 = c.act_batch(course_obs)
    assert a12.shape == (2, 4) and np.all(np.abs(a12) <= 1.0)
    # the single gate: the virtual next gate 4 m straight beyond is appended
    single = np.concatenate([OBS, np.tile(SINGLE_GATE_NEXT, (2, 1))], axis=1)
    np.testing.assert_allclose(c.act_batch(OBS), c.act_batch(single), atol=1e-6)
    assert not np.allclose(c.act_batch(OBS), a12)  # the next gate's pose matters
    np.testing.assert_allclose(c(OBS[0]), c.act_batch(OBS)[0], atol=1e-6)
    with pytest.raises(ValueError, match="observation must have shape"):
        c.policy(OBS[0])  # the runtime itself takes exactly 12


def test_8_input_actor_flies_a_course_gate_by_gate(actor_tflite):
    path, _ = actor_tflite
    c = load_controller(str(path))
    assert c.layout == "gate" and c.obs_dim == 8
    course_obs = np.concatenate([OBS, [[4.0, 1.0, 0.5, 0.3], [3.0, -2.0, 0.0, -0.5]]], axis=1)
    np.testing.assert_allclose(c.act_batch(course_obs), c.act_batch(OBS), atol=1e-7)
    pd = load_controller("pd")
    np.testing.assert_allclose(pd.act_batch(course_obs), pd.act_batch(OBS))


def test_adapt_observation():
    o8 = OBS[0]
    np.testing.assert_array_equal(adapt_observation(o8, "gate"), o8)
    o12 = adapt_observation(o8, "gate+next")
    assert o12.shape == (12,) and list(o12[8:]) == list(SINGLE_GATE_NEXT)
    np.testing.assert_array_equal(adapt_observation(o12, "gate"), o8)
    assert adapt_observation(OBS, "gate+next").shape == (2, 12)
    with pytest.raises(ValueError, match="layout"):
        adapt_observation(o8, "nope")
    with pytest.raises(ValueError, match="5 values"):
        adapt_observation(np.zeros(5), "gate")


def test_adapt_observation_of_16_inputs():
    o16 = np.arange(32, dtype=np.float32).reshape(2, 16)
    np.testing.assert_array_equal(adapt_observation(o16, "gate+next+passed"), o16)
    np.testing.assert_array_equal(adapt_observation(o16, "gate+next"), o16[:, :12])
    np.testing.assert_array_equal(adapt_observation(o16[0], "gate"), o16[0, :8])
    # a 16-input controller needs the course's passed gate: 12 or 8 values are refused
    for n, words in ((12, 'a "gate+next" observation does not carry'),
                     (8, "the single gate's 8 values do not have")):
        with pytest.raises(ValueError, match="%d values; a 16-input controller" % n) as e:
            adapt_observation(o16[:, :n], "gate+next+passed")
        assert 'needs a "gate+next+passed" observation' in str(e.value) and words in str(e.value)
    with pytest.raises(ValueError, match="from 8, 12 or 16"):
        adapt_observation(np.zeros(14), "gate+next")


def test_older_8_input_json_without_layout_keeps_working(actor_tflite, tmp_path):
    def strip(m):
        m["input"].pop("layout")
        m["input"]["names"] = m["input"]["names"][:8]

    c = load_controller(_variant(actor_tflite, tmp_path, strip))
    assert c.layout == "gate" and c.act_batch(OBS).shape == (2, 4)


def test_json_and_tensor_mismatch_is_refused(actor_tflite, actor12_tflite, tmp_path):
    cases = {
        # the 8-input model, its json claiming 12 inputs: the tensor check names both
        "a": (actor_tflite, lambda m: m["input"].update(shape=[1, 12], layout="gate+next"),
              "input tensor is float32 \\[1, 8\\], expected float32 \\[1, 12\\]"),
        "b": (actor12_tflite, lambda m: m["input"].update(shape=[1, 8], layout="gate"),
              "input tensor is float32 \\[1, 12\\], expected float32 \\[1, 8\\]"),
        "c": (actor12_tflite, lambda m: m["input"].update(layout="gate"),
              "input.layout 'gate' has 8 inputs but input.shape is \\[1, 12\\]"),
        "d": (actor12_tflite, lambda m: m["input"].update(layout="other"),
              "input.layout must be one of"),
        "e": (actor12_tflite, lambda m: m["input"].update(names=["x"] * 12),
              "input.names"),
        "f": (actor12_tflite, lambda m: m["input"].update(shape=[1, 9]),
              "declares input shape \\[1, 9\\]"),
    }
    for key, (src, change, msg) in cases.items():
        (tmp_path / key).mkdir()
        with pytest.raises(PolicyLoadError, match=msg):
            load_controller(_variant(src, tmp_path / key, change))
