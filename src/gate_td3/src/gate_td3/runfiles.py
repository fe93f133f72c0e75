"""Small file helpers shared by the trainer and the evaluator."""
from __future__ import annotations

import os
import sys
from typing import Optional


def writable_dir_problem(path: str) -> Optional[str]:
    """Create ``path`` if needed and write a probe file there: None if that works, else why not."""
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".write_test")
        with open(probe, "w") as f:
            f.write("ok")
        os.remove(probe)
    except OSError as e:
        return str(e)
    return None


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
