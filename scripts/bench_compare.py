#!/usr/bin/env python3
"""Compare ``make bench`` of two source trees: runs interleaved (old, new, old, ...) and the
median of every row, with the speed ratio new / old (old / new for times).

``python3 scripts/bench_compare.py OLD_TREE NEW_TREE [--rounds 5] [--out DIR]``. Each tree is a
checkout with its own catkin build (for another commit: ``git worktree add /tmp/old REV`` and
``ln -s $PWD/.venv /tmp/old/.venv``; ``make bench`` builds it). More trees interleave too, named
by ``--tags`` (default ``old,new``; e.g. three trees ``--tags base17,base18,new``). ``--parse DIR
[--pair OLD,NEW]`` only reads the ``OLD_*.txt`` / ``NEW_*.txt`` outputs of an earlier run (default
``old,new``). Time nothing else while it runs.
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


def table(out_dir, old_tag="old", new_tag="new"):
    old = [read_table(p) for p in sorted(glob.glob(os.path.join(out_dir, old_tag + "_*.txt")))]
    new = [read_table(p) for p in sorted(glob.glob(os.path.join(out_dir, new_tag + "_*.txt")))]
    if not old or not new:
        raise SystemExit("no %s_*.txt / %s_*.txt in %s" % (old_tag, new_tag, out_dir))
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
    p.add_argument("trees", nargs="*", help="OLD_TREE NEW_TREE (or more, with --tags)")
    p.add_argument("--tags", default="old,new", help="a name per tree (comma-separated)")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--out", default="bench_compare")
    p.add_argument("--parse", metavar="DIR", help="only print the table of an earlier run")
    p.add_argument("--pair", default="old,new", help="with --parse: the two tags to compare")
    p.add_argument("--bench-args", default=None, metavar="ARGS",
                   help="passed as make bench ARGS=..., e.g. \"--only bf16\" (a subset of rows)")
    args = p.parse_args(argv)
    if args.parse:
        old_tag, new_tag = args.pair.split(",")
        print(table(args.parse, old_tag, new_tag))
        return 0
    tags = args.tags.split(",")
    if len(args.trees) < 2 or len(tags) != len(args.trees):
        p.error("give OLD_TREE and NEW_TREE (or more trees with as many --tags), or --parse DIR")
    os.makedirs(args.out, exist_ok=True)
    for i in range(1, args.rounds + 1):
        for tag, tree in zip(tags, args.trees):
            path = os.path.join(args.out, "%s_%d.txt" % (tag, i))
            with open(path, "w") as f:
                cmd = ["make", "-C", tree, "bench"]
                if args.bench_args:
                    cmd.append("ARGS=%s" % args.bench_args)
                rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT)
            print("round %d %s: rc %d (%s)" % (i, tag, rc, path), file=sys.stderr, flush=True)
    print(table(args.out, tags[0], tags[-1]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
