"""flight.launch and vehicle.launch without a master and without mavros (issue 10: the launch
split): each configuration is loaded with roslaunch's own loader (``roslaunch --dump-params``
does the same), in a subprocess whose ROS_PACKAGE_PATH adds stand-in ``mavros`` and
``vrpn_client_ros`` packages (a package.xml and the one launch file each, recording their args as
params).

* ``flight.launch`` (sim): the realtime gate_sim and the policy node, neither ``required`` (a
  dying policy node leaves the PX4 stand-in running), gate at the origin, ``~sim`` true;
* ``sim:=false``: only the policy node, ``~sim`` false; the gate pose has no default: a missing
  one stops the launch while it is read, naming the args; ``vehicle:=true`` adds vehicle.launch;
* ``vehicle.launch``: mavros px4.launch, the VRPN client, the relay, no policy node; without
  mavros it stops with require_package's explanation.
* issue 18 item 5 (no logic in launch XML): ``sim_train.launch`` passes its args to the trainer
  as private params and the trainer builds the command line the launch file's ``$(eval)`` used to
  build (written out below); ``gate_sim.launch`` passes ``start`` as text and the node reads it
  as the YAML list the launch file used to set.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from workspace import require

require("roslaunch")

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "src" / "gate_bringup" / "launch"
GATE = ["gate_x:=1.0", "gate_y:=-0.5", "gate_z:=1.5", "gate_yaw:=0.3"]

LOAD = r"""
import json, sys
import roslaunch.config
path, args = sys.argv[1], sys.argv[2:]
cfg = roslaunch.config.load_config_default([(path, args)], None)
print(json.dumps({
    "nodes": [{"name": n.namespace + n.name, "package": n.package, "type": n.type,
               "required": bool(n.required), "args": n.args} for n in cfg.nodes],
    "params": {k: v.value for k, v in cfg.params.items()},
}))
"""

STANDINS = {
    "mavros": ("px4.launch", """<launch>
  <arg name="fcu_url"/> <arg name="gcs_url" default=""/>
  <param name="/standin/mavros/fcu_url" value="$(arg fcu_url)"/>
  <param name="/standin/mavros/gcs_url" value="$(arg gcs_url)"/>
  <node pkg="mavros" type="mavros_node" name="mavros"/>
</launch>"""),
    "vrpn_client_ros": ("sample.launch", """<launch>
  <arg name="server" default="localhost"/>
  <node pkg="vrpn_client_ros" type="vrpn_client_node" name="vrpn_client_node">
    <param name="server" value="$(arg server)"/>
  </node>
</launch>"""),
}


@pytest.fixture(scope="module")
def standins(tmp_path_factory):
    base = tmp_path_factory.mktemp("standin_pkgs")
    for pkg, (launch, text) in STANDINS.items():
        d = base / pkg
        (d / "launch").mkdir(parents=True)
        (d / "package.xml").write_text(
            '<?xml version="1.0"?><package format="2"><name>%s</name><version>0.0.0</version>'
            '<description>stand-in</description><maintainer email="a@b.c">t</maintainer>'
            '<license>BSD</license><buildtool_depend>catkin</buildtool_depend></package>' % pkg)
        (d / "launch" / launch).write_text(text)
    return base


def load(launch, args, standins=None):
    """``(returncode, dict or None, stderr)`` of loading ``launch`` with ``args``."""
    env = dict(os.environ)
    if standins is not None:
        env["ROS_PACKAGE_PATH"] = "%s:%s" % (standins, env.get("ROS_PACKAGE_PATH", ""))
    proc = subprocess.run([sys.executable, "-c", LOAD, str(LAUNCH / launch)] + list(args),
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          timeout=120)
    data = json.loads(proc.stdout) if proc.returncode == 0 else None
    return proc.returncode, data, proc.stderr


def _getter(params, node):
    return lambda name, default=None: params.get(node + name, default)


def node_gate(params, node):
    """The gate pose the node reads from the dumped params (gate_sim.ros.interface.gate_pose)."""
    from gate_sim.ros import interface

    g = interface.gate_pose(_getter(params, node))
    return g.x, g.y, g.z, g.yaw


def node_settings(params):
    """The policy node's settings from the dumped params (gate_policy.node_params.read_params)."""
    from gate_policy import node_params

    return node_params.read_params(_getter(params, "/gate_policy/"))


def names(data):
    return {n["name"]: n for n in data["nodes"]}


def test_sim_defaults_start_the_sim_and_the_policy_node_none_required():
    rc, data, err = load("flight.launch", [])
    assert rc == 0, err
    nodes = names(data)
    assert set(nodes) == {"/gate_sim", "/gate_policy"}
    assert not any(n["required"] for n in nodes.values()), nodes
    p = data["params"]
    assert p["/gate_policy/sim"] is True and p["/gate_sim/mode"] == "realtime"
    # the gate args are empty (issue 18 item 5: no $(eval) picks the params): the nodes read
    # empty as unset, the 0.0 the launch file's old sim defaults gave
    for node in ("/gate_policy/", "/gate_sim/"):
        assert [p[node + k] for k in ("gate_x", "gate_y", "gate_z", "gate_yaw")] == [""] * 4
        assert tuple(node_gate(p, node)) == (0.0, 0.0, 0.0, 0.0)
    rc, data, err = load("flight.launch", GATE + ["controller:=pd", "auto_offboard:=true"])
    assert rc == 0, err
    p = data["params"]
    assert p["/gate_policy/gate_yaw"] == 0.3 and p["/gate_sim/gate_z"] == 1.5
    assert tuple(node_gate(p, "/gate_policy/")) == (1.0, -0.5, 1.5, 0.3)
    assert p["/gate_policy/auto_arm"] is True  # default: sim and auto_offboard


def test_vehicle_policy_side_only(standins):
    rc, data, err = load("flight.launch", ["sim:=false"] + GATE, standins)
    assert rc == 0, err
    nodes = names(data)
    assert set(nodes) == {"/gate_policy"}, nodes  # no mavros, no VRPN: vehicle.launch has them
    assert not nodes["/gate_policy"]["required"]
    p = data["params"]
    assert p["/gate_policy/sim"] is False and p["/gate_policy/gate_z"] == 1.5
    assert p["/gate_policy/auto_arm"] is False
    # it does not need mavros at all
    rc, data, err = load("flight.launch", ["sim:=false"] + GATE)
    assert rc == 0, err


@pytest.mark.parametrize("missing", ["gate_x", "gate_y", "gate_z", "gate_yaw"])
def test_vehicle_gate_pose_must_be_given(missing, standins):
    args = ["sim:=false"] + [a for a in GATE if not a.startswith(missing + ":=")]
    rc, data, err = load("flight.launch", args, standins)
    assert rc != 0 and data is None
    assert "sim:=false has no default gate pose: missing %s" % missing in err, err
    rc, _, err = load("flight.launch", ["sim:=false"], standins)
    assert rc != 0 and "missing gate_x gate_y gate_z gate_yaw" in err, err


def test_vehicle_true_includes_vehicle_launch(standins):
    rc, data, err = load("flight.launch", ["sim:=false", "vehicle:=true", "fcu_url:=/dev/x:921",
                                           "vrpn_server:=10.0.0.5", "vision_pose:=true",
                                           "body:=quad"] + GATE, standins)
    assert rc == 0, err
    nodes = names(data)
    assert set(nodes) == {"/gate_policy", "/mavros", "/vrpn_client_node", "/vision_pose_relay"}
    assert data["params"]["/standin/mavros/fcu_url"] == "/dev/x:921"
    assert data["params"]["/vrpn_client_node/server"] == "10.0.0.5"
    assert nodes["/vision_pose_relay"]["args"].split() == ["/vrpn_client_node/quad/pose",
                                                           "/mavros/vision_pose/pose"]


def test_vehicle_launch_alone(standins):
    rc, data, err = load("vehicle.launch", ["fcu_url:=udp://:14540", "gcs_url:=udp://@10.0.0.9",
                                            "mocap:=none"], standins)
    assert rc == 0, err
    nodes = names(data)
    assert set(nodes) == {"/mavros"}  # mocap:=none, vision_pose false: no VRPN client, no relay
    assert data["params"]["/standin/mavros/gcs_url"] == "udp://@10.0.0.9"
    rc, data, err = load("vehicle.launch", ["vision_pose:=true"], standins)
    assert rc == 0 and set(names(data)) == {"/mavros", "/vrpn_client_node", "/vision_pose_relay"}


def test_vehicle_launch_without_mavros_explains():
    rc, _, err = load("vehicle.launch", [])
    assert rc != 0 and "ROS package 'mavros' is not installed" in err, err


def test_every_vehicle_arg_of_flight_launch_reaches_vehicle_launch():
    import xml.etree.ElementTree as ET

    flight = {a.get("name") for a in ET.parse(LAUNCH / "flight.launch").getroot().findall("arg")}
    vehicle = {a.get("name")
               for a in ET.parse(LAUNCH / "vehicle.launch").getroot().findall("arg")}
    assert vehicle <= flight, vehicle - flight
    inc = [i for i in ET.parse(LAUNCH / "flight.launch").getroot().iter("include")
           if i.get("file", "").endswith("vehicle.launch")]
    assert len(inc) == 1 and {a.get("name") for a in inc[0].iter("arg")} == vehicle


def test_course_arg_reaches_the_sim_and_the_node_and_replaces_the_gate_args(standins):
    """issue 11: flight.launch course:=NAME|FILE in the simulator (the realtime gate_sim flies the
    same course) and on the vehicle (no gate args needed; the node gets only the course)."""
    rc, data, err = load("flight.launch", ["course:=slalom", "controller:=pd"])
    assert rc == 0, err
    p = data["params"]
    assert p["/gate_policy/course"] == "slalom" and p["/gate_sim/course"] == "slalom"
    # the gate args pass through empty (the old XML left them out); the node reads the course
    # and reports no gate param as ignored
    assert all(p["/gate_policy/gate_" + k] == "" for k in ("x", "y", "z", "yaw"))
    assert node_settings(p)["ignored"] == [] and node_settings(p)["course"].name == "slalom"
    # a gate arg given with a course reaches the node, which names it as ignored (it was dropped)
    rc, data, err = load("flight.launch", ["course:=slalom", "gate_x:=2.0"])
    assert rc == 0, err
    assert node_settings(data["params"])["ignored"] == ["gate_x"]
    rc, data, err = load("flight.launch", ["sim:=false", "course:=/lab/course.yaml"], standins)
    assert rc == 0, err
    assert set(names(data)) == {"/gate_policy"}
    p = data["params"]
    assert p["/gate_policy/course"] == "/lab/course.yaml" and p["/gate_policy/sim"] is False
    assert all(p["/gate_policy/gate_" + k] == "" for k in ("x", "y", "z", "yaw")), sorted(p)
    assert p["/gate_flight/gate_pose"] == "course given"  # require_args skips the gate check
    # the single gate is unchanged: course empty, the gate args reach both nodes
    rc, data, err = load("flight.launch", GATE)
    assert rc == 0, err
    p = data["params"]
    assert p["/gate_policy/course"] == "" and p["/gate_policy/gate_x"] == 1.0


#: sim_train.launch's trainer command line as the launch file's old ``$(eval)`` built it (issue 18
#: item 5, dumped from 2be657f), for the args beside it; now the trainer builds it from its
#: private params (gate_td3.cli_args.launch_train_argv).
OLD_TRAINER_ARGV = [
    ([], ["--preset", "default", "--backend", "ros", "--stochastic"]),
    (["steps:=400", "seed:=3", "run_dir:=/tmp/gate_sim_train_test_x", "bridge_timeout:=15.0",
      "extra_args:=--set eval_episodes=20 --set learning_starts=20"],  # as sim_train.test
     ["--preset", "default", "--backend", "ros", "--steps", "400", "--seed", "3", "--stochastic",
      "--run-dir", "/tmp/gate_sim_train_test_x", "--set", "eval_episodes=20", "--set",
      "learning_starts=20"]),
    (["backend:=local", "course:=random:5", "stochastic:=false", "steps:=1000", "seed:=7",
      "sim_config:=/a b/s.yaml", "run_dir:=/tmp/r 1", "preset:=robust",
      "extra_args:=--minutes 2.5 --set 'tau=[0.1, 0.2]'"],
     ["--preset", "robust", "--backend", "local", "--steps", "1000", "--seed", "7",
      "--deterministic", "--set", "course=random:5", "--run-dir", "/tmp/r 1", "--sim-config",
      "/a b/s.yaml", "--minutes", "2.5", "--set", "tau=[0.1, 0.2]"]),
    (["stochastic:=0", "seed:=0", "course:=slalom", "preset:=course"],
     ["--preset", "course", "--backend", "ros", "--seed", "0", "--deterministic", "--set",
      "course=slalom"]),
]


@pytest.mark.parametrize("args, old_argv", OLD_TRAINER_ARGV)
def test_sim_train_trainer_builds_the_old_command_line(args, old_argv):
    from gate_td3.cli_args import LAUNCH_PARAMS, launch_train_argv

    rc, data, err = load("sim_train.launch", args)
    assert rc == 0, err
    trainer = names(data)["/trainer"]
    assert (trainer["type"], trainer["args"], trainer["required"]) == ("train", "--from-params",
                                                                       True)
    p = data["params"]
    assert launch_train_argv(**{n: p["/trainer/" + n] for n in LAUNCH_PARAMS}) == old_argv
    from gate_td3.backends import bridge_timeout
    from gate_td3.bridge_env import DEFAULT_TIMEOUT_S

    assert bridge_timeout(p["/trainer/bridge_timeout"]) == (
        15.0 if "bridge_timeout:=15.0" in args else DEFAULT_TIMEOUT_S)
    assert ("/gate_sim" in names(data)) == ("backend:=local" not in args)


@pytest.mark.parametrize("value, expected", [("", 5.0), (None, 5.0), ("  ", 5.0), (15, 15.0),
                                             ("2.5", 2.5), (0, None), ("-1", None),
                                             ("soon", None), ("inf", None), ("nan", None)])
def test_the_trainer_reads_bridge_timeout_empty_as_the_default(value, expected):
    from gate_td3.backends import bridge_timeout

    if expected is None:
        with pytest.raises(ValueError, match="bridge_timeout"):
            bridge_timeout(value)
    else:
        assert bridge_timeout(value) == expected


@pytest.mark.parametrize("start, old, expected", [
    ("", None, None), ("[-5.0, 0.0, 0.5, 0.0]", [-5.0, 0.0, 0.5, 0.0], [-5.0, 0.0, 0.5, 0.0]),
    ("[1, 2, 3, 0]", [1, 2, 3, 0], [1, 2, 3, 0]),
    ("1.0, 2.0, 3.0, 0.5", "1.0, 2.0, 3.0, 0.5", [1.0, 2.0, 3.0, 0.5])])
def test_gate_sim_reads_start_as_the_launch_file_set_it(start, old, expected):
    """The old ``<param if="$(eval start != '')" type="yaml">``: no ~start for an empty arg, else
    the arg as YAML; now the node gets the text and reads the same start."""
    from gate_sim.ros.sim_params import read_realtime_params

    rc, data, err = load("gate_sim.launch", ["mode:=realtime", "start:=" + start])
    assert rc == 0, err
    p = {k[len("/gate_sim/"):]: v for k, v in data["params"].items()}
    assert p["start"] == start
    assert read_realtime_params(p.get).start == read_realtime_params(
        ({} if old is None else {"start": old}).get).start
    assert read_realtime_params(p.get).start == expected


@pytest.mark.parametrize("args, node_drones, trainer_set", [
    ([], 32, None), (["preset:=paper"], 1, None), (["preset:=course"], 32, None),
    (["extra_args:=--set eval_episodes=20 --set num_envs=8"], 8, "num_envs=8"),
    (["drones:=4"], 4, "num_envs=4"), (["drones:=32", "preset:=course"], 32, "num_envs=32"),
    (["drones:=1"], 1, "num_envs=1"), (["drones:=4", "backend:=local"], None, "num_envs=4")])
def test_sim_train_drones_reaches_the_node_and_the_trainer(args, node_drones, trainer_set):
    """Issue 22: drones:=N is the gate_sim node's ~drones and the trainer's --set num_envs=N;
    empty (the default) gives the node the trainer's num_envs (the preset's, or extra_args'
    --set num_envs) and leaves the trainer's alone."""
    from gate_sim.ros.sim_params import read_params
    from gate_td3.cli_args import LAUNCH_PARAMS, OPTIONAL_LAUNCH_PARAMS, launch_train_argv

    rc, data, err = load("sim_train.launch", args)
    assert rc == 0, err
    p = data["params"]
    argv = launch_train_argv(**{n: p["/trainer/" + n]
                                for n in LAUNCH_PARAMS + OPTIONAL_LAUNCH_PARAMS})
    if trainer_set is None:
        assert "num_envs" not in " ".join(argv)
    else:
        assert argv[argv.index(trainer_set) - 1] == "--set"
    if node_drones is None:
        assert "/gate_sim" not in names(data)
    else:
        assert read_params(_getter(p, "/gate_sim/")).drones == node_drones


def test_sim_train_with_a_bad_preset_stops_while_the_launch_is_read():
    rc, data, err = load("sim_train.launch", ["preset:=nope"])
    assert rc != 0 and data is None
    assert "unknown preset 'nope'" in err and "num_envs" in err, err


def test_flight_launch_sim_flies_one_drone_on_the_plain_topics():
    from gate_sim.ros.sim_params import read_params

    rc, data, err = load("flight.launch", GATE)
    assert rc == 0, err
    assert read_params(_getter(data["params"], "/gate_sim/")).drones == 1


@pytest.mark.parametrize("args, expected", [([], False), (["bridge_batch:=true"], True)])
def test_sim_train_bridge_batch_reaches_the_trainer(args, expected):
    from gate_td3.backends import bridge_batch

    rc, data, err = load("sim_train.launch", ["drones:=4"] + args)
    assert rc == 0, err
    assert bridge_batch(data["params"]["/trainer/bridge_batch"]) is expected
    for bad in ("yes", 2):
        with pytest.raises(ValueError, match="bridge_batch"):
            bridge_batch(bad)
