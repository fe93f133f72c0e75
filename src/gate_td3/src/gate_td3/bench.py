"""Benchmarks of the whole stack: ``python -m gate_td3.bench [--quick] [--train]`` (``make bench``).

One markdown table: the :mod:`gate_sim.bench` rows (simulator steps/s, single gymnasium env and
the vectorised env), then TD3 updates/s, TFLite inference time, the ROS bridge steps/s
(:mod:`gate_td3.bench_bridge`; skipped unless a ROS master with a lockstep gate_sim node is
reachable), the flight node's latency p50 / p99 (:mod:`gate_policy.bench_latency`, skipped while
that module is not there), and, behind ``--train`` because it takes minutes, the wall time for
the ``default`` preset to first reach 95 % success over 1000 stochastic evaluation episodes
(local backend; ``--train-ros`` through the ROS bridge, which needs the gate_sim node: see
README). Optional rows that cannot run here are listed as skipped, with the reason.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
import torch

from gate_sim import bench as simbench


def td3_update_rate(seconds, batch_size=256):
    """Critic updates/s (actor and targets every 2nd) on random data, paper networks."""
    from .td3 import TD3, ReplayBuffer

    torch.set_num_threads(min(2, os.cpu_count() or 1))
    agent = TD3(1e-3, 1e-3, 0.99, 5e-3)
    buf = ReplayBuffer(10_000, rng=np.random.default_rng(0))
    rng = np.random.default_rng(0)
    n = 10_000
    buf.add_batch(rng.normal(size=(n, 8)).astype(np.float32), rng.uniform(-1, 1, (n, 4)),
                  rng.normal(size=n), rng.normal(size=(n, 8)).astype(np.float32), np.zeros(n))
    for _ in range(5):
        agent.update(buf.sample(batch_size))
    count, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        agent.update(buf.sample(batch_size))
        count += 1
    dt = time.perf_counter() - t0
    return "TD3 updates (batch %d, 400-300 nets)" % batch_size, count / dt, "updates/s", \
        "%.1f ms per update, %d torch threads" % (1e3 * dt / count, torch.get_num_threads())


def tflite_inference(seconds):
    """Mean time of one TFLitePolicy call on an exported actor (the flight node's path)."""
    from gate_policy.tflite_policy import TFLitePolicy, bench_inference

    from .export import export_actor
    from .networks import Actor

    from .train import _redirect_fds

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "actor.tflite")
        torch.manual_seed(0)
        with _redirect_fds(os.path.join(d, "export.log")):  # the converter's progress lines
            export_actor(Actor(), path, {"bench": True})
        n = max(200, int(seconds * 20_000))
        us = bench_inference(path, n=n)
        runtime = TFLitePolicy(path).interpreter_module.split(".")[0]
    return "TFLite inference (TFLitePolicy, 1x8 -> 1x4)", us, "us/call", runtime


def time_to_policy(backend="local", target=0.95, max_minutes=15.0, seed=0, preset="default",
                   eval_every_s=15.0, verbose=True):
    """Train ``preset`` until evaluation success >= target over 1000 episodes.

    :return: (wall seconds to first reach target or None, steps, last evaluation row).
    """
    from .backends import make_backend
    from .config import make_config
    from .trainer import Trainer

    overrides = dict(seed=seed, eval_every_s=eval_every_s, eval_episodes=1000,
                     target_success=target, stop_at_success=target)
    if backend == "ros":
        overrides["num_envs"] = 1
    cfg = make_config(preset, overrides=overrides)
    env = make_backend(backend, cfg)

    def cb(tr, row):
        if verbose:
            print("  [%6.1f s] steps %8d  updates %6d  eval success %5.1f%%  time to gate %.2f s"
                  % (row["wall_s"], row["steps"], row["updates"], row["eval_success_pct"],
                     row["eval_time_to_gate_mean_s"]), file=sys.stderr, flush=True)

    tr = Trainer(cfg, env, callbacks=[cb])
    deadline = time.monotonic() + 60.0 * max_minutes
    tr.train(stop=lambda: time.monotonic() > deadline)
    if hasattr(env, "close"):
        env.close()
    return tr.first_solved_s, tr.steps, (tr.history[-1] if tr.history else {})


def _ttp_row(backend, seed, max_minutes):
    def row(seconds):
        if backend == "ros":
            try:
                import rosgraph

                if not rosgraph.is_master_online():
                    raise simbench.SkipRow("no ROS master (start sim_train.launch's gate_sim first)")
            except ImportError:
                raise simbench.SkipRow("rospy not installed")
        t, steps, last = time_to_policy(backend, seed=seed, max_minutes=max_minutes)
        note = "seed %d, %d steps, time to gate %.2f s" % (seed, steps, last.get("eval_time_to_gate_mean_s", float("nan")))
        if t is None:
            return "time to 95%% success (%s backend)" % backend, float("nan"), "s", \
                "not reached in %.0f min; " % max_minutes + note
        return "time to 95%% success (%s backend)" % backend, t, "s", note

    return row


def _guarded(func):
    """An optional row: a missing dependency or an unreachable service becomes a skipped row."""

    def row(seconds):
        try:
            return func(seconds)
        except simbench.SkipRow:
            raise
        except ImportError as e:
            raise simbench.SkipRow("not available here (%s)" % e)
        except Exception as e:  # e.g. no ROS master, a node that did not answer
            raise simbench.SkipRow("%s: %s" % (type(e).__name__, e))

    return row


def _skip_row(reason):
    def row(seconds):
        raise simbench.SkipRow(reason)

    return row


def _register_module_rows(modname, name, group, row_func_names):
    """Rows of an optional benchmark module: its ``register_rows()`` if it has one, else a row
    per function named in ``row_func_names`` (``f(seconds) -> (name, value, unit[, note])``);
    a skipped row when the module is missing. Every such row is guarded (:func:`_guarded`)."""
    import importlib

    try:
        mod = importlib.import_module(modname)
    except ImportError as e:
        simbench.register(_skip_row("%s not available (%s)" % (modname, e)), name=name, group=group)
        return
    before = len(simbench.ROWS)
    if callable(getattr(mod, "register_rows", None)):
        mod.register_rows()
    else:
        for fn in row_func_names:
            if callable(getattr(mod, fn, None)):
                simbench.register(getattr(mod, fn), name=name, group=group)
    if len(simbench.ROWS) == before:
        simbench.register(_skip_row("%s has no register_rows() nor %s(seconds)"
                                    % (modname, " / ".join(row_func_names))), name=name, group=group)
    for row in simbench.ROWS[before:]:
        row.func = _guarded(row.func)


def _latency_rows(controller_kind):
    """Two rows (p50, p99) of :func:`gate_policy.bench_latency.bench_pipeline`, measured once:
    the flight node's pose-in to setpoint-out processing, in flight, without the transport."""
    cache = {}

    def measure(seconds):
        if "r" not in cache:
            from gate_policy import bench_latency

            n = max(500, int(seconds * 4000))
            if controller_kind == "tflite":
                from gate_policy.tflite_policy import TFLitePolicy

                from .export import export_actor
                from .networks import Actor
                from .train import _redirect_fds

                with tempfile.TemporaryDirectory() as d:
                    path = os.path.join(d, "actor.tflite")
                    torch.manual_seed(0)
                    with _redirect_fds(os.path.join(d, "export.log")):
                        export_actor(Actor(), path, {"bench": True})
                    cache["r"] = bench_latency.bench_pipeline(TFLitePolicy(path), n=n)
            else:
                cache["r"] = bench_latency.bench_pipeline(None, n=n)
        return cache["r"]

    def row(pct):
        def f(seconds):
            r = measure(seconds)
            return ("node latency %s (pose in -> setpoint out, %s controller, in process)"
                    % (pct, controller_kind), r["%s_ms" % pct], "ms",
                    "p50 %.3f / p99 %.3f / max %.3f ms over %d setpoints"
                    % (r["p50_ms"], r["p99_ms"], r["max_ms"], r["n"]))

        return f

    return row("p50"), row("p99")


def _register_latency_rows():
    """Node latency rows from :mod:`gate_policy.bench_latency` (its ``register_rows()`` if it has
    one, else :func:`_latency_rows` over its ``bench_pipeline``); skipped when it is missing."""
    import importlib

    try:
        mod = importlib.import_module("gate_policy.bench_latency")
    except ImportError as e:
        simbench.register(_skip_row("gate_policy.bench_latency not available (%s)" % e),
                          name="node latency", group="policy")
        return
    if callable(getattr(mod, "register_rows", None)) or not callable(getattr(mod, "bench_pipeline", None)):
        _register_module_rows("gate_policy.bench_latency", "node latency", "policy",
                              ("latency_row", "node_latency"))
        return
    for kind in ("pd", "tflite"):
        p50, p99 = _latency_rows(kind)
        simbench.register(_guarded(p50), name="node latency p50 %s" % kind, group="policy")
        simbench.register(_guarded(p99), name="node latency p99 %s" % kind, group="policy")


def register_rows(train=False, train_ros=False, seeds=(0,), max_minutes=15.0):
    """Add the gate_td3 rows (and the optional bridge / node-latency rows) to gate_sim.bench."""
    simbench.register(td3_update_rate, name="td3 updates", group="td3")
    simbench.register(tflite_inference, name="tflite inference", group="policy")
    _register_module_rows("gate_td3.bench_bridge", "bridge", "bridge", ("bridge_env_rate",))
    _register_latency_rows()
    for s in seeds:
        if train:
            simbench.register(_ttp_row("local", s, max_minutes), name="time to policy local", group="train")
        if train_ros:
            simbench.register(_ttp_row("ros", s, max_minutes), name="time to policy ros", group="train")


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m gate_td3.bench", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--seconds", type=float, default=None)
    p.add_argument("--only", default=None)
    p.add_argument("--train", action="store_true", help="also time the default preset to 95%% success")
    p.add_argument("--train-ros", action="store_true", help="the same through the ROS bridge")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--max-minutes", type=float, default=15.0)
    p.add_argument("--list", action="store_true", help="list the registered rows and exit")
    p.add_argument("--no-ros", action="store_true",
                   help="do not start a private roscore + gate_sim node for the bridge rows")
    args = p.parse_args(argv)
    register_rows(args.train, args.train_ros, args.seeds, args.max_minutes)
    if args.list:
        for row in simbench.ROWS:
            print("%-8s %s" % (row.group, row.name))
        return 0
    seconds = args.seconds if args.seconds is not None else (0.25 if args.quick else 1.5)
    if not seconds > 0:
        p.error("--seconds must be > 0")
    print(simbench.header(seconds))
    print()
    sys.stdout.flush()
    graph = _private_graph(args.no_ros)
    try:
        results = simbench.run(seconds, args.only)
    finally:
        if graph is not None:
            graph.stop()
    print(simbench.format_table(results))
    return 0


def _private_graph(disabled):
    """The bridge rows need a lockstep gate_sim node: start a private roscore + node for the
    run when none is reachable (``--no-ros`` skips those rows instead)."""
    if disabled:
        return None
    try:
        from . import bench_bridge

        if bench_bridge._node_reachable():
            return None
        graph = bench_bridge.PrivateGraph().start()
        from .bridge_env import ensure_ros_node

        ensure_ros_node("gate_bench")
        print("(bridge rows: started roscore %s and a lockstep gate_sim node)" % graph.uri)
        return graph
    except Exception as e:  # no ROS here: the rows say they were skipped
        print("(bridge rows: no ROS graph: %s)" % e)
        return None


if __name__ == "__main__":
    sys.exit(main())
