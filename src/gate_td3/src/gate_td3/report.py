"""The evaluator's outputs: results and sweep tables (CSV, markdown) and the PNG plots.

Layout of ``results.*``, ``sweeps.*``, ``trajectories.png`` and ``sweeps.png``:
docs/evaluation.md. Input rows come from :mod:`gate_td3.rollouts`; race courses have their
metrics (:data:`COURSE_METRICS`) and top views (:func:`plot_course_trajectories`; docs/course.md,
"Evaluation").
"""
from __future__ import annotations

import csv
import math
import os
from typing import Dict, List

import numpy as np

from gate_sim.core import spec
from gate_sim.core.reward import OUTCOMES

#: Table rows: (summary key, label, format).
METRICS = (
    ("success_pct", "success %", "%.1f"),
    ("gate_crash_pct", "gate crash %", "%.1f"),
    ("ground_crash_pct", "ground crash %", "%.1f"),
    ("out_of_bounds_pct", "out of bounds %", "%.1f"),
    ("timeout_pct", "timeout %", "%.1f"),
    ("time_to_gate_mean_s", "time to gate, mean (s)", "%.2f"),
    ("time_to_gate_p95_s", "time to gate, 95th pct (s)", "%.2f"),
    ("centre_offset_mean_m", "centre offset |(y,z)| at gate, mean (m)", "%.3f"),
    ("abs_yaw_at_gate_mean_rad", "|yaw| at gate, mean (rad)", "%.3f"),
    ("return_mean", "return, mean", "%.1f"),
    ("episodes", "episodes", "%d"),
)

#: Table rows on race courses: (summary key, label, format).
COURSE_METRICS = (
    ("completion_pct", "completion %", "%.1f"),
    ("gate_crash_pct", "gate crash %", "%.1f"),
    ("ground_crash_pct", "ground crash %", "%.1f"),
    ("out_of_bounds_pct", "out of bounds %", "%.1f"),
    ("timeout_pct", "timeout %", "%.1f"),
    ("gates_passed_mean", "gates passed, mean", "%.2f"),
    ("gate_completion_pct", "gates passed / gates %", "%.1f"),
    ("lap_time_mean_s", "lap time, mean (s)", "%.2f"),
    ("lap_time_p95_s", "lap time, 95th pct (s)", "%.2f"),
    ("lap_time_over_bound_mean", "lap time / lower bound, mean", "%.2f"),
    ("lap_time_vs_pd", "lap time / PD chained (courses both finish)", "%.3f"),
    ("both_finished", "courses both finish (with PD)", "%d"),
    ("return_mean", "return, mean", "%.1f"),
    ("episodes", "episodes", "%d"),
)

#: Columns of sweeps.csv (the rows of :func:`gate_td3.rollouts.run_sweeps`).
SWEEP_FIELDS = ("sweep", "setting", "value", "policy", "success_pct", "time_to_gate_mean_s",
                "gate_crash_pct", "ground_crash_pct", "out_of_bounds_pct", "timeout_pct",
                "episodes")

OUTCOME_COLOURS = {"success": "tab:green", "gate_crash": "tab:red", "ground_crash": "tab:brown",
                   "out_of_bounds": "tab:orange", "timeout": "tab:gray", "none": "black"}


def short_label(label, n=40):
    """``label`` cut to its last ``n`` characters (``...`` in front) for logs and plot titles."""
    return label if len(label) <= n else "..." + label[-(n - 3):]


# -- tables ------------------------------------------------------------------------------------


def _fmt(fmt, v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt % v


def results_table(labels: List[str], rows: Dict[str, Dict], metrics=METRICS) -> List[List[str]]:
    """[[metric, value per policy...], ...] with the header first."""
    table = [["metric"] + list(labels)]
    for key, name, fmt in metrics:
        table.append([name] + [_fmt(fmt, rows[lab].get(key)) for lab in labels])
    return table


def markdown(table: List[List[str]], align_first_left=True) -> str:
    table = [[str(c).replace("|", "\\|") for c in r] for r in table]  # cells may hold |x|
    head, body = table[0], table[1:]
    sep = [":---" if (i == 0 and align_first_left) else "---:" for i in range(len(head))]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def write_results(out_dir, labels, rows_by, metrics=METRICS, by=None):
    """``results.csv`` (full precision) and ``results.md``; returns the markdown.

    :param rows_by: ``{section label: {policy label: summary row}}``, one table per section.
    :param by: what the sections are (``"course"``): the first column of the CSV and the tables'
        headings; None (the single gate): one section, without either.
    """
    first = [by] if by else []
    with open(os.path.join(out_dir, "results.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(first + ["metric"] + list(labels))
        for section, rows in rows_by.items():
            for key, name, _ in metrics:
                w.writerow([section] * len(first) + [name] + [rows[lab].get(key) for lab in labels])
    md = "\n\n".join(("### %s %s\n\n" % (by, section) if by else "")
                      + markdown(results_table(labels, rows, metrics))
                      for section, rows in rows_by.items())
    with open(os.path.join(out_dir, "results.md"), "w") as f:
        f.write(md + "\n")
    return md


def sweep_tables(labels, sweep_rows, sweeps) -> Dict[str, List[List[str]]]:
    """Per sweep: rows = settings, columns = policies, cells 'success % / mean time s'."""
    out = {}
    for sweep, (axis, settings) in sweeps.items():
        t = [[axis] + list(labels)]
        for label, _, _ in settings:
            cells = [label]
            for lab in labels:
                r = next((r for r in sweep_rows if r["sweep"] == sweep and r["setting"] == label
                          and r["policy"] == lab), None)
                cells.append("-" if r is None else "%s %% / %s s" % (
                    _fmt("%.1f", r["success_pct"]), _fmt("%.2f", r["time_to_gate_mean_s"])))
            t.append(cells)
        out[sweep] = t
    return out


def write_sweeps(out_dir, labels, sweep_rows, sweeps):
    """``sweeps.csv`` and ``sweeps.md``; returns the markdown."""
    with open(os.path.join(out_dir, "sweeps.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(SWEEP_FIELDS))
        w.writeheader()
        for r in sweep_rows:
            w.writerow(r)
    parts = []
    for sweep, t in sweep_tables(labels, sweep_rows, sweeps).items():
        parts.append("### %s (success %% / mean time to gate)\n\n%s" % (sweep, markdown(t)))
    md = "\n\n".join(parts)
    with open(os.path.join(out_dir, "sweeps.md"), "w") as f:
        f.write(md + "\n")
    return md


# -- plots -------------------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw_scene(ax, view, bounds):
    """Bounds rectangle, gate frame (posts) and opening for the 'top' (x-y) or 'side' (x-z) view."""
    from matplotlib.patches import Rectangle

    j = 1 if view == "top" else 2  # the lateral axis of this view
    (x0, x1), (l0, l1) = bounds[0], bounds[j]
    ax.add_patch(Rectangle((x0, l0), x1 - x0, l1 - l0, fill=False, ls="--", lw=0.8, ec="k"))
    dx = spec.GATE_HALF_M[0]
    outer, inner = spec.GATE_HALF_M[j], spec.GATE_OPENING_HALF_M[j - 1]
    for lo in (inner, -outer):  # the two sides of the frame
        ax.add_patch(Rectangle((-dx, lo), 2 * dx, outer - inner, color="k", zorder=5))
    ax.plot([0, 0], [-inner, inner], color="tab:blue", lw=1.5, ls=":", zorder=5)
    if view == "side":
        ax.axhline(spec.Z_GROUND_M, color="tab:brown", lw=1.2)
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(l0 - 0.3, l1 + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, gate frame)")
    ax.set_ylabel("y (m)" if view == "top" else "z (m)")


def plot_trajectories(path, samples: List, bounds=None):
    """``samples``: [(label, traj (T, n, 8), outcomes (n,))] -> PNG, one row per policy."""
    plt = _plt()
    from matplotlib.lines import Line2D

    bounds = np.asarray(spec.BOUNDS_M if bounds is None else bounds)
    n = len(samples)
    height = 3.6 * n + 0.5
    fig, axes = plt.subplots(n, 2, figsize=(14, height), squeeze=False)
    for row, (label, traj, outcome) in enumerate(samples):
        counts = {}
        for j, view in enumerate(("top", "side")):
            ax = axes[row, j]
            _draw_scene(ax, view, bounds)
            lat = 1 if view == "top" else 2
            for i in range(traj.shape[1]):
                name = OUTCOMES[int(outcome[i])]
                if j == 0:
                    counts[name] = counts.get(name, 0) + 1
                c = OUTCOME_COLOURS.get(name, "k")
                ax.plot(traj[:, i, 0], traj[:, i, lat], color=c, lw=0.8, alpha=0.8)
                ax.plot(traj[0, i, 0], traj[0, i, lat], "o", color=c, ms=2.5)
            ax.set_title("%s - %s view (%d episodes: %s)" % (
                short_label(label, 50), view, traj.shape[1],
                ", ".join("%d %s" % (v, k) for k, v in sorted(counts.items()))), fontsize=9)
    handles = [Line2D([], [], color=c, label=k) for k, c in OUTCOME_COLOURS.items() if k != "none"]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0.45 / height, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_sweeps(path, labels, sweep_rows, sweeps):
    """One column per sweep: success % (top) and mean time to gate (bottom) vs the setting."""
    plt = _plt()
    fig, axes = plt.subplots(2, len(sweeps), figsize=(5 * len(sweeps), 7), squeeze=False)
    for j, (sweep, (axis, settings)) in enumerate(sweeps.items()):
        for lab in labels:
            rs = [r for r in sweep_rows if r["sweep"] == sweep and r["policy"] == lab]
            if not rs:
                continue
            x = [r["value"] for r in rs]
            axes[0, j].plot(x, [r["success_pct"] for r in rs], "o-", label=short_label(lab, 45))
            axes[1, j].plot(x, [r["time_to_gate_mean_s"] for r in rs], "o-",
                            label=short_label(lab, 45))
        axes[0, j].set_ylim(-3, 103)
        axes[0, j].axhline(90, color="grey", lw=0.6, ls=":")
        axes[0, j].set_ylabel("success %")
        axes[1, j].set_ylabel("mean time to gate (s)")
        for i in range(2):
            axes[i, j].set_xlabel(axis)
            axes[i, j].set_xticks([s[1] for s in settings])
            axes[i, j].grid(alpha=0.3)
        axes[0, j].set_title(sweep)
    axes[0, 0].legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


#: Line colours of the policies in :func:`plot_course_trajectories`, in order.
POLICY_COLOURS = ("tab:blue", "tab:orange", "tab:purple", "tab:cyan", "tab:olive", "tab:pink")


def _draw_course(ax, course):
    """Top view of a course: flight volume, start, every gate's frame (posts) and opening,
    numbered, with an arrow along its direction of passage."""
    from matplotlib.patches import Rectangle

    v = course.flight_volume
    ax.add_patch(Rectangle((v[0, 0], v[1, 0]), v[0, 1] - v[0, 0], v[1, 1] - v[1, 0], fill=False,
                           ls="--", lw=0.8, ec="k"))
    outer, inner = float(spec.GATE_HALF_M[1]), float(spec.GATE_OPENING_HALF_M[0])
    for i, g in enumerate(course.gates):
        c, s = np.cos(g.yaw), np.sin(g.yaw)
        lat = np.array([-s, c])  # the gate's y axis in the world
        centre = np.array([g.x, g.y])
        for sign in (1.0, -1.0):  # the two posts
            a, b = centre + sign * inner * lat, centre + sign * outer * lat
            ax.plot([a[0], b[0]], [a[1], b[1]], color="k", lw=3, zorder=5)
        a, b = centre - inner * lat, centre + inner * lat
        ax.plot([a[0], b[0]], [a[1], b[1]], color="tab:blue", lw=1.2, ls=":", zorder=5)
        ax.annotate("", xy=(g.x + 0.6 * c, g.y + 0.6 * s), xytext=(g.x, g.y),
                    arrowprops=dict(arrowstyle="->", color="k", lw=0.8), zorder=6)
        ax.text(g.x + 1.1 * outer * lat[0], g.y + 1.1 * outer * lat[1], str(i), fontsize=8,
                zorder=6)
    st = course.start
    ax.plot(st[0], st[1], "k^", ms=6, zorder=6)
    ax.set_xlim(v[0, 0] - 0.3, v[0, 1] + 0.3)
    ax.set_ylim(v[1, 0] - 0.3, v[1, 1] + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, world)")
    ax.set_ylabel("y (m)")


def plot_course_trajectories(path, panels: List, ncols=3):
    """Top views of flights over courses: ``panels`` = [(title, course, [(policy label,
    traj (T, n, 8) world states with NaN after each end, outcomes (n,)), ...]), ...] -> PNG.
    Each policy has its colour; an episode's end is marked o (finished) or x (anything else)."""
    plt = _plt()
    from matplotlib.lines import Line2D

    from gate_sim.core.course_rules import COURSE_OUTCOMES, FINISHED

    ncols = max(1, min(ncols, len(panels)))
    nrows = int(math.ceil(len(panels) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.5 * ncols, 4.8 * nrows + 0.5),
                             squeeze=False)
    labels = []
    for k, (title, course, flights) in enumerate(panels):
        ax = axes[k // ncols, k % ncols]
        _draw_course(ax, course)
        counts = []
        for label, traj, outcome in flights:
            if label not in labels:
                labels.append(label)
            colour = POLICY_COLOURS[labels.index(label) % len(POLICY_COLOURS)]
            for i in range(traj.shape[1]):
                x, y = traj[:, i, 0], traj[:, i, 1]
                ax.plot(x, y, color=colour, lw=0.8, alpha=0.8)
                last = np.flatnonzero(np.isfinite(x))
                if last.size:
                    ok = int(outcome[i]) == FINISHED
                    ax.plot(x[last[-1]], y[last[-1]], "o" if ok else "x",
                            color=colour if ok else "tab:red", ms=4, zorder=7)
            names = [COURSE_OUTCOMES[int(o)] for o in outcome]
            counts.append("%s %d/%d" % (short_label(label, 18), names.count("finished"),
                                        len(names)))
        ax.set_title("%s\n%s" % (title, ", ".join(counts)), fontsize=8)
    for k in range(len(panels), nrows * ncols):
        axes[k // ncols, k % ncols].axis("off")
    handles = [Line2D([], [], color=POLICY_COLOURS[i % len(POLICY_COLOURS)],
                      label=short_label(lab, 40)) for i, lab in enumerate(labels)]
    handles += [Line2D([], [], ls="", marker="o", color="k", label="finished"),
                Line2D([], [], ls="", marker="x", color="tab:red", label="crash / out / timeout")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0.5 / (4.8 * nrows + 0.5), 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)
