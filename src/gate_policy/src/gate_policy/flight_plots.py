"""Plots of a recorded flight (``flight.launch record:=PATH``), like the paper's flight figures.

``rosrun gate_policy plot_flight BAG``: commanded vs actual velocity and position vs the gate
centre, gate frame from the node's ``~observation`` / ``~command`` (else world frame from the
mavros topics), with the node's state changes marked; on a race course (the bag holds the
node's latched ``~course`` topic, the course YAML) also a top view of the course's gates, its
flight volume and the flown path, passes (``~gate_index``) marked; docs/flight.md.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from gate_sim.core import frames, spec
from gate_sim.core.course_obs import OBS_LAYOUTS
from gate_sim.ros import interface

#: The observation sizes ``~observation`` may carry (8, 12, 16); the plots take the first 8.
_OBS_SIZES = frozenset(len(v) for v in OBS_LAYOUTS.values())

DEFAULT_NODE = "/" + interface.POLICY_NODE_NAME
#: State names marked in the plots, with their labels and colours.
MARKED_STATES = (
    ("FLY", "policy in control", "tab:green"),
    ("PASSED", "gate reached", "tab:blue"),
    ("STOP", "stop", "tab:gray"),
    ("HOLD", "hold (safety)", "tab:red"),
)


def _series(samples, width):
    if not samples:
        return np.zeros(0), np.zeros((0, width))
    t = np.array([s[0] for s in samples], dtype=np.float64)
    v = np.array([s[1] for s in samples], dtype=np.float64).reshape(len(samples), width)
    return t, v


def load_flight(bag_path, node=DEFAULT_NODE, pose_topic=None):
    """Read the flight topics of a bag into numpy arrays (times in s from the first message).

    :param node: the gate_policy node's name (its ``~state``, ``~observation``, ``~command``).
    :param pose_topic: mocap pose topic; default: the first ``/vrpn_client_node/*/pose`` topic.
    :return: dict of ``(t, values)`` pairs: ``observation`` (n, 8; the first 8 of a course's
        12), ``command`` (n, 4) gate frame; ``pose`` (n, 4: x, y, z, yaw), ``velocity`` (n, 4),
        ``cmd_vel`` (n, 4) world; ``gate_index`` (n, 1); ``transitions``: list of ``(t, state)``
        at every state change; ``course``: the :class:`gate_sim.course.Course` of the node's
        ``~course`` topic, or None (a single-gate flight).
    :raises ValueError: no flight topic, or a course message that is no valid course.
    """
    import rosbag

    node = "/" + node.strip("/")
    topics = {node + "/state": "state", node + "/observation": "observation",
              node + "/command": "command", interface.CMD_TOPIC: "cmd_vel",
              interface.VELOCITY_TOPIC: "velocity", node + "/gate_index": "gate_index",
              node + "/course": "course"}
    with rosbag.Bag(bag_path, "r") as bag:
        info = bag.get_type_and_topic_info().topics
        if pose_topic is None:
            prefix, suffix = interface.POSE_TOPIC_FMT.split("%s")
            poses = sorted(t for t in info if t.startswith(prefix) and t.endswith(suffix))
            pose_topic = poses[0] if poses else interface.LOCAL_POSE_TOPIC
        topics[pose_topic] = "pose"
        data = {k: [] for k in ("observation", "command", "cmd_vel", "velocity", "pose",
                                "gate_index")}
        states = []
        course_text = None
        t0 = None
        for topic, msg, t in bag.read_messages(topics=list(topics)):
            ts = t.to_sec()
            if t0 is None:
                t0 = ts
            kind = topics[topic]
            if kind == "state":
                states.append((ts, msg.data))
            elif kind == "course":
                course_text = msg.data
            elif kind == "gate_index":
                data[kind].append((ts, [float(msg.data)]))
            elif kind == "observation":
                # a course actor's 12 or 16 (OBS_LAYOUTS): the first 8 are the state
                if len(msg.data) in _OBS_SIZES:
                    data[kind].append((ts, list(msg.data)[:8]))
            elif kind == "command":
                if len(msg.data) == 4:
                    data[kind].append((ts, list(msg.data)))
            elif kind in ("cmd_vel", "velocity"):
                tw = msg.twist
                data[kind].append((ts, [tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z]))
            else:
                p, q = msg.pose.position, msg.pose.orientation
                data[kind].append((ts, [p.x, p.y, p.z,
                                        frames.quaternion_to_yaw(q.x, q.y, q.z, q.w)]))
    if t0 is None:
        raise ValueError("bag %s has none of the flight topics %s" % (bag_path, sorted(topics)))
    out = {}
    for kind, width in (("observation", 8), ("command", 4), ("cmd_vel", 4), ("velocity", 4),
                        ("pose", 4), ("gate_index", 1)):
        t, v = _series(data[kind], width)
        out[kind] = (t - t0, v)
    transitions = []
    for ts, s in states:
        if not transitions or transitions[-1][1] != s:
            transitions.append((ts - t0, s))
    out["transitions"] = transitions
    out["pose_topic"] = pose_topic
    out["course"] = None
    if course_text:
        import yaml

        from gate_sim.core.course_file import CourseError, course_from_dict

        try:
            out["course"] = course_from_dict(yaml.safe_load(course_text),
                                             "%s %s/course" % (bag_path, node))
        except (CourseError, yaml.YAMLError) as e:
            raise ValueError("the bag's course message is not a valid course: %s" % e)
    return out


def _mark(ax, transitions, labels):
    for t, state in transitions:
        for name, label, colour in MARKED_STATES:
            if state == name:
                ax.axvline(t, color=colour, linestyle="--", linewidth=1.0,
                           label=label if label not in labels else None)
                labels.add(label)


def plot_flight(bag_path, out_dir=None, node=DEFAULT_NODE, pose_topic=None, gate=None,
                prefix=None):
    """Write the velocity and position PNGs of a flight bag; returns their paths.

    :param gate: :class:`gate_sim.core.frames.GatePose` for the world-frame fallback's target.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = load_flight(bag_path, node, pose_topic)
    out_dir = out_dir or os.path.dirname(os.path.abspath(bag_path))
    os.makedirs(out_dir, exist_ok=True)
    prefix = prefix or os.path.splitext(os.path.basename(bag_path))[0]
    gate_frame = len(d["observation"][0]) > 0
    trans = d["transitions"]
    frame = "gate frame" if gate_frame else "world ENU"
    paths = []

    # -- velocity: commanded vs actual ----------------------------------------------------------
    if gate_frame:
        t_act, act = d["observation"][0], d["observation"][1][:, 4:8]
        t_cmd, cmd = d["command"]
        if len(t_cmd) == 0:
            t_cmd, cmd = d["cmd_vel"]
    else:
        t_act, act = d["velocity"]
        t_cmd, cmd = d["cmd_vel"]
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(9, 9))
    labels = set()
    for i, ax in enumerate(axes):
        if len(t_cmd):
            ax.step(t_cmd, cmd[:, i], where="post", color="tab:orange", label="commanded")
        if len(t_act):
            ax.plot(t_act, act[:, i], color="tab:blue", label="actual")
        ax.axhline(spec.ACTION_SCALE[i], color="k", linewidth=0.5, alpha=0.3)
        ax.axhline(-spec.ACTION_SCALE[i], color="k", linewidth=0.5, alpha=0.3)
        _mark(ax, trans, labels)
        ax.set_ylabel("%s (%s)" % (spec.ACTION_NAMES[i], spec.ACTION_UNITS[i]))
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[0].set_title("Velocity: commanded vs actual (%s)" % frame)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    path = os.path.join(out_dir, prefix + "_velocity.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    paths.append(path)

    # -- position vs the gate-centre target ----------------------------------------------------
    if gate_frame:
        t_pos, pos = d["observation"][0], d["observation"][1][:, 0:4]
        target = np.zeros(4)
    else:
        t_pos, pos = d["pose"]
        target = None if gate is None else np.array([gate.x, gate.y, gate.z, gate.yaw])
    names = ("x", "y", "z", "yaw")
    units = ("m", "m", "m", "rad")
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(9, 9))
    labels = set()
    for i, ax in enumerate(axes):
        if len(t_pos):
            ax.plot(t_pos, pos[:, i], color="tab:blue", label="actual")
        if target is not None:
            ax.axhline(target[i], color="tab:orange", linestyle="-", linewidth=1.2,
                       label="target (gate centre)" if i < 3 else "target (facing the gate)")
        _mark(ax, trans, labels)
        ax.set_ylabel("%s (%s)" % (names[i], units[i]))
        ax.grid(True, alpha=0.3)
        if i == 0 and gate_frame:
            ax.axhline(spec.GATE_PASSED_X_M, color="tab:blue", linewidth=0.5, alpha=0.5)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    axes[0].set_title("Position vs the gate-centre target (%s)" % frame)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    path = os.path.join(out_dir, prefix + "_position.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    paths.append(path)

    if d["course"] is not None:
        paths.append(_plot_top_view(plt, d, os.path.join(out_dir, prefix + "_top.png")))
    return paths


def _plot_top_view(plt, d, path):
    """Top view (world x-y) of a course flight: volume, gates (numbered, passage arrows), the
    start, the flown path (mocap pose) and the positions where ``~gate_index`` advanced."""
    course = d["course"]
    vol = course.flight_volume
    fig, ax = plt.subplots(figsize=(9, 9 * (vol[1, 1] - vol[1, 0]) / (vol[0, 1] - vol[0, 0])
                                    if vol[0, 1] > vol[0, 0] else 9))
    ax.add_patch(plt.Rectangle((vol[0, 0], vol[1, 0]), vol[0, 1] - vol[0, 0],
                               vol[1, 1] - vol[1, 0], fill=False, color="k", linewidth=1.0,
                               label="flight volume"))
    half = float(spec.GATE_HALF_M[1])
    for i, g in enumerate(course.gates):
        c, s_ = np.cos(g.yaw), np.sin(g.yaw)
        ax.plot([g.x + s_ * half, g.x - s_ * half], [g.y - c * half, g.y + c * half],
                color="tab:orange", linewidth=4, solid_capstyle="butt",
                label="gates" if i == 0 else None)
        ax.annotate("", xy=(g.x + 0.6 * c, g.y + 0.6 * s_), xytext=(g.x, g.y),
                    arrowprops=dict(arrowstyle="->", color="tab:orange"))
        ax.text(g.x - 0.35 * c + 0.3 * s_, g.y - 0.35 * s_ - 0.3 * c, str(i), fontsize=10,
                ha="center", va="center")
    ax.plot(course.start[0], course.start[1], "k^", markersize=8, label="course start")
    t_pose, pose = d["pose"]
    if len(t_pose):
        ax.plot(pose[:, 0], pose[:, 1], color="tab:blue", linewidth=1.2, label="flown path")
        t_idx, idx = d["gate_index"]
        passes = [t for k, t in enumerate(t_idx) if k > 0 and idx[k, 0] > idx[k - 1, 0]]
        if passes:
            k = np.clip(np.searchsorted(t_pose, passes), 0, len(t_pose) - 1)
            ax.plot(pose[k, 0], pose[k, 1], "o", color="tab:green", markersize=6,
                    label="gate passed (~gate_index)")
        for t, state in d["transitions"]:
            if state in ("FLY", "HOLD", "STOP"):
                k = int(np.clip(np.searchsorted(t_pose, t), 0, len(t_pose) - 1))
                colour = dict((n, c) for n, _, c in MARKED_STATES)[state]
                ax.plot(pose[k, 0], pose[k, 1], "x", color=colour, markersize=9,
                        label=state)
    ax.set_xlim(vol[0, 0] - 0.5, vol[0, 1] + 0.5)
    ax.set_ylim(vol[1, 0] - 0.5, vol[1, 1] + 0.5)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("world x, east (m)")
    ax.set_ylabel("world y, north (m)")
    ax.set_title("Course %s: %d gate(s), top view (world ENU)" % (course.name, course.n_gates))
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="plot_flight", description="Velocity and position plots of a recorded gate flight "
        "(and a top view of the course when the flight was a race course).")
    parser.add_argument("bag", help="rosbag of the flight (flight.launch record:=PATH)")
    parser.add_argument("--out", default=None, help="output folder (default: beside the bag)")
    parser.add_argument("--node", default=DEFAULT_NODE, help="name of the gate_policy node")
    parser.add_argument("--pose-topic", default=None, help="mocap pose topic (default: found)")
    parser.add_argument("--gate", type=float, nargs=4, metavar=("X", "Y", "Z", "YAW"),
                        default=None, help="gate pose for the world-frame fallback's target")
    args = parser.parse_args([a for a in (sys.argv[1:] if argv is None else argv)
                              if not a.startswith("__")])  # drop roslaunch remappings
    gate = None if args.gate is None else frames.GatePose(*args.gate)
    import rosbag

    try:
        paths = plot_flight(args.bag, args.out, args.node, args.pose_topic, gate)
    except (OSError, ValueError, rosbag.ROSBagException) as e:
        print("plot_flight: %s" % e, file=sys.stderr)
        return 1
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
