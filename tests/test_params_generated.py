"""Each ROS parameter declared once (issue 18 item 4): the checked-in config/*.yaml and the
docs/flight.md tables are what scripts/gen_params.py generates from the declarations
(gate_sim.ros.param_decl), and the declarations cover every parameter the nodes read."""
import dataclasses
import importlib.util
import json
from pathlib import Path

import pytest
import yaml

from gate_policy import node_params
from gate_policy.flight import FlightParams
from gate_sim.ros import param_decl, sim_params

ROOT = Path(__file__).resolve().parents[1]


def _gen():
    spec = importlib.util.spec_from_file_location("gen_params", ROOT / "scripts" / "gen_params.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_checked_in_files_are_generated_from_the_declarations():
    assert _gen().stale() == [], "run python3 scripts/gen_params.py"


def test_a_changed_declaration_makes_the_files_stale(monkeypatch):
    changed = tuple(dataclasses.replace(p, default=0.3) if getattr(p, "name", "") == "rate"
                    else p for p in node_params.PARAMS)
    monkeypatch.setattr(node_params, "PARAMS", changed)
    assert _gen().stale() == ["docs/flight.md", "src/gate_policy/config/gate_policy.yaml"]


def _names(table):
    names = [p.name for p in param_decl.only_params(table)]
    assert len(names) == len(set(names)), "a parameter declared twice"
    return set(names)


def _read_names(read):
    """The parameter names a reader asks ``get`` for."""
    asked = set()
    read(lambda name, default=None: asked.add(name) or default)
    return asked


def test_flight_node_declares_every_param_it_reads():
    declared = _names(node_params.PARAMS)
    flight = {f.name for f in dataclasses.fields(FlightParams)} - set(node_params.NOT_PARAMS)
    assert flight <= declared
    assert set(param_decl.field_params(FlightParams)) == flight
    assert _read_names(node_params.read_params) == declared


def test_gate_sim_node_declares_every_param_it_reads():
    declared = _names(sim_params.PARAMS)
    asked = _read_names(sim_params.read_params) | _read_names(sim_params.read_realtime_params)
    assert asked == declared


def test_step_test_node_declares_every_param_it_reads():
    from gate_policy import step_test_node
    from gate_policy.step_test import StepTestParams

    declared = _names(step_test_node.PARAMS)
    assert {f.name for f in dataclasses.fields(StepTestParams)} <= declared
    assert _read_names(step_test_node.read_params) == declared
    # with nothing set the node gets the declared defaults
    params, settings = step_test_node.read_params({}.get)
    assert params == StepTestParams()
    assert settings["rate"] == param_decl.defaults(step_test_node.PARAMS)["rate"]


def test_cmd_vel_marker_declares_every_param_it_reads():
    from gate_policy import cmd_vel_marker
    from gate_sim.ros.interface import ParamError

    assert _read_names(cmd_vel_marker.read_params) == _names(cmd_vel_marker.PARAMS)
    p = cmd_vel_marker.read_params({}.get)
    assert (p["scale"], p["rate"], p["lifetime"]) == (0.5, 20.0, 0.5)
    assert p["pose_topic"] == "/vrpn_client_node/drone/pose"
    with pytest.raises(ParamError, match="scale"):
        cmd_vel_marker.read_params({"scale": 0.0}.get)
    with pytest.raises(ParamError, match="rate"):
        cmd_vel_marker.read_params({"rate": "fast"}.get)


def _norm(settings):
    """Settings comparable across tuples and lists (a dict: as JSON text)."""
    if isinstance(settings, dict):
        return json.dumps(settings, default=repr, sort_keys=True)
    return settings


@pytest.mark.parametrize("rel, read", [
    ("src/gate_policy/config/gate_policy.yaml", node_params.read_params),
    ("src/gate_sim/config/gate_sim.yaml", sim_params.read_params),
    ("src/gate_sim/config/gate_sim.yaml", sim_params.read_realtime_params),
])
def test_yaml_values_are_the_declared_and_built_in_defaults(rel, read):
    """What roslaunch <rosparam> loads is the declaration's default, and the node reading it
    gets the same settings as with nothing set."""
    cfg = yaml.safe_load((ROOT / rel).read_text())
    table = node_params.PARAMS if "gate_policy" in rel else sim_params.PARAMS
    written = {p.name: p.default for p in param_decl.only_params(table) if p.yaml == "value"}
    assert cfg == json.loads(json.dumps(written))  # tuples as yaml lists
    assert _norm(read(cfg.get)) == _norm(read({}.get))


def test_yaml_value_round_trips():
    for value in ["", "map", "AUTO.LOITER", "true", "~/x.tflite", 0, 0.05, True, {}, [],
                  ((-10.0, 2.0), (-3.0, 3.0)), {"kp_x": 0.5}, "a: b", "-1"]:
        want = [list(r) for r in value] if isinstance(value, tuple) else value
        assert yaml.safe_load("v: %s" % param_decl.yaml_value(value))["v"] == want, value
