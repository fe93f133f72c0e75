"""ROS training-bridge rows: steps/s through :class:`gate_td3.bridge_env.GateBridgeEnv` and
the ros backend's :class:`gate_td3.bridge_env.GateBridgeVecEnv` (one drone) in lockstep mode
with ``/use_sim_time`` and ``/clock``, as in ``sim_train.launch``, without learning (``steer``
policy, resets in the timed loop); and
drone-steps/s through :class:`gate_td3.bridge_env.GateBridgeVecEnv` over a 32-drone node on the
per-drone topics (issue 22; the row starts that node, :class:`DronesNode`).

The rows need a lockstep gate_sim node; ``python -m benchmarks.bridge [--quick]`` (and
``python -m benchmarks``) start a private ``roscore`` + node (:class:`PrivateGraph`) when none is
reachable.
"""
from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time

from gate_sim.ros.interface import SIM_NODE_NAME

from . import sim, table

NODE = "/" + SIM_NODE_NAME


def node_reachable():
    """True if a master answers and it has a lockstep ``/gate_sim`` node with its service."""
    import rosgraph

    if not rosgraph.is_master_online():
        return False
    master = rosgraph.Master("/gate_bench")
    try:
        master.lookupService(NODE + "/reset")
    except Exception:
        return False
    mode = master.getParam(NODE + "/mode") if master.hasParam(NODE + "/mode") else "lockstep"
    return mode == "lockstep"


def _need_node():
    if not node_reachable():
        raise table.SkipRow("no lockstep gate_sim node at %s (python -m benchmarks.bridge "
                            "starts one)" % os.environ.get("ROS_MASTER_URI", "?"))


def _bridge():
    from gate_td3.bridge_env import GateBridgeEnv

    return GateBridgeEnv.from_node_params(NODE)


def bridge_env_rate(seconds):
    """GateBridgeEnv.step round trips (one command, one pose + velocity) per second."""
    _need_node()
    env = _bridge()
    rate, note = sim.single_rate(env, "steer", seconds, warmup=0.2)
    env.close()
    kind = "stochastic" if env.config.stochastic else "deterministic"
    return ("ROS bridge GateBridgeEnv.step (lockstep, %s, steer, /clock)" % kind, rate, "steps/s",
            note + "; %d outcome mismatches" % env.disagreements)


def bridge_vec_rate(seconds, repeat=5):
    """The ros backend's env on the one-drone node (``GateBridgeVecEnv(1)``), stepped as the
    trainer steps it: simulator periods per second."""
    _need_node()
    from gate_td3.bridge_env import GateBridgeVecEnv, node_params_kwargs

    env = GateBridgeVecEnv(1, node=NODE, **node_params_kwargs(NODE, 5.0))
    rate = _vec_rate(env, seconds, repeat)
    env.close()
    return ("ROS bridge GateBridgeVecEnv.step (1 drone, repeat %d, as the trainer)" % repeat,
            rate, "steps/s", "simulator periods (one command message each)")


def _vec_rate(env, seconds, repeat):
    """Drone-steps per second of ``env.step(steer, repeat)`` (a GateBridgeVecEnv)."""
    obs, _ = env.reset(seed=0)
    st = {"obs": obs}

    def step():
        before = int(env._length.sum())
        st["obs"], _, _, _, info = env.step(sim.steer_actions(st["obs"]), repeat)
        done = info.get("done_index")
        # periods of the drones that ended are counted in info (their length starts again)
        extra = 0 if done is None else int(info["episode_length"][done].sum())
        return int(env._length.sum()) - before + extra

    return table.time_loop(step, seconds, warmup=0.2)


#: the many-drone row's node (beside the one-drone /gate_sim on the same master: its drones'
#: topics are below /drone_<i>, its reset and outcomes below its own name)
DRONES_NODE = "/gate_sim_drones"


class DronesNode:
    """A lockstep gate_sim node of ``drones`` drones as :data:`DRONES_NODE` on the current
    master (``rosrun gate_sim gate_sim_node _drones:=N``), for the time of one row."""

    def __init__(self, drones, stochastic=True, timeout_s=30.0):
        self.drones, self.stochastic, self.timeout_s = int(drones), stochastic, timeout_s
        self.proc = None

    def __enter__(self):
        import rospy

        self.proc = subprocess.Popen(
            ["rosrun", "gate_sim", "gate_sim_node", "__name:=" + DRONES_NODE.strip("/"),
             "_drones:=%d" % self.drones, "_stochastic:=%s" % str(self.stochastic).lower()],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                last = "" if self.drones == 1 else "/drone_%d" % (self.drones - 1)
                rospy.wait_for_service(DRONES_NODE + last + "/reset", 0.5)
                return self
            except rospy.ROSException:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    self.__exit__()
                    raise RuntimeError("the %d-drone gate_sim node did not come up"
                                       % self.drones)

    def __exit__(self, *exc):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.proc = None


def bridge_drones_rate(seconds, drones=32, repeat=5, batched=False):
    """GateBridgeVecEnv.step(actions, repeat) over a ``drones``-drone lockstep node on the
    per-drone topics, as the trainer calls it (sim_train.launch drones:=32): drone-steps (one
    command message each) per second. ``batched``: the bridge's batched option (one command and
    one state message per period; the node's per-drone topics keep publishing)."""
    _need_node()  # the master of the bridge rows (and its /use_sim_time)
    from gate_td3.bridge_env import GateBridgeVecEnv, node_params_kwargs

    with DronesNode(drones):
        env = GateBridgeVecEnv(drones, node=DRONES_NODE, batched=batched,
                               **node_params_kwargs(DRONES_NODE, 5.0))
        n = env.num_envs
        rate = _vec_rate(env, seconds, repeat)
        env.close()
    if batched:
        return ("ROS bridge GateBridgeVecEnv.step (%d drones, batched option, repeat %d)"
                % (n, repeat), rate, "drone-steps/s",
                "one ~commands and one ~states message per period; the per-drone topics "
                "keep publishing")
    return ("ROS bridge GateBridgeVecEnv.step (%d drones, per-drone topics, repeat %d)"
            % (n, repeat), rate, "drone-steps/s",
            "simulator periods over all drones (one command message each); one node, /clock")


def bridge_drones_batched_rate(seconds):
    """:func:`bridge_drones_rate` with the batched option."""
    return bridge_drones_rate(seconds, batched=True)


def register_rows():
    """The bridge rows (group ``bridge``)."""
    table.register(bridge_env_rate, name="bridge env", group="bridge")
    table.register(bridge_vec_rate, name="bridge vec repeat 5", group="bridge")
    table.register(bridge_drones_rate, name="bridge 32 drones repeat 5", group="bridge")
    table.register(bridge_drones_batched_rate, name="bridge 32 drones batched repeat 5",
                   group="bridge")


# -- a private master and node -----------------------------------------------------------------


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PrivateGraph:
    """``roscore`` on a free port plus a lockstep gate_sim node; stopped by :meth:`stop`."""

    def __init__(self, stochastic=True, log=None):
        self.port = _free_port()
        self.uri = "http://127.0.0.1:%d" % self.port
        self.procs = []
        self.log = log or open(os.devnull, "w")
        self.stochastic = stochastic

    def start(self, timeout_s=30.0):
        import rosgraph

        os.environ["ROS_MASTER_URI"] = self.uri
        self.procs.append(subprocess.Popen(["roscore", "-p", str(self.port)], stdout=self.log,
                                           stderr=subprocess.STDOUT, start_new_session=True))
        deadline = time.monotonic() + timeout_s
        while not rosgraph.is_master_online(self.uri):
            if time.monotonic() > deadline or self.procs[0].poll() is not None:
                raise RuntimeError("roscore on port %d did not come up" % self.port)
            time.sleep(0.1)
        master = rosgraph.Master("/gate_bench", master_uri=self.uri)
        master.setParam("/use_sim_time", True)
        self.procs.append(subprocess.Popen(
            ["rosrun", "gate_sim", "gate_sim_node",
             "_stochastic:=%s" % str(self.stochastic).lower()],
            stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True))
        while not node_reachable():
            if time.monotonic() > deadline or self.procs[1].poll() is not None:
                raise RuntimeError("the gate_sim node did not come up")
            time.sleep(0.1)
        return self

    def stop(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in reversed(self.procs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        self.procs = []


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.bridge",
                                description="Throughput of the ROS training bridge.")
    p.add_argument("--quick", action="store_true", help="0.5 s per row instead of 3 s")
    p.add_argument("--seconds", type=float, default=None, help="time per row")
    p.add_argument("--deterministic", action="store_true", help="private node: deterministic model")
    args = p.parse_args(argv)
    seconds = args.seconds if args.seconds is not None else (0.5 if args.quick else 3.0)
    graph = None
    if not node_reachable():
        graph = PrivateGraph(stochastic=not args.deterministic).start()
        print("started roscore (%s) and a lockstep gate_sim node" % graph.uri)
    try:
        from gate_td3.bridge_env import ensure_ros_node

        ensure_ros_node("gate_bench")
        print(table.header(seconds))
        print()
        rows = [table.Row(bridge_env_rate, "bridge env", "bridge"),
                table.Row(bridge_vec_rate, "bridge vec repeat 5", "bridge"),
                table.Row(bridge_drones_rate, "bridge 32 drones repeat 5", "bridge"),
                table.Row(bridge_drones_batched_rate, "bridge 32 drones batched repeat 5",
                          "bridge")]
        print(table.format_table(table.run(seconds, rows=rows)))
    finally:
        if graph is not None:
            graph.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
