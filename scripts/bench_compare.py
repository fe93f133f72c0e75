#!/usr/bin/env python3
"""Compare ``make bench`` of two source trees: runs interleaved (old, new, old, ...) and the
median of every row, with the speed ratio new / old (old / new for times).

``python3 scripts/bench_compare.py OLD_TREE NEW_TREE [--rounds 5] [--out DIR]``. Each tree is a
checkout with its own catkin build (for another commit: ``git worktree add /tmp/old REV`` and
``ln -s $PWD/.venv /tmp/old/.venv``; ``make bench`` builds it). ``--parse DIR`` only reads the
``old_*.txt`` / ``new_*.txt`` outputs of an earlier run. Time nothing else while it runs.
"""
import argparse
import glob
import os
import re
import statistics
import subprocess
import sys

TIME_UNITS = ("ms", "us/call")


def read_table(path):
    """``{row name: (value, unit)}`` of one ``make bench`` output."""
    rows = {}
    with open(path) as f:
        for line in f:
            m = re.match(r"\| (.+?) \| ([\d,.]+) \| (\S+) \|", line)
            if not m or m.group(1) == "benchmark":
                continue
            name = m.group(1)
            if name in rows:  # the same name twice (fused on 2 and on 1 thread): the note's tail
                name += " [%s]" % line.split("|")[4].strip().split(",")[-1].strip()
            rows[name] = (float(m.group(2).replace(",", "")), m.group(3))
    return rows


def table(out_dir):
    old = [read_table(p) for p in sorted(glob.glob(os.path.join(out_dir, "old_*.txt")))]
    new = [read_table(p) for p in sorted(glob.glob(os.path.join(out_dir, "new_*.txt")))]
    if not old or not new:
        raise SystemExit("no old_*.txt / new_*.txt in %s" % out_dir)
    lines = ["| row | unit | old median | new median | speed new/old |",
             "|---|---|---:|---:|---:|"]
    below = 0
    for name, (_, unit) in old[0].items():
        a = [r[name][0] for r in old if name in r]
        b = [r[name][0] for r in new if name in r]
        if not b:
            continue
        ma, mb = statistics.median(a), statistics.median(b)
        ratio = ma / mb if unit in TIME_UNITS else mb / ma
        below += ratio < 0.9
        lines.append("| %s | %s | %.4g | %.4g | %.2f |" % (name, unit, ma, mb, ratio))
    lines.append("")
    lines.append("%d old and %d new runs; %d rows below 0.9" % (len(old), len(new), below))
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old", nargs="?")
    p.add_argument("new", nargs="?")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--out", default="bench_compare")
    p.add_argument("--parse", metavar="DIR", help="only print the table of an earlier run")
    args = p.parse_args(argv)
    if args.parse:
        print(table(args.parse))
        return 0
    if not (args.old and args.new):
        p.error("give OLD_TREE and NEW_TREE (or --parse DIR)")
    os.makedirs(args.out, exist_ok=True)
    for i in range(1, args.rounds + 1):
        for tag, tree in (("old", args.old), ("new", args.new)):
            path = os.path.join(args.out, "%s_%d.txt" % (tag, i))
            with open(path, "w") as f:
                rc = subprocess.call(["make", "-C", tree, "bench"], stdout=f,
                                     stderr=subprocess.STDOUT)
            print("round %d %s: rc %d (%s)" % (i, tag, rc, path), file=sys.stderr, flush=True)
    print(table(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
