"""Command line trainer: ``rosrun gate_td3 train`` or ``python -m gate_td3.train``.

``train --preset default --backend local|ros [--steps N] [--run-dir DIR]``, ``train --resume DIR``
(``--help``, docs/training.md); ``train --from-params`` (sim_train.launch) builds that command
line from the node's private parameters (:data:`gate_td3.cli_args.LAUNCH_PARAMS`). Run folder:
:mod:`gate_td3.run_folder`, :mod:`gate_td3.checkpoints`, :mod:`gate_td3.logs`. Exit status: 0
done, 2 bad arguments or run folder, 3 training diverged (NaN), 4 the gate_sim node stopped
answering.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time

from . import run_folder
from .backends import BACKENDS, check_backend, make_backend
from .checkpoints import load_checkpoint, save_checkpoint
from .cli_args import (
    LAUNCH_PARAMS,
    OPTIONAL_LAUNCH_PARAMS,
    command_line_args,
    launch_train_argv,
    parse_key_values,
)
from .config import PRESETS, TrainConfig, apply_overrides, make_config
from .logs import RunLogger
from .run_folder import RunError, prepare_run_dir, write_config, write_summary
from .trainer import Trainer, TrainingDiverged


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="default", help="one of: %s" % ", ".join(sorted(PRESETS)))
    p.add_argument("--backend", default="local", choices=list(BACKENDS),
                   help="local: vectorised core env in process; ros: the gate_sim node via the "
                        "bridge")
    p.add_argument("--steps", type=int, default=None, help="total simulator steps (50 Hz periods)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--run-dir", default="",
                   help="output folder (default %s/<timestamp>)" % run_folder.DEFAULT_ROOT)
    p.add_argument("--resume", default="", metavar="DIR", help="continue the run in DIR")
    p.add_argument("--config", default="", metavar="YAML", help="YAML overlay of config keys")
    p.add_argument("--sim-config", default="", metavar="YAML",
                   help="gate_sim overrides (e.g. identified tau / latency from "
                        "`rosrun gate_sim identify`)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config key (repeatable), e.g. --set num_envs=16")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--stochastic", dest="stochastic", action="store_true", default=None)
    g.add_argument("--deterministic", dest="stochastic", action="store_false")
    p.add_argument("--minutes", type=float, default=0.0,
                   help="stop after this much wall time (0 = no limit)")
    p.add_argument("--print-config", default="", metavar="KEY",
                   help="print config key KEY of this command line (e.g. num_envs) and exit")
    p.add_argument("--from-params", action="store_true",
                   help="alone: build the command line from the node's private parameters "
                        "~%s (sim_train.launch)" % ", ~".join(LAUNCH_PARAMS))
    return p.parse_args(argv)


def _parse_sets(items):
    try:
        return parse_key_values(items, "--set")
    except ValueError as e:
        raise RunError(str(e))


def resolve_config(args) -> TrainConfig:
    """Preset, ``--config``, ``--set`` and the explicit flags, then ``--sim-config``."""
    overrides = _parse_sets(args.set)
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.steps is not None:
        overrides["total_steps"] = args.steps
    if args.stochastic is not None:
        overrides["stochastic"] = args.stochastic
    cfg = make_config(args.preset, args.config or None, overrides)
    if args.sim_config:
        cfg = cfg.replace(sim=dict(cfg.sim, **load_sim_overrides(args.sim_config)))
    return cfg


def load_sim_overrides(path):
    """gate_sim config keys from a YAML file (optionally under ``gate_sim:``), validated."""
    from gate_sim.core.sim_config import SimConfig, read_overrides

    try:
        data = read_overrides(path, "--sim-config")
    except ValueError as e:
        raise RunError(str(e))
    SimConfig.from_dict(data)  # unknown keys / bad values raise ValueError naming them
    return data


def config_of(args):
    """``(cfg, checkpoint, run folder)`` of the command line: a resume's saved config with
    ``--set`` / ``--steps`` on top (its checkpoint and folder), else :func:`resolve_config`
    (None, None)."""
    if not args.resume:
        return resolve_config(args), None, None
    run_dir = os.path.abspath(os.path.expanduser(args.resume))
    ck = load_checkpoint(run_dir)
    try:
        saved = ck["trainer"]["config"]
        cfg = apply_overrides(TrainConfig(**{k: v for k, v in saved.items()}),
                              _parse_sets(args.set))
    except (KeyError, TypeError, AttributeError, ValueError) as e:
        raise RunError("cannot resume %s: its config does not fit this version (%s)"
                       % (run_dir, e))
    if args.steps is not None:
        cfg = cfg.replace(total_steps=args.steps)
    return cfg, ck, run_dir


def print_config(args):
    """``--print-config KEY``: the value of config key KEY of this command line (sim_train.launch
    sizes the gate_sim node with ``num_envs``); RunError for an unknown key."""
    from dataclasses import fields

    key = args.print_config
    known = [f.name for f in fields(TrainConfig)]
    if key not in known:
        raise RunError("--print-config: unknown config key %r (known: %s)"
                       % (key, ", ".join(known)))
    print(getattr(config_of(args)[0], key))
    return 0


def run(args) -> int:
    cfg, ck, run_dir = config_of(args)
    if args.resume:
        backend = ck.get("backend", args.backend)
        prepare_run_dir(run_dir)
    else:
        backend = args.backend
        cfg.course_source()  # a bad course (CourseError, named) stops here: exit 2
        check_backend(backend, cfg)  # so does what the backend cannot train with
        run_dir = prepare_run_dir(args.run_dir)
    env = make_backend(backend, cfg)
    if env.num_envs != cfg.num_envs:  # ros: the drones of the gate_sim node (~drones)
        print("[train] ros backend flies the gate_sim node's %d drone%s (its ~drones; "
              "sim_train.launch drones:=N): num_envs %d -> %d"
              % (env.num_envs, "" if env.num_envs == 1 else "s", cfg.num_envs, env.num_envs))
        cfg = cfg.replace(num_envs=env.num_envs)
    trainer = Trainer(cfg, env)
    if ck is not None:
        try:
            trainer.load_state_dict(ck["trainer"])
        except (KeyError, RuntimeError, ValueError, TypeError) as e:
            if hasattr(env, "close"):
                env.close()
            raise RunError("cannot resume %s: checkpoint does not match this trainer (%s)"
                           % (run_dir, e))
    # only now that the checkpoint (if any) is known good: config file and loggers
    write_config(run_dir, cfg, backend)
    logger = RunLogger(run_dir, cfg, backend)
    trainer.callbacks.append(logger)
    if ck is not None:
        logger.selector.replay(trainer.history)  # the exported actor is the best of the whole run
        print("[train] resumed %s at %d steps" % (run_dir, trainer.steps))
    print("[train] run folder %s  preset %s  backend %s  drones %d  steps %d"
          % (run_dir, args.preset if not args.resume else "(resumed)", backend, cfg.num_envs,
             cfg.total_steps), flush=True)

    stop_flag = {"stop": False}
    deadline = time.monotonic() + args.minutes * 60.0 if args.minutes > 0 else None

    def _on_signal(signum, frame):
        stop_flag["stop"] = True

    old = signal.signal(signal.SIGINT, _on_signal)
    status = 0
    try:
        trainer.train(stop=lambda: stop_flag["stop"]
                      or (deadline is not None and time.monotonic() > deadline))
        save_checkpoint(run_dir, trainer, backend)
    except TrainingDiverged as e:
        print("[train] training stopped: %s. The last good checkpoint and the best exported actor "
              "in %s are kept." % (e, run_dir), file=sys.stderr)
        status = 3
    except TimeoutError:  # the node stopped answering: keep what was learnt, then report
        save_checkpoint(run_dir, trainer, backend)
        print("[train] checkpoint saved in %s; resume with --resume %s" % (run_dir, run_dir),
              file=sys.stderr)
        raise
    finally:
        signal.signal(signal.SIGINT, old)
        logger.close()
        if hasattr(env, "close"):
            env.close()
    best = logger.selector.best
    summary = {
        "steps": trainer.steps, "wall_s": trainer.elapsed_s, "updates": trainer.agent.updates,
        "best_eval_success_pct": trainer.best_success,
        "first_reached_target_s": trainer.first_solved_s, "target_success": cfg.target_success,
        "last_eval": trainer.history[-1] if trainer.history else None,
        "select_by": cfg.select_by,
        "exported_at_steps": None if best is None else best.get("steps"),
        "exported_selection_eval": None if best is None else
        {k: v for k, v in best.items() if k.startswith("eval_")},
        "exported_report": report_exported(run_dir, cfg),
    }
    write_summary(run_dir, summary)
    rep = summary["exported_report"]
    if rep is not None:
        print("[train] exported actor (selected by %s at %s steps) on %d fresh episodes (seeds "
              "%d+%s): %s %.1f%%, %s %.2f s"
              % (cfg.select_by, summary["exported_at_steps"], rep["episodes"], rep["seed"],
                 ", course %s" % cfg.course if cfg.course else "",
                 "completion" if cfg.course else "success", rep["success_pct"],
                 "lap time" if cfg.course else "time to gate", rep["time_to_gate_mean_s"]))
    print("[train] done: %d steps in %.0f s, best eval success %.1f%%%s"
          % (trainer.steps, trainer.elapsed_s, trainer.best_success,
             "" if trainer.first_solved_s is None else
             ", first reached %.0f%% after %.0f s"
             % (100 * cfg.target_success, trainer.first_solved_s)))
    print("artifacts: %s" % run_dir, flush=True)
    return status


def report_exported(run_dir, cfg):
    """The exported ``actor.pt`` evaluated on ``cfg.report_episodes`` episodes whose seeds are
    disjoint from the selection's (:data:`gate_td3.selection.REPORT_SEED_OFFSET`), on the
    config's task (the single gate or ``cfg.course``: course metrics); None when there is no
    exported actor or the report is off."""
    path = os.path.join(run_dir, "actor.pt")
    if cfg.report_episodes <= 0 or not os.path.isfile(path):
        return None
    from .selection import REPORT_SEED_OFFSET
    from .torch_policy import load_torch
    from .trainer import evaluate_config

    actor = load_torch(path, action_repeat=cfg.action_repeat)
    seed = cfg.seed + REPORT_SEED_OFFSET
    row = evaluate_config(cfg, actor.act_batch, cfg.report_episodes, seed)
    row["seed"] = seed
    return row


def argv_from_params():
    """:func:`gate_td3.cli_args.launch_train_argv` of this node's private parameters, every one of
    :data:`LAUNCH_PARAMS` required (sim_train.launch sets them all).

    :raises RunError: naming the missing ones.
    """
    from .bridge_env import ensure_ros_node

    rospy = ensure_ros_node("trainer")
    missing = [n for n in LAUNCH_PARAMS if not rospy.has_param("~" + n)]
    if missing:
        raise RunError("--from-params: private parameter(s) %s not set (sim_train.launch sets "
                       "them from its args)" % ", ".join("~" + n for n in missing))
    kwargs = {n: rospy.get_param("~" + n) for n in LAUNCH_PARAMS}
    kwargs.update((n, rospy.get_param("~" + n)) for n in OPTIONAL_LAUNCH_PARAMS
                  if rospy.has_param("~" + n))
    return launch_train_argv(**kwargs)


def main(argv=None):
    if argv is None:
        argv = command_line_args()
    try:
        if argv == ["--from-params"]:
            argv = argv_from_params()
            print("[train] %s" % " ".join(argv))
    except RunError as e:
        print("train: error: %s" % e, file=sys.stderr)
        return 2
    args = parse_args(argv)
    if args.from_params:
        print("train: error: --from-params takes no other flags", file=sys.stderr)
        return 2
    try:
        return print_config(args) if args.print_config else run(args)
    except (RunError, ValueError) as e:
        print("train: error: %s" % e, file=sys.stderr)
        return 2
    except TimeoutError as e:  # bridge_env.BridgeTimeout: the gate_sim node is not answering
        print("train: error: %s" % e, file=sys.stderr)
        return 4


if __name__ == "__main__":
    sys.exit(main())
