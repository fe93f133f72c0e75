"""Issue 22 through ROS: a ``rosmaster`` on a free port, the gate_sim node (``nodes/gate_sim_node``,
lockstep, ``_drones:=N``) and the bridge (:class:`gate_td3.bridge_env.GateBridgeVecEnv`) in a
child process (rospy is initialised once per process; this module's own process stays free of it):

* drone i through the node's namespaced topics equals drone i of the local backend's vectorised
  env for the same master seed (tests/test_lockstep_drones.py's comparison: outcomes and info
  identical, states within 1e-9, observations within 1e-6), on the single gate and on a course;
* the topics are the single vehicle's below ``/drone_<i>``; one drone keeps today's names; the
  bridge's batched option (``~commands`` / ``~states``) gives the same drones;
* a drone whose command never arrives: the node reports it by name (rosout and ``~fault``) and
  the bridge's BridgeTimeout names the drone and carries the node's report;
* a killed node: the trainer names the drone it waited for, keeps a checkpoint, exits 4, and
  ``--resume`` goes on with a new node;
* bad ``~drones`` (0, negative, not an integer, more than 64): the node exits 2 naming it;
* the trainer's simulator model reaches the node (the ros backend sends it with every reset):
  drone i is drone i of the local backend with the trainer's model, not the node's own; a
  model whose period (ts_s) is not the node's stops the backend before it starts, naming it.

``python tests/test_lockstep_drones_ros.py check|fault ...`` is the child's entry point.
"""
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NODE = str(ROOT / "src" / "gate_sim" / "nodes" / "gate_sim_node")
EXIT_BAD_PARAM = 2


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def master(tmp_path):
    pytest.importorskip("rospy")
    if shutil.which("rosmaster") is None:
        pytest.fail("rosmaster not installed: source scripts/env.sh", pytrace=False)
    port = _free_port()
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:%d" % port,
               ROS_HOME=str(tmp_path), ROS_LOG_DIR=str(tmp_path))
    proc = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    import rosgraph

    deadline = time.monotonic() + 20.0
    while not rosgraph.is_master_online(env["ROS_MASTER_URI"]):
        assert time.monotonic() < deadline and proc.poll() is None, "rosmaster did not start"
        time.sleep(0.05)
    rosgraph.Master("/test", master_uri=env["ROS_MASTER_URI"]).setParam("/use_sim_time", True)
    started = []

    def node(*args):
        p = subprocess.Popen([sys.executable, NODE, "__name:=gate_sim"] + list(args), env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        started.append(p)
        return p

    yield env, node
    for p in started:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    proc.terminate()
    proc.wait(10)


def _child(env, *args, timeout=240):
    out = subprocess.run([sys.executable, __file__] + [str(a) for a in args], env=env,
                         capture_output=True, text=True, timeout=timeout, cwd=str(ROOT))
    text = out.stdout + out.stderr
    assert out.returncode == 0, text
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("drones, course, observation, steps, repeat, batched", [
    (4, "", "gate", 400, 1, 0), (4, "hairpin", "gate+next", 300, 1, 0), (32, "", "gate", 150, 3, 0),
    (1, "", "gate", 400, 1, 0), (32, "random:3", "gate+next", 300, 1, 1)])
def test_drone_i_through_ros_is_drone_i_of_the_local_backend(master, drones, course,
                                                            observation, steps, repeat, batched):
    env, node = master
    args = ["_drones:=%d" % drones, "_stochastic:=true", "_seed:=7"]
    if course:
        args.append("_course:=%s" % course)
    else:
        args += ["_gate_x:=1.0", "_gate_y:=-0.5", "_gate_z:=1.5", "_gate_yaw:=0.4"]
    node(*args)
    res = _child(env, "check", drones, course or "-", observation, steps, repeat, batched)
    assert res["ends"] >= 1, res
    assert res["disagreements"] == 0, res
    topics = set(res["topics"])
    if drones == 1:
        assert "/mavros/setpoint_velocity/cmd_vel" in topics
        assert not any(t.startswith("/drone_") for t in topics)
    else:
        for i in (0, drones - 1):
            for t in ("/drone_%d/mavros/setpoint_velocity/cmd_vel" % i,
                      "/drone_%d/vrpn_client_node/drone/pose" % i,
                      "/drone_%d/mavros/local_position/velocity_local" % i,
                      "/gate_sim/drone_%d/outcome" % i):
                assert t in topics, (t, sorted(topics)[:20])
        assert "/mavros/setpoint_velocity/cmd_vel" not in topics


def test_a_missing_command_is_named_by_the_node_and_the_bridge(master):
    env, node = master
    node("_drones:=3", "_drone_timeout:=0.3")
    res = _child(env, "fault", 3)
    assert "drone 0 of 3 (drone_0)" in res["error"], res
    assert "the node reports: gate_sim: no command from drone_1 within 0.3 s" in res["error"], res
    assert res["faults"] and "drone_1" in res["faults"][0] and "drone_2" not in res["faults"][0]


def test_a_killed_node_stops_the_trainer_with_a_resumable_checkpoint(master, tmp_path):
    """``train --backend ros`` on a 2-drone node: the node is killed mid-run; the trainer names
    the drone it waited for, saves its checkpoint, exits 4; ``--resume`` on a new node goes on."""
    env, node = master
    run = str(tmp_path / "run")
    tiny = ["--set", "eval_episodes=4", "--set", "learning_starts=40", "--set",
            "demo_decisions=20", "--set", "batch_size=16", "--set", "eval_every_s=1000",
            "--set", "report_episodes=0"]
    sim = node("_drones:=2", "_stochastic:=true")
    train = [sys.executable, "-m", "gate_td3.train", "--preset", "default", "--backend", "ros"]
    trainer = subprocess.Popen(train + ["--steps", "100000000", "--run-dir", run] + tiny,
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, cwd=str(ROOT))
    try:
        deadline = time.monotonic() + 60.0
        while "drones 2" not in _log(trainer, deadline):
            assert trainer.poll() is None and time.monotonic() < deadline, "trainer did not start"
        time.sleep(3.0)  # some training
        sim.kill()
        out, _ = trainer.communicate(timeout=60)
    finally:
        if trainer.poll() is None:
            trainer.kill()
    out = trainer._seen + out
    assert trainer.returncode == 4, out
    import re

    named = re.search(r"train: error: drone (\d) of 2 \(drone_(\d)\): no new message on "
                      r"/drone_(\d)/", out)
    assert named and len(set(named.groups())) == 1, out
    assert "checkpoint saved in %s" % run in out and "Traceback" not in out, out
    assert os.path.isfile(os.path.join(run, "checkpoint.pt"))
    node("_drones:=2", "_stochastic:=true")
    done = subprocess.run([sys.executable, "-m", "gate_td3.train", "--resume", run, "--steps",
                           "1"], env=env, capture_output=True, text=True, timeout=120,
                          cwd=str(ROOT))
    text = done.stdout + done.stderr
    assert done.returncode == 0, text
    assert "resumed %s" % run in text and "drones 2" in text, text


def _log(proc, deadline):
    """The process's output so far (one line more per call; kept in ``proc._seen``)."""
    if not hasattr(proc, "_seen"):
        proc._seen = ""
    import select

    r, _, _ = select.select([proc.stdout], [], [], max(deadline - time.monotonic(), 0.0))
    if r:
        proc._seen += proc.stdout.readline()
    return proc._seen


@pytest.mark.parametrize("drones", [1, 4])
def test_the_trainers_sim_config_reaches_the_node(master, drones):
    """Issue 22 item 4: gate_td3.backends.make_backend("ros", cfg) with the robust preset's
    randomisation on a node whose own model is deterministic."""
    env, node = master
    node("_drones:=%d" % drones, "_stochastic:=false", "_seed:=3", "_gate_x:=1.0",
         "_gate_yaw:=0.4")
    res = _child(env, "config", drones)
    assert res["ends"] >= 1 and res["disagreements"] == 0, res
    assert res["tau_outside_node_model"], res


def test_a_model_the_node_cannot_fly_stops_the_backend_naming_it(master, tmp_path):
    env, node = master
    cfg = tmp_path / "ts.yaml"
    cfg.write_text("ts_s: 0.01\n")
    node("_sim_config:=%s" % cfg)
    res = _child(env, "refused")
    assert "ts_s 0.02 s" in res["error"] and "0.01 s" in res["error"], res


@pytest.mark.parametrize("value, why", [("0", ">= 1"), ("-2", ">= 1"), ("abc", "integer"),
                                        ("65", "<= 64"), ("2.5", "integer")])
def test_bad_drones_exit_2_with_the_reason(master, value, why):
    _, node = master
    p = node("_drones:=%s" % value)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == EXIT_BAD_PARAM, out
    assert "~drones" in out and why in out, out
    assert "Traceback" not in out


# -- the child process ------------------------------------------------------------------------
def _connect(drones, **kw):
    from gate_td3.bridge_env import GateBridgeVecEnv, node_params_kwargs

    _wait_node()
    return GateBridgeVecEnv(drones, timeout_s=kw.pop("timeout_s", 10.0),
                            **node_params_kwargs("/gate_sim"), **kw)


def _wait_node():
    import rospy

    from gate_td3.bridge_env import ensure_ros_node

    ensure_ros_node("drones_check")
    deadline = time.monotonic() + 30.0
    while True:  # the node's service is up once it has read its params
        try:
            rospy.wait_for_service("/gate_sim/reset", 1.0)
            break
        except rospy.ROSException:
            assert time.monotonic() < deadline, "no /gate_sim/reset"


def _check(drones, course, observation, steps, repeat, batched=0):
    import rosgraph

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_lockstep_drones import compare_with_local, local_twin

    course = None if course == "-" else course
    kw = {} if course is None else {"course": course, "observation": observation}
    if batched:  # the batched option (one ~commands and one ~states message per period)
        kw["batched"] = True
    ros = _connect(drones, **kw)
    local, cfg = local_twin(drones, course, observation, True, 11)
    ends, outcomes = compare_with_local(ros, local, cfg.seed, steps, repeat)
    pubs, subs, _ = rosgraph.Master("/drones_check").getSystemState()
    topics = sorted({t for t, _ in pubs} | {t for t, _ in subs})
    disagreements = sum(e.disagreements for e in ros.envs)
    ros.close()
    return {"ends": ends, "outcomes": sorted(outcomes), "topics": topics,
            "disagreements": disagreements}


def _config(drones):
    """make_backend("ros") with the robust preset's model against local_backend of the same."""
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_lockstep_drones import TRAINER_SIM, compare_with_local

    from gate_sim.core import spec
    from gate_td3.backends import local_backend, make_backend
    from gate_td3.config import TrainConfig

    _wait_node()
    cfg = TrainConfig(num_envs=drones, stochastic=True, seed=11, sim=TRAINER_SIM)
    ros = make_backend("ros", cfg, timeout_s=10.0, batched=False)
    envs = ros.envs
    ends, _ = compare_with_local(ros, local_backend(cfg), cfg.seed, 200, 3)
    # the last episodes' response times: the trainer's range, some outside the paper's
    tau = np.array([e._tau for e in envs])
    lo, hi = np.asarray(cfg.sim["tau_low_s"]), np.asarray(cfg.sim["tau_high_s"])
    assert ((tau >= lo - 1e-12) & (tau <= hi + 1e-12)).all(), tau
    out = ((tau < np.asarray(spec.TAU_LOW_S)) | (tau > np.asarray(spec.TAU_HIGH_S))).any()
    disagreements = sum(e.disagreements for e in envs)
    ros.close()
    return {"ends": ends, "disagreements": disagreements, "tau_outside_node_model": bool(out)}


def _refused():
    from gate_td3.backends import make_backend
    from gate_td3.config import TrainConfig

    _wait_node()
    try:
        make_backend("ros", TrainConfig(num_envs=1), timeout_s=10.0, batched=False)
    except ValueError as e:
        return {"error": str(e)}
    return {"error": ""}


def _fault(drones):
    import numpy as np

    from gate_td3.bridge_env import BridgeTimeout

    ros = _connect(drones, timeout_s=2.0)
    ros.reset(seed=0)
    ros.envs[1]._publish_command = lambda *command: None  # drone 1's command never goes out
    try:
        ros.step(np.zeros((drones, 4), np.float32))
    except BridgeTimeout as e:
        return {"error": str(e), "faults": ros.node_faults}
    return {"error": "", "faults": ros.node_faults}


if __name__ == "__main__":
    what, rest = sys.argv[1], sys.argv[2:]
    if what == "check":
        result = _check(int(rest[0]), rest[1], rest[2], int(rest[3]), int(rest[4]),
                        int(rest[5]))
    elif what == "config":
        result = _config(int(rest[0]))
    elif what == "refused":
        result = _refused()
    else:
        result = _fault(int(rest[0]))
    print(json.dumps(result))
    sys.stdout.flush()
    os._exit(0)  # rospy's threads
