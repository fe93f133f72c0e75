"""Command-line helpers of the trainer and the evaluator: ROS-argv stripping, KEY=VALUE items and
the trainer's command line from sim_train.launch's args."""
from __future__ import annotations

import shlex
import sys

#: The trainer node's private parameters under ``train --from-params`` (sim_train.launch sets each
#: from its arg of the same name; :func:`launch_train_argv` turns them into the command line).
LAUNCH_PARAMS = ("preset", "backend", "steps", "seed", "stochastic", "course", "run_dir",
                 "sim_config", "extra_args")
#: ... and those it may leave unset (read as empty): ``drones`` (issue 22).
OPTIONAL_LAUNCH_PARAMS = ("drones",)


def command_line_args():
    """``sys.argv[1:]`` without the remappings roslaunch adds (``__name:=...``, ``__log:=...``):
    the same rule as ``rospy.myargv``, which drops every argument containing ``:=``."""
    return [a for a in sys.argv[1:] if ":=" not in a]


def parse_key_values(items, flag):
    """``["key=value", ...]`` (values parsed as YAML) to a dict; ValueError on a malformed item."""
    import yaml

    out = {}
    for item in items:
        if "=" not in item:
            raise ValueError("%s expects KEY=VALUE, got %r" % (flag, item))
        k, v = item.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def launch_train_argv(preset, backend, steps, seed, stochastic, course, run_dir, sim_config,
                      extra_args, drones=""):
    """The trainer's command line from sim_train.launch's args, as the launch loader's ``auto``
    conversion gives them (``"400"`` an int, ``"true"`` a bool, ``""`` a str): ``--preset``,
    ``--backend``, then ``--steps`` / ``--seed`` / ``--set course=...`` / ``--set
    num_envs=<drones>`` / ``--run-dir`` / ``--sim-config`` only where the value is not empty,
    ``--stochastic`` or ``--deterministic`` (by truth value) and ``extra_args`` split as a shell
    would (its flags verbatim)."""
    argv = ["--preset", str(preset), "--backend", str(backend)]
    for flag, value in (("--steps", steps), ("--seed", seed)):
        if str(value) != "":
            argv += [flag, str(value)]
    argv.append("--stochastic" if stochastic else "--deterministic")
    if str(course) != "":
        argv += ["--set", "course=%s" % course]
    if str(drones) != "":
        argv += ["--set", "num_envs=%s" % drones]
    for flag, value in (("--run-dir", run_dir), ("--sim-config", sim_config)):
        if str(value) != "":
            argv += [flag, str(value)]
    return argv + shlex.split(str(extra_args))
