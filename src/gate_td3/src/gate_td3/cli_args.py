"""Command-line helpers of the trainer and the evaluator: ROS-argv stripping and KEY=VALUE items."""
from __future__ import annotations

import sys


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
