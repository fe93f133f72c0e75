"""Policy evaluation and sim-to-real robustness sweeps: ``rosrun gate_td3 evaluate``.

::

    evaluate --policy actor.tflite|actor.pt|pd [--policy ...] [--episodes 1000]
             [--stochastic|--deterministic] [--seed S] [--out DIR] [--pd-gains YAML]
             [--sweeps [--sweep-episodes 200] [--sweep-tau 0.5,0.75,1,1.5,2]
                       [--sweep-latency-ms 0,20,40,60,80,100] [--sweep-noise 0,1,2,3]]
             [--plot-episodes 30] [--sim KEY=VALUE ...]

Every policy flies the same episodes (drone ``i`` is seeded ``seed + i``) on the vectorised core
env (:func:`gate_td3.evaluation.run_episodes`), the paper's stochastic model by default.

Policies
    ``*.tflite``: the exported actor through :class:`gate_policy.tflite_policy.TFLitePolicy`
    (the flight node's path, one observation per call; the sha256 in ``actor.json`` is checked),
    action repeat from ``actor.json`` ``training_config.action_repeat`` (default 1).
    ``*.pt``: an :class:`gate_td3.networks.Actor` state_dict as the trainer saves it
    (``actor.pt``), batched torch forward; action repeat from the sibling ``config.yaml``
    (``train.action_repeat``), else the sibling ``actor.json``, else 1.
    ``pd``: the PD baseline :class:`gate_policy.pd.PDController` (gains from ``--pd-gains``),
    action repeat 1.
    The column label is the path as given, or ``pd``.

Outputs (in ``--out``, default ``./eval_<timestamp>/``)
    ``results.csv`` / ``results.md``: one column per policy; rows success %, gate crash %,
    ground crash %, out of bounds %, timeout %, mean and 95th-percentile time to gate (s,
    successes), mean centre offset |(y, z)| and mean |yaw| at the gate, mean return (paper
    reward), episodes. ``trajectories.png``: a sample of episodes per policy, top (x-y) and side
    (x-z) views with the gate and the bounds. With ``--sweeps``: ``sweeps.csv`` / ``sweeps.md`` /
    ``sweeps.png``, success % and mean time to gate per policy for tau x0.5 ... x2
    (``tau_scale``), added command latency 0 ... 100 ms (``latency_steps_min = max``) and noise
    x0 ... x3 (``noise_scale``), each on the stochastic model (the ``--sweep-*`` flags replace
    the settings, e.g. to find where a policy falls off). ``summary.json`` holds it all.

Exit status: 0 done, 2 bad arguments or a policy that cannot be loaded (missing or corrupt file,
unknown policy spec), with the reason on stderr.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import sys
import time
from typing import Callable, Dict, List, Optional

import numpy as np

from gate_sim import spec
from gate_sim.config import SimConfig
from gate_sim.reward import OUTCOMES

from .evaluation import run_episodes, summarize
from .runfiles import command_line_args, parse_key_values, writable_dir_problem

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

#: Default settings of the robustness sweeps (``--sweep-tau`` etc. replace them).
SWEEP_DEFAULTS = {
    "tau_scale": (0.5, 0.75, 1.0, 1.5, 2.0),
    "latency_ms": (0, 20, 40, 60, 80, 100),
    "noise_scale": (0.0, 1.0, 2.0, 3.0),
}


def build_sweeps(values=None):
    """name -> (axis label, [(setting label, numeric x, sim overrides)]) for the given settings.

    :param values: ``{"tau_scale": [...], "latency_ms": [...], "noise_scale": [...]}``; missing
        entries take :data:`SWEEP_DEFAULTS`. Latencies must be multiples of the 20 ms period.
    """
    v = dict(SWEEP_DEFAULTS, **(values or {}))
    period_ms = 1000.0 * spec.TS_S
    for ms in v["latency_ms"]:
        steps = ms / period_ms
        if ms < 0 or abs(steps - round(steps)) > 1e-9 or round(steps) > 50:
            raise EvalError("sweep latency %g ms must be a multiple of %g ms in 0..%g ms"
                            % (ms, period_ms, 50 * period_ms))
    for name in ("tau_scale", "noise_scale"):
        if any(not (k >= 0 and math.isfinite(k)) for k in v[name]) or \
                (name == "tau_scale" and any(k <= 0 for k in v[name])):
            raise EvalError("bad %s sweep values %s" % (name, list(v[name])))
    return {
        "tau_scale": ("response time tau (x paper's stochastic range)", [
            ("x%g" % k, k, {"tau_scale": k}) for k in v["tau_scale"]]),
        "latency_ms": ("added command latency (ms)", [
            ("%g ms" % ms, ms, {"latency_steps_min": int(round(ms / period_ms)),
                                "latency_steps_max": int(round(ms / period_ms))})
            for ms in v["latency_ms"]]),
        "noise_scale": ("noise (x default sigma and clip)", [
            ("x%g" % k, k, {"noise_scale": k}) for k in v["noise_scale"]]),
    }

OUTCOME_COLOURS = {"success": "tab:green", "gate_crash": "tab:red", "ground_crash": "tab:brown",
                   "out_of_bounds": "tab:orange", "timeout": "tab:gray", "none": "black"}


class EvalError(RuntimeError):
    """Bad arguments or a policy that cannot be loaded; printed without a trace, exit 2."""


#: The default sweeps: tau x0.5 ... x2, latency 0 ... 100 ms, noise x0 ... x3.
SWEEPS = build_sweeps()


class Policy:
    """A loaded policy: ``act(obs (N, 8) float32) -> (N, 4)`` normalised actions."""

    def __init__(self, label: str, kind: str, act: Callable[[np.ndarray], np.ndarray],
                 action_repeat: int = 1, info: Optional[Dict] = None):
        self.label, self.kind, self.act = label, kind, act
        self.action_repeat = int(action_repeat)
        self.info = dict(info or {})
        if self.action_repeat < 1:
            raise EvalError("%s: action_repeat must be >= 1, got %r" % (label, action_repeat))

    def __call__(self, obs):
        return self.act(obs)


# ----------------------------------------------------------------------------------------------
# Loading policies
# ----------------------------------------------------------------------------------------------
def _repeat_from_json(path_json) -> Optional[int]:
    try:
        with open(path_json) as f:
            meta = json.load(f)
        r = (meta.get("training_config") or {}).get("action_repeat")
        return None if r is None else int(r)
    except (OSError, ValueError, TypeError, AttributeError):
        return None


def _repeat_from_config_yaml(path_yaml) -> Optional[int]:
    import yaml

    try:
        with open(path_yaml) as f:
            doc = yaml.safe_load(f)
        r = (doc.get("train") or {}).get("action_repeat")
        return None if r is None else int(r)
    except (OSError, ValueError, TypeError, AttributeError, yaml.YAMLError):
        return None


def load_tflite(path: str, label: Optional[str] = None) -> Policy:
    from gate_policy.tflite_policy import PolicyLoadError, TFLitePolicy

    try:
        pol = TFLitePolicy(path)
    except PolicyLoadError as e:
        raise EvalError(str(e))
    repeat = (pol.metadata.get("training_config") or {}).get("action_repeat", 1)
    try:
        repeat = int(repeat)
    except (TypeError, ValueError):
        raise EvalError("%s: bad training_config.action_repeat %r in its metadata" % (path, repeat))

    def act(obs):
        obs = np.asarray(obs, dtype=np.float32)
        out = np.empty((obs.shape[0], spec.ACTION_DIM))
        for i in range(obs.shape[0]):
            out[i] = pol(obs[i])
        return out

    return Policy(label or path, "tflite", act, repeat,
                  {"sha256": pol.sha256, "interpreter": pol.interpreter_module})


def load_torch(path: str, label: Optional[str] = None) -> Policy:
    import torch

    from .networks import Actor

    if not os.path.isfile(path):
        raise EvalError("policy file not found: %s" % path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle / zip errors of a corrupt or foreign file
        raise EvalError("%s is not a readable torch file: %s" % (path, str(e).splitlines()[0] if str(e) else e))
    if isinstance(state, dict) and "actor" in state and isinstance(state["actor"], dict):
        state = state["actor"]
    if not isinstance(state, dict):
        raise EvalError("%s does not hold an Actor state_dict (got %s)" % (path, type(state).__name__))
    actor = Actor()
    try:
        actor.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError) as e:
        raise EvalError("%s is not an 8-400-300-4 Actor state_dict: %s" % (path, str(e).splitlines()[0]))
    actor.eval()
    d = os.path.dirname(os.path.abspath(path))
    repeat = _repeat_from_config_yaml(os.path.join(d, "config.yaml"))
    source = "config.yaml"
    if repeat is None:
        repeat = _repeat_from_json(os.path.splitext(os.path.abspath(path))[0] + ".json")
        source = "actor.json"
    if repeat is None:
        repeat, source = 1, "default"

    def act(obs):
        with torch.no_grad():
            return actor(torch.as_tensor(np.asarray(obs, dtype=np.float32))).numpy().astype(np.float64)

    return Policy(label or path, "torch", act, repeat, {"action_repeat_from": source})


def load_pd(gains_yaml: Optional[str] = None, label: str = "pd") -> Policy:
    from gate_policy.pd import PDController, PDGains

    if gains_yaml:
        if not os.path.isfile(gains_yaml):
            raise EvalError("PD gains file not found: %s" % gains_yaml)
        try:
            gains = PDGains.from_yaml(gains_yaml)
        except Exception as e:
            raise EvalError("bad PD gains file %s: %s" % (gains_yaml, e))
    else:
        gains = PDGains()
    return Policy(label, "pd", PDController(gains), 1, {"gains": gains.to_dict()})


def load_policy(spec_str: str, pd_gains: Optional[str] = None) -> Policy:
    """``pd``, ``*.tflite`` or ``*.pt`` -> :class:`Policy`; anything else raises EvalError."""
    s = str(spec_str).strip()
    if s.lower() == "pd":
        return load_pd(pd_gains)
    ext = os.path.splitext(s)[1].lower()
    if ext not in (".tflite", ".pt"):
        raise EvalError("unknown policy %r: expected a .tflite file, an actor .pt file or 'pd'" % s)
    if not os.path.isfile(s):
        raise EvalError("policy file not found: %s" % s)
    return load_tflite(s) if ext == ".tflite" else load_torch(s)


# ----------------------------------------------------------------------------------------------
# Running
# ----------------------------------------------------------------------------------------------
def evaluate_policy(policy: Policy, episodes: int, seed: int, stochastic: bool = True,
                    sim: Optional[Dict] = None) -> Dict[str, float]:
    res = run_episodes(policy, episodes, seed=seed, stochastic=stochastic,
                       action_repeat=policy.action_repeat, sim=sim)
    return summarize(res)


def sample_trajectories(policy: Policy, n: int, seed: int, stochastic: bool = True,
                        sim: Optional[Dict] = None):
    """The first ``n`` episodes of the evaluation (same seeds), recorded every decision.

    :return: ``(traj (T, n, 8) with NaN after each end, outcome codes (n,))``.
    """
    res = run_episodes(policy, n, seed=seed, stochastic=stochastic,
                       action_repeat=policy.action_repeat, sim=sim, record_every=1)
    return res["traj"], res["outcome"]


def run_sweeps(policies: List[Policy], episodes: int, seed: int, sim: Optional[Dict] = None,
               log=None, sweeps=None) -> List[Dict]:
    """Success % and mean time to gate per sweep setting and policy, stochastic model.

    The same seeds at every setting (common random numbers), so the curves are smooth.
    """
    rows = []
    for sweep, (_, settings) in (sweeps or SWEEPS).items():
        for label, x, overrides in settings:
            for pol in policies:
                t0 = time.monotonic()
                s = evaluate_policy(pol, episodes, seed, True, dict(sim or {}, **overrides))
                rows.append({"sweep": sweep, "setting": label, "value": x, "policy": pol.label,
                             "success_pct": s["success_pct"],
                             "time_to_gate_mean_s": s["time_to_gate_mean_s"],
                             "gate_crash_pct": s["gate_crash_pct"],
                             "ground_crash_pct": s["ground_crash_pct"],
                             "out_of_bounds_pct": s["out_of_bounds_pct"],
                             "timeout_pct": s["timeout_pct"], "episodes": s["episodes"]})
                if log:
                    log("  sweep %-11s %-7s %-40s success %5.1f%%  time to gate %5.2f s  (%.1f s)"
                        % (sweep, label, _short(pol.label), s["success_pct"],
                           s["time_to_gate_mean_s"], time.monotonic() - t0))
    return rows


def _short(label, n=40):
    return label if len(label) <= n else "..." + label[-(n - 3):]


# ----------------------------------------------------------------------------------------------
# Tables
# ----------------------------------------------------------------------------------------------
def _fmt(fmt, v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt % v


def results_table(labels: List[str], rows: Dict[str, Dict]) -> List[List[str]]:
    """[[metric, value per policy...], ...] with the header first."""
    table = [["metric"] + list(labels)]
    for key, name, fmt in METRICS:
        table.append([name] + [_fmt(fmt, rows[lab].get(key)) for lab in labels])
    return table


def markdown(table: List[List[str]], align_first_left=True) -> str:
    table = [[str(c).replace("|", "\\|") for c in r] for r in table]  # cells may hold |x|
    head, body = table[0], table[1:]
    sep = [":---" if (i == 0 and align_first_left) else "---:" for i in range(len(head))]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def write_results(out_dir, labels, rows):
    table = results_table(labels, rows)
    with open(os.path.join(out_dir, "results.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["metric"] + list(labels))
        for key, name, _ in METRICS:  # full precision in the CSV
            w.writerow([name] + [rows[lab].get(key) for lab in labels])
    md = markdown(table)
    with open(os.path.join(out_dir, "results.md"), "w") as f:
        f.write(md + "\n")
    return md


def sweep_tables(labels, sweep_rows, sweeps=None) -> Dict[str, List[List[str]]]:
    """Per sweep: rows = settings, columns = policies, cells 'success % / mean time s'."""
    out = {}
    for sweep, (axis, settings) in (sweeps or SWEEPS).items():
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


def write_sweeps(out_dir, labels, sweep_rows, sweeps=None):
    keys = ["sweep", "setting", "value", "policy", "success_pct", "time_to_gate_mean_s",
            "gate_crash_pct", "ground_crash_pct", "out_of_bounds_pct", "timeout_pct", "episodes"]
    with open(os.path.join(out_dir, "sweeps.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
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


# ----------------------------------------------------------------------------------------------
# Plots
# ----------------------------------------------------------------------------------------------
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
                _short(label, 50), view, traj.shape[1],
                ", ".join("%d %s" % (v, k) for k, v in sorted(counts.items()))), fontsize=9)
    handles = [Line2D([], [], color=c, label=k) for k, c in OUTCOME_COLOURS.items() if k != "none"]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0.45 / height, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_sweeps(path, labels, sweep_rows, sweeps=None):
    """One column per sweep: success % (top) and mean time to gate (bottom) vs the setting."""
    plt = _plt()
    sweeps = sweeps or SWEEPS
    fig, axes = plt.subplots(2, len(sweeps), figsize=(5 * len(sweeps), 7), squeeze=False)
    for j, (sweep, (axis, settings)) in enumerate(sweeps.items()):
        for lab in labels:
            rs = [r for r in sweep_rows if r["sweep"] == sweep and r["policy"] == lab]
            if not rs:
                continue
            x = [r["value"] for r in rs]
            axes[0, j].plot(x, [r["success_pct"] for r in rs], "o-", label=_short(lab, 45))
            axes[1, j].plot(x, [r["time_to_gate_mean_s"] for r in rs], "o-", label=_short(lab, 45))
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


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------
def _floats(text):
    try:
        vals = tuple(float(t) for t in str(text).split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError("expected comma-separated numbers, got %r" % text)
    if not vals:
        raise argparse.ArgumentTypeError("expected at least one number")
    return vals


def _csv(vals):
    return ",".join("%g" % v for v in vals)


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="evaluate", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", action="append", nargs="+", required=True, metavar="SPEC",
                   help="actor.tflite, actor.pt or pd (repeatable)")
    p.add_argument("--episodes", type=int, default=1000)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--stochastic", dest="stochastic", action="store_true", default=True,
                   help="the paper's stochastic model (default)")
    g.add_argument("--deterministic", dest="stochastic", action="store_false")
    p.add_argument("--seed", type=int, default=10_000, help="drone i of a run is seeded seed + i")
    p.add_argument("--out", default="", help="output folder (default ./eval_<timestamp>)")
    p.add_argument("--sweeps", action="store_true", help="also run the robustness sweeps")
    p.add_argument("--sweep-episodes", type=int, default=200, help="episodes per sweep point")
    p.add_argument("--sweep-tau", type=_floats, default=None, metavar="K,K,...",
                   help="tau_scale settings (default %s)" % _csv(SWEEP_DEFAULTS["tau_scale"]))
    p.add_argument("--sweep-latency-ms", type=_floats, default=None, metavar="MS,MS,...",
                   help="added latencies, multiples of 20 ms (default %s)"
                   % _csv(SWEEP_DEFAULTS["latency_ms"]))
    p.add_argument("--sweep-noise", type=_floats, default=None, metavar="K,K,...",
                   help="noise_scale settings (default %s)" % _csv(SWEEP_DEFAULTS["noise_scale"]))
    p.add_argument("--pd-gains", default="", metavar="YAML", help="PD gains for the 'pd' policy")
    p.add_argument("--plot-episodes", type=int, default=30,
                   help="episodes per policy in trajectories.png (0 = no plot)")
    p.add_argument("--sim", action="append", default=[], metavar="KEY=VALUE",
                   help="gate_sim SimConfig override for every run, e.g. --sim latency_steps_max=3")
    return p.parse_args(argv)


def _sim_overrides(items, stochastic):
    try:
        out = parse_key_values(items, "--sim")
    except ValueError as e:
        raise EvalError(str(e))
    try:
        SimConfig.from_dict(out, base=SimConfig(stochastic=stochastic))
    except (TypeError, ValueError) as e:
        raise EvalError("bad --sim: %s" % e)
    return out


def _prepare_out(out):
    if not out:
        out = "eval_" + datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = os.path.abspath(os.path.expanduser(out))
    problem = writable_dir_problem(out)
    if problem:
        raise EvalError("output folder %s is not writable: %s" % (out, problem))
    return out


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def _print(text):
    """Print to stdout; if stdout is a closed pipe (``| head``), go on without it."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def run(args) -> int:
    if args.episodes < 1 or args.sweep_episodes < 1 or args.plot_episodes < 0:
        raise EvalError("--episodes and --sweep-episodes must be >= 1, --plot-episodes >= 0")
    specs = [s for group in args.policy for s in group]
    sweeps = build_sweeps({k: v for k, v in (("tau_scale", args.sweep_tau),
                                             ("latency_ms", args.sweep_latency_ms),
                                             ("noise_scale", args.sweep_noise)) if v})
    sim = _sim_overrides(args.sim, args.stochastic)
    policies: List[Policy] = []
    for s in specs:
        pol = load_policy(s, args.pd_gains or None)
        base, k = pol.label, 2
        while pol.label in [q.label for q in policies]:  # the same spec twice: keep columns apart
            pol.label = "%s #%d" % (base, k)
            k += 1
        policies.append(pol)
    out = _prepare_out(args.out)
    try:
        import torch

        torch.set_num_threads(1)  # batches of a few hundred rows: one thread is fastest
    except ImportError:
        pass
    labels = [p.label for p in policies]
    cfg = SimConfig.from_dict(sim, base=SimConfig(stochastic=args.stochastic))
    _log("[evaluate] %d policies, %d %s episodes each (seeds %d..%d), output %s"
         % (len(policies), args.episodes, "stochastic" if args.stochastic else "deterministic",
            args.seed, args.seed + args.episodes - 1, out))

    rows, samples, timing = {}, [], {}
    for pol in policies:
        t0 = time.monotonic()
        rows[pol.label] = evaluate_policy(pol, args.episodes, args.seed, args.stochastic, sim)
        timing[pol.label] = time.monotonic() - t0
        r = rows[pol.label]
        _log("[evaluate] %-40s (%s, action repeat %d): success %.1f%%, time to gate %.2f s, "
             "return %.1f  (%.1f s)" % (_short(pol.label), pol.kind, pol.action_repeat,
                                        r["success_pct"], r["time_to_gate_mean_s"],
                                        r["return_mean"], timing[pol.label]))
        if args.plot_episodes:
            n = min(args.plot_episodes, args.episodes)
            traj, outc = sample_trajectories(pol, n, args.seed, args.stochastic, sim)
            samples.append((pol.label, traj, outc))
    md = write_results(out, labels, rows)
    _print("## Evaluation: %d %s episodes per policy, seed %d\n\n%s"
           % (args.episodes, "stochastic" if args.stochastic else "deterministic", args.seed, md))
    if samples:
        plot_trajectories(os.path.join(out, "trajectories.png"), samples, cfg.bounds)

    sweep_rows = []
    if args.sweeps:
        _log("[evaluate] sweeps: %d episodes per point" % args.sweep_episodes)
        sweep_rows = run_sweeps(policies, args.sweep_episodes, args.seed, sim, log=_log,
                                sweeps=sweeps)
        smd = write_sweeps(out, labels, sweep_rows, sweeps)
        plot_sweeps(os.path.join(out, "sweeps.png"), labels, sweep_rows, sweeps)
        _print("\n## Robustness sweeps: %d stochastic episodes per point\n\n%s"
               % (args.sweep_episodes, smd))

    summary = {
        "args": {k: v for k, v in vars(args).items()},
        "sim": cfg.to_dict(),
        "policies": [{"label": p.label, "kind": p.kind, "action_repeat": p.action_repeat,
                      "eval_seconds": round(timing[p.label], 2), **p.info} for p in policies],
        "results": rows, "sweeps": sweep_rows,
    }
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2, default=float)
    _print("\noutputs: %s" % out)
    return 0


def main(argv=None):
    if argv is None:
        argv = command_line_args()
    try:
        args = parse_args(argv)
    except SystemExit as e:  # argparse: usage errors exit 2, --help exits 0
        return int(e.code) if isinstance(e.code, int) else 2
    try:
        return run(args)
    except EvalError as e:
        print("evaluate: error: %s" % e, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
