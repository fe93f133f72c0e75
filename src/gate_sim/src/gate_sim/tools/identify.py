"""``rosrun gate_sim identify BAG [--out tau.yaml] [--plot fit.png] ...``: tau and command delay per
axis from a bag of setpoints and measured velocity (docs/sysid.md).

Reads the bag (only the longest armed + OFFBOARD stretch when it holds ``/mavros/state``), fits
with :func:`gate_sim.tools.sysid.identify`, prints the table, and writes a ``gate_sim:`` YAML that
``SimConfig.from_yaml`` loads. Exit status: 0 fitted, 1 not fittable (says why), 2 bad arguments.
"""
from __future__ import annotations

import argparse
import datetime
import os
import sys

import numpy as np

from ..core import spec
from ..core.sim_config import SimConfig
from ..ros.interface import CMD_TOPIC, STATE_TOPIC, VELOCITY_TOPIC
from . import sysid


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="identify", description="Fit tau and delay per axis from a bag (gate_sim.sysid).")
    p.add_argument("bag", help="rosbag with the setpoint and velocity topics")
    p.add_argument("--out", default="", metavar="YAML", help="write the gate_sim YAML here")
    p.add_argument("--plot", default="", metavar="PNG", help="plot measured vs model per axis")
    p.add_argument("--axes", default="", help="comma-separated subset of %s (default: every "
                   "axis with excitation; named axes must have it)" % ",".join(sysid.AXES))
    p.add_argument("--cmd-topic", default=CMD_TOPIC, help="TwistStamped setpoints")
    p.add_argument("--vel-topic", default=VELOCITY_TOPIC, help="TwistStamped measured velocity")
    p.add_argument("--state-topic", default=STATE_TOPIC,
                   help="mavros_msgs/State; '' to use the whole bag")
    p.add_argument("--start", type=float, default=None, help="window start, s from bag start")
    p.add_argument("--end", type=float, default=None, help="window end, s from bag start")
    p.add_argument("--time", choices=("header", "bag"), default="header",
                   help="time stamps: header.stamp (zero stamps fall back to bag time) or bag "
                   "receive time")
    p.add_argument("--max-delay", type=int, default=sysid.MAX_DELAY_SAMPLES,
                   help="largest delay searched, samples of 20 ms (default %(default)s)")
    p.add_argument("--no-subsample", action="store_true", help="integer delays only")
    p.add_argument("--spread", type=float, default=sysid.TAU_SPREAD,
                   help="relative half width of tau_low_s/tau_high_s (default %(default)s)")
    p.add_argument("--min-excitation", type=float, default=None,
                   help="minimum command peak-to-peak per axis (default 0.05 m/s or rad/s)")
    return p.parse_args(argv)


def _stamp(msg, t, source):
    if source == "header":
        h = getattr(msg, "header", None)
        if h is not None and (h.stamp.secs or h.stamp.nsecs):
            return h.stamp.to_sec()
    return t.to_sec()


def read_bag(path, cmd_topic, vel_topic, state_topic, source="header"):
    """``(cmd_t, cmd (M, 4), vel_t, vel (P, 4), states [(t, armed, mode)], bag_start)``."""
    import rosbag

    topics = [cmd_topic, vel_topic] + ([state_topic] if state_topic else [])
    cmd_t, cmd, vel_t, vel, states = [], [], [], [], []
    with rosbag.Bag(path) as bag:
        start = bag.get_start_time()
        for topic, msg, t in bag.read_messages(topics=topics):
            ts = _stamp(msg, t, source)
            if topic == cmd_topic or topic == vel_topic:
                tw = getattr(msg, "twist", msg)
                row = (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z)
                if topic == cmd_topic:
                    cmd_t.append(ts)
                    cmd.append(row)
                else:
                    vel_t.append(ts)
                    vel.append(row)
            else:
                states.append((ts, bool(msg.armed), str(msg.mode)))
    for name, topic, rows in (("setpoint", cmd_topic, cmd), ("velocity", vel_topic, vel)):
        if not rows:
            raise ValueError("%s: no %s messages on %s" % (path, name, topic))
    return (np.array(cmd_t), np.array(cmd, dtype=np.float64).reshape(-1, 4), np.array(vel_t),
            np.array(vel, dtype=np.float64).reshape(-1, 4), states, start)


def offboard_window(states, t_end):
    """Longest ``(t0, t1)`` with armed and OFFBOARD, or None if the state never was."""
    best, t0 = None, None
    for t, armed, mode in sorted(states):
        on = armed and mode == "OFFBOARD"
        if on and t0 is None:
            t0 = t
        elif not on and t0 is not None:
            if best is None or t - t0 > best[1] - best[0]:
                best = (t0, t)
            t0 = None
    if t0 is not None and (best is None or t_end - t0 > best[1] - best[0]):
        best = (t0, t_end)
    return best


def plot(path, fits, grid, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [a for a in sysid.AXES if a in fits]
    fig, axs = plt.subplots(len(names), 1, figsize=(10, 2.6 * len(names)), sharex=True,
                            squeeze=False)
    t = grid.t - grid.t[0]
    for ax, name in zip(axs[:, 0], names):
        f = fits[name]
        unit = sysid.AXIS_UNITS[sysid.AXES.index(name)]
        ax.step(t, f.cmd, where="post", color="0.6", lw=1.0, label="command")
        ax.plot(t, f.meas, color="C0", lw=1.2, label="measured")
        ax.plot(t, f.model, color="C1", lw=1.2, ls="--", label="model")
        ax.set_ylabel("%s [%s]" % (name, unit))
        ax.set_title("%s: tau %.3f s, delay %.1f ms (%d samples), RMSE %.3g, R2 %.3f"
                     % (name, f.tau_s, 1000 * f.delay_s, f.delay_samples, f.rmse, f.r2),
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axs[-1, 0].set_xlabel("time [s] from the window start")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    """``rosrun gate_sim identify BAG ...`` (``nodes/identify``); returns the exit status."""
    args = parse_args(argv)
    if not os.path.isfile(args.bag):
        print("identify: no such bag: %s" % args.bag, file=sys.stderr)
        return 2
    explicit = bool(args.axes.strip())
    axes = [a.strip() for a in args.axes.split(",") if a.strip()] if explicit else list(sysid.AXES)
    bad = [a for a in axes if a not in sysid.AXES]
    if bad:
        print("identify: unknown axis %s (choose from %s)" % (", ".join(bad), ",".join(sysid.AXES)),
              file=sys.stderr)
        return 2
    try:
        cmd_t, cmd, vel_t, vel, states, bag_start = read_bag(
            args.bag, args.cmd_topic, args.vel_topic, args.state_topic, args.time)
        t_start = None if args.start is None else bag_start + args.start
        t_end = None if args.end is None else bag_start + args.end
        window = "whole bag"
        if args.state_topic and states:
            w = offboard_window(states, max(cmd_t[-1], vel_t[-1]))
            if w is None:
                raise ValueError("%s never reports armed + OFFBOARD: the vehicle did not follow "
                                 "the setpoints (pass --state-topic '' to fit anyway)"
                                 % args.state_topic)
            t_start = w[0] if t_start is None else max(t_start, w[0])
            t_end = w[1] if t_end is None else min(t_end, w[1])
            window = "armed + OFFBOARD %.2f..%.2f s" % (w[0] - bag_start, w[1] - bag_start)
        kw = {}
        if args.min_excitation is not None:
            kw["min_excitation"] = args.min_excitation
        res = sysid.identify(cmd_t, cmd, vel_t, vel, axes=axes, t_start=t_start, t_end=t_end,
                             max_delay=args.max_delay, subsample=not args.no_subsample,
                             skip_unexcited=not explicit, **kw)
        overrides = sysid.sim_overrides(res["fits"], spread=args.spread)
    except ValueError as e:
        print("identify: %s" % e, file=sys.stderr)
        return 1
    fits, grid = res["fits"], res["grid"]
    tab = sysid.table(fits, res["skipped"])
    span = "%.2f..%.2f s from the bag start (%d samples at %.0f Hz; %s)" % (
        grid.t[0] - bag_start, grid.t[-1] - bag_start, grid.t.size, 1.0 / spec.TS_S, window)
    print("identify %s: %s" % (args.bag, span))
    print(tab)
    for f in fits.values():
        for w in f.warnings:
            print("warning: %s: %s" % (f.axis, w))
    print("gate_sim overrides: %s" % overrides)
    if args.out:
        header = ["gate_sim response identified by `rosrun gate_sim identify` on %s"
                  % datetime.datetime.now().isoformat(timespec="seconds"),
                  "bag: %s" % os.path.abspath(args.bag),
                  "topics: %s -> %s; window %s" % (args.cmd_topic, args.vel_topic, span),
                  "model: gate_sim Tustin first-order lag + command delay (latency_steps)",
                  ""] + tab.splitlines() + [
                  "",
                  "tau_low_s/tau_high_s: identified tau -/+ %.1f %%; axes not fitted keep the "
                  "paper's values" % (100 * args.spread),
                  "latency_steps_min/max: the fitted integer delay d (the deterministic "
                  "model's) .. d + 1 (20 ms periods; the stochastic model draws one per episode)",
                  "use: python -m gate_td3.train --sim-config THIS.yaml",
                  "     roslaunch gate_bringup gate_sim.launch sim_config:=/abs/path/THIS.yaml"]
        text = sysid.yaml_text(overrides, header)
        d = os.path.dirname(os.path.abspath(args.out))
        os.makedirs(d, exist_ok=True)
        with open(args.out, "w") as fh:
            fh.write(text)
        try:
            SimConfig.from_yaml(args.out)
        except ValueError as e:  # pragma: no cover - sim_overrides keeps the keys valid
            print("identify: %s does not load as a gate_sim config: %s" % (args.out, e),
                  file=sys.stderr)
            return 1
        print("wrote %s" % args.out)
    if args.plot:
        d = os.path.dirname(os.path.abspath(args.plot))
        os.makedirs(d, exist_ok=True)
        plot(args.plot, fits, grid, "%s (%s)" % (os.path.basename(args.bag), window))
        print("wrote %s" % args.plot)
    return 0

