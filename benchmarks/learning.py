"""Learning rows: TD3 updates/s (the fused update at the trainer's thread count), TFLite
inference time and, behind ``--train``, the wall time for the ``default`` preset to first reach
95 % success over 1000 stochastic evaluation episodes (local backend, or ``--train-ros`` through
the ROS bridge; docs/benchmarks.md).
"""
from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np
import torch

from . import table


def td3_update_rate(seconds, bf16=False, threads=None, batch_size=256, hidden=(400, 300)):
    """Critic updates/s (actor and targets every 2nd) on random data, ``hidden`` layer widths
    (default the paper's networks), with ``threads`` torch threads (default: the trainer's
    ``TrainConfig.torch_threads``). The row names keep "fused" (the one update since issue 18)
    so that tables before and after compare."""
    from gate_td3.buffers import ReplayBuffer
    from gate_td3.config import TrainConfig
    from gate_td3.td3 import TD3

    threads = int(threads or TrainConfig().torch_threads)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        torch.manual_seed(0)
        agent = TD3(1e-3, 1e-3, 0.99, 5e-3, bf16=bf16, actor_hidden=hidden,
                    critic_hidden=hidden)
        buf = ReplayBuffer(10_000, rng=np.random.default_rng(0))
        rng = np.random.default_rng(0)
        n = 10_000
        buf.add_batch(rng.normal(size=(n, 8)).astype(np.float32), rng.uniform(-1, 1, (n, 4)),
                      rng.normal(size=n), rng.normal(size=(n, 8)).astype(np.float32),
                      np.zeros(n))
        batches = [buf.sample(batch_size) for _ in range(16)]
        it = iter(())

        def step():
            nonlocal it
            b = next(it, None)
            if b is None:
                it = iter(batches)
                b = next(it)
            agent.update(b)
            return 1

        rate = table.time_loop(step, seconds, warmup=0.2)
    finally:
        torch.set_num_threads(before)
    name = "TD3 updates fused%s (batch %d, %d-%d nets)" % (" bf16" if bf16 else "", batch_size,
                                                           hidden[0], hidden[1])
    return name, rate, "updates/s", "%.2f ms per update, %d torch thread%s" % (
        1e3 / rate, threads, "" if threads == 1 else "s")


def update_gemms(batch=256, obs=8, act=4, hidden=(400, 300)):
    """The matrix products (m, k, n) of one update of the paper's networks: the critic step (the
    target actor and twin target critics forward, the twin critics forward and backward) and half
    an actor step (the actor every 2nd update: actor and Q1 forward, back through Q1 to the action,
    the actor's backward). 11.5 of them are 400x300-sized, the rest small."""
    h1, h2 = hidden

    def forward(i, o):
        return [(batch, i, h1), (batch, h1, h2), (batch, h2, o)]

    def backward(i, o, input_grad_l1):
        g = [(o, batch, h2), (batch, o, h2), (h2, batch, h1), (batch, h2, h1), (h1, batch, i)]
        return g + ([(batch, h1, i)] if input_grad_l1 else [])

    critic = forward(obs, act) + 4 * forward(obs + act, 1) + 2 * backward(obs + act, 1, False)
    actor = (forward(obs, act) + forward(obs + act, 1)
             + [(batch, 1, h2), (batch, h2, h1), (batch, h1, obs + act)]  # back through Q1
             + backward(obs, act, False))
    return critic, actor


def matmul_floor_ms(seconds, bf16=False, threads=None):
    """The update's matrix products alone (:func:`update_gemms`, the actor's every 2nd time) on
    preallocated float32 (or bfloat16) tensors, ms per update: the floor the update cannot beat
    on this CPU at ``threads`` torch threads."""
    from gate_td3.config import TrainConfig

    threads = int(threads or TrainConfig().torch_threads)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    dtype = torch.bfloat16 if bf16 else torch.float32
    try:
        critic, actor = update_gemms()
        ops = []
        for shapes in (critic, critic + actor):  # two updates: the actor once
            ops.append([(torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype),
                         torch.empty(m, n, dtype=dtype)) for m, k, n in shapes])

        def step():
            for a, b, out in ops[0]:
                torch.mm(a, b, out=out)
            for a, b, out in ops[1]:
                torch.mm(a, b, out=out)
            return 2

        rate = table.time_loop(step, seconds, warmup=0.2)
    finally:
        torch.set_num_threads(before)
    return 1e3 / rate


def _floor_row(bf16=False):
    def row(seconds):
        name, rate, _, _ = td3_update_rate(seconds, bf16)
        floor = matmul_floor_ms(seconds, bf16)
        update_ms = 1e3 / rate
        critic, actor = update_gemms()

        def big(shapes):
            return sum(1 for m, k, n in shapes if 400 in (m, k, n) and 300 in (m, k, n))

        native = ""
        if bf16:
            from gate_td3.td3 import cpu_has_bf16_matmul

            native = ("; native bf16 matmuls" if cpu_has_bf16_matmul()
                      else "; no native bf16 on this CPU: emulated")
        return ("TD3 update / matmul floor%s (same shapes, same threads)" % (" bf16" if bf16
                                                                           else ""),
                update_ms / floor, "x", "update %.2f ms, floor %.2f ms (%.1f matrix products per "
                "update, %.1f of them 400x300%s)" % (
                    update_ms, floor, len(critic) + len(actor) / 2.0,
                    big(critic) + big(actor) / 2.0, native))

    return row


def _td3_row(bf16=False, threads=None, **kw):
    def row(seconds):
        return td3_update_rate(seconds, bf16, threads, **kw)

    return row


def export_random_actor(folder):
    """``folder/actor.tflite`` (+ json) of a seeded random actor, converter output to a log."""
    from gate_td3.export import export_actor
    from gate_td3.logs import redirect_fds
    from gate_td3.networks import Actor

    path = os.path.join(folder, "actor.tflite")
    torch.manual_seed(0)
    with redirect_fds(os.path.join(folder, "export.log")):  # the converter's progress lines
        export_actor(Actor(), path, {"bench": True})
    return path


def tflite_inference(seconds):
    """Mean time of one TFLitePolicy call on an exported actor (the flight node's path)."""
    from gate_policy.tflite_policy import TFLitePolicy, bench_inference

    with tempfile.TemporaryDirectory() as d:
        path = export_random_actor(d)
        n = max(200, int(seconds * 20_000))
        us = bench_inference(path, n=n)
        runtime = TFLitePolicy(path).interpreter_module.split(".")[0]
    return "TFLite inference (TFLitePolicy, 1x8 -> 1x4)", us, "us/call", runtime


def time_to_policy(backend="local", target=0.95, max_minutes=15.0, seed=0, preset="default",
                   eval_every_steps=3200, verbose=True, batched=False):
    """Train ``preset`` until evaluation success >= target over 1000 episodes (an evaluation
    every ``eval_every_steps`` simulator periods: 20 decisions of 32 drones, about every 2 s
    once learning runs locally, so the interval does not set the figure, and the same steps
    whatever the backend's speed). ``ros``: through a lockstep gate_sim node of the
    preset's ``num_envs`` drones on the per-drone topics (:class:`benchmarks.bridge.DronesNode`,
    as ``make train`` flies them), or with ``batched`` the bridge's batched option.

    :return: (wall seconds to first reach target or None, steps then (or at the end), last
        evaluation row).
    """
    from gate_td3.backends import make_backend
    from gate_td3.config import make_config
    from gate_td3.trainer import Trainer

    overrides = dict(seed=seed, eval_every_steps=eval_every_steps, eval_episodes=1000,
                     target_success=target, stop_at_success=target)
    cfg = make_config(preset, overrides=overrides)

    def cb(tr, row):
        if verbose:
            print("  [%6.1f s] steps %8d  updates %6d  eval success %5.1f%%  time to gate %.2f s"
                  % (row["wall_s"], row["steps"], row["updates"], row["eval_success_pct"],
                     row["eval_time_to_gate_mean_s"]), file=sys.stderr, flush=True)

    def train(env):
        tr = Trainer(cfg, env, callbacks=[cb])
        deadline = time.monotonic() + 60.0 * max_minutes
        tr.train(stop=lambda: time.monotonic() > deadline)
        if hasattr(env, "close"):
            env.close()
        solved = [r for r in tr.history if r["eval_success_pct"] >= 100.0 * target]
        steps = solved[0]["steps"] if solved else tr.steps
        return tr.first_solved_s, steps, (tr.history[-1] if tr.history else {})

    if backend != "ros":
        return train(make_backend(backend, cfg))
    from .bridge import DRONES_NODE, DronesNode

    with DronesNode(cfg.num_envs, stochastic=cfg.stochastic):
        return train(make_backend("ros", cfg, node=DRONES_NODE, timeout_s=10.0,
                                  batched=batched))


def _ttp_row(backend, seed, max_minutes, batched=False):
    def row(seconds):
        if backend == "ros":
            try:
                import rosgraph

                if not rosgraph.is_master_online():
                    raise table.SkipRow("no ROS master (python -m benchmarks starts one)")
            except ImportError:
                raise table.SkipRow("rospy not installed")
        t, steps, last = time_to_policy(backend, seed=seed, max_minutes=max_minutes,
                                        batched=batched)
        note = "seed %d, reached at %d steps, last eval: time to gate %.2f s" % (
            seed, steps, last.get("eval_time_to_gate_mean_s", float("nan")))
        name = "time to 95%% success (%s backend%s)" % (backend, "" if backend != "ros" else
                                                        ", the preset's drones, batched option"
                                                        if batched else
                                                        ", the preset's drones on the per-drone "
                                                        "topics")
        if t is None:
            return name, float("nan"), "s", \
                "not reached in %.0f min; " % max_minutes + note.replace("reached at", "after")
        return name, t, "s", note

    return row


def register_rows():
    """TD3 updates (group ``td3``) and TFLite inference (group ``policy``)."""
    # the update at the trainer's thread count; bf16 (opt-in) and one thread for comparison
    # (docs/training.md, "Fast updates"). The plain reference's row went with it into the tests
    # (issue 18; docs/benchmarks.md)
    table.register(_td3_row(), name="td3 updates fused", group="td3")
    table.register(_td3_row(bf16=True), name="td3 updates fused bf16", group="td3")
    table.register(_td3_row(threads=1), name="td3 updates fused 1 thread",
                   group="td3")
    # issue 23's lever: smaller networks (TrainConfig.actor_hidden / critic_hidden), at the
    # scratch preset's batch
    for hidden in ((400, 300), (64, 64)):
        table.register(_td3_row(batch_size=128, hidden=hidden),
                       name="td3 updates fused %d-%d batch 128" % hidden, group="td3")
    table.register(_floor_row(), name="td3 update / matmul floor", group="td3")
    table.register(_floor_row(bf16=True), name="td3 update / matmul floor bf16", group="td3")
    table.register(tflite_inference, name="tflite inference", group="policy")


def register_train_rows(train=False, train_ros=False, seeds=(0,), max_minutes=15.0):
    """The time-to-policy rows (group ``train``) for each seed, local and / or ROS backend."""
    for s in seeds:
        if train:
            table.register(_ttp_row("local", s, max_minutes), name="time to policy local",
                           group="train")
        if train_ros:
            table.register(_ttp_row("ros", s, max_minutes), name="time to policy ros",
                           group="train")
            table.register(_ttp_row("ros", s, max_minutes, batched=True),
                           name="time to policy ros batched", group="train")
