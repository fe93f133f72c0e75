"""Record the simulator parity fixtures (tests/parity/test_parity.py replays them).

    source scripts/env.sh
    git worktree add /tmp/base <commit>          # the code to record, untouched by later edits
    python tests/parity/record.py --out tests/parity/fixtures --src-root /tmp/base

``--src-root`` puts ``<root>/src/*/src`` first on ``sys.path`` (the generated gate_sim.msg /
gate_sim.srv still come from the sourced devel space, see ``parity_lib.attach_generated_msgs``)
and checks that every simulator module is imported from there; without it the modules are the
ones the environment resolves (this checkout). Writes one ``<config>.npz`` per configuration
and ``meta.json`` (commit, date, CPU, versions, module files, outcome histograms).
"""
import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git(root, *args):
    try:
        return subprocess.run(["git", "-C", str(root)] + list(args), check=True,
                              capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError) as e:
        return "<git failed: %s>" % e


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(HERE / "fixtures"), help="fixture folder")
    ap.add_argument("--src-root", help="repository root whose src/*/src to record (first on "
                                       "sys.path); default: what the environment imports")
    ap.add_argument("--commit", help="commit recorded in meta.json (default: git rev-parse HEAD "
                                     "of the source root)")
    ap.add_argument("--only", nargs="*", help="record only these configurations (meta.json "
                                              "keeps the others' entries)")
    args = ap.parse_args(argv)

    src_root = Path(args.src_root).resolve() if args.src_root else None
    if src_root is not None:
        for p in reversed(sorted((src_root / "src").glob("*/src"))):
            sys.path.insert(0, str(p))
    sys.path.insert(0, str(HERE.parent))  # tests/, for the parity package
    from parity import parity_lib as pl

    files = pl.module_files()
    print("modules:")
    for name, f in files.items():
        print("  %-26s %s" % (name, f))
    root = src_root
    if root is None:
        root = Path(files["gate_sim.envs.env"]).resolve().parents[5]
    elif not all(str(Path(files[m]).resolve()).startswith(str(src_root) + os.sep)
                 for m in files if not m.endswith((".msg", ".srv"))):
        sys.exit("record.py: some simulator modules do not come from %s (see above)" % src_root)
    for m in ("gate_sim.msg", "gate_sim.srv"):
        if files[m].startswith("<not importable"):
            sys.exit("record.py: %s is needed for the ROS configurations: source scripts/env.sh"
                     % m)
    commit = args.commit or _git(root, "rev-parse", "HEAD")
    dirty = _git(root, "status", "--porcelain", "--", "src")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta_path = out / "meta.json"
    meta = {"configs": {}}
    if args.only and meta_path.exists():
        meta = json.loads(meta_path.read_text())
    import gymnasium
    import numpy as np

    meta.update({
        "commit": commit, "src_root": str(root), "src_dirty": bool(dirty),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cpu": _cpu_model(), "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "numpy": np.__version__, "gymnasium": gymnasium.__version__, "modules": files,
        "seed0": pl.SEED0, "rtol": pl.RTOL, "atol": pl.ATOL})
    if dirty:
        print("warning: %s/src has uncommitted changes:\n%s" % (root, dirty))
    weak = []
    names = [c["name"] for c in pl.configs()]
    for cfg in pl.configs():
        if args.only and cfg["name"] not in args.only:
            continue
        t = time.perf_counter()
        arrays = pl.run_config(cfg)
        dt = time.perf_counter() - t
        path = out / (cfg["name"] + ".npz")
        pl.save(path, arrays)
        hist = pl.histogram(arrays)
        episodes = int(len(arrays["x_outcome"]))
        periods = int(arrays["x_length"].sum())
        print("%-40s %4d episodes %7d periods %6.1f s  %s" % (cfg["name"], episodes, periods,
                                                            dt, hist), flush=True)
        good = {"success", "finished"} & set(hist)
        if len(hist) < 3 or not good:
            weak.append(cfg["name"])
        meta["configs"][cfg["name"]] = {
            "config": cfg, "episodes": episodes, "periods": periods, "histogram": hist,
            "record_s": round(dt, 2), "bytes": path.stat().st_size,
            "full_index": arrays["x_full_index"].tolist()}
    meta["configs"] = {k: meta["configs"][k] for k in names if k in meta["configs"]}
    stale = sorted(p.name for p in out.glob("*.npz") if p.stem not in names)
    for name in stale:
        (out / name).unlink()
        print("removed stale %s" % name)
    meta_path.write_text(json.dumps(meta, indent=1, sort_keys=False) + "\n")
    total = sum(p.stat().st_size for p in out.iterdir())
    print("wrote %d configurations to %s (%.2f MB), commit %s%s"
          % (len(meta["configs"]), out, total / 1e6, commit, " (dirty)" if dirty else ""))
    if weak:
        print("warning: fewer than 3 outcomes or no successes in: %s" % ", ".join(weak))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
