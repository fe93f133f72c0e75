#!/usr/bin/env python3
"""Count code lines of Python sources: no docstrings, comments or blank lines (issue 17's measure).

``python3 scripts/code_lines.py [ROOT] [--by-file]`` counts ``src/`` and ``benchmarks/`` under
ROOT (default: the repository): every ``*.py`` file plus the extensionless node scripts whose
first line is a Python shebang. A line counts when it holds a token other than a comment, a
newline or a docstring (a string expression statement).
"""
import argparse
import ast
import io
import os
import sys
import tokenize


def docstring_lines(source):
    """Line numbers covered by string expression statements (docstrings)."""
    lines = set()
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            lines.update(range(node.lineno, node.end_lineno + 1))
    return lines


def code_lines(source):
    skip = docstring_lines(source)
    lines = set()
    ignore = (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
              tokenize.ENDMARKER, tokenize.ENCODING)
    for tok in tokenize.tokenize(io.BytesIO(source.encode()).readline):
        if tok.type in ignore:
            continue
        for ln in range(tok.start[0], tok.end[0] + 1):
            if ln not in skip:
                lines.add(ln)
    return len(lines)


def python_files(root):
    for top in ("src", "benchmarks"):
        for d, dirs, files in os.walk(os.path.join(root, top)):
            dirs[:] = sorted(x for x in dirs if x != "__pycache__")
            for f in sorted(files):
                path = os.path.join(d, f)
                if f.endswith(".py"):
                    yield path
                elif "." not in f:
                    try:
                        with open(path, "rb") as fh:
                            first = fh.readline()
                    except OSError:
                        continue
                    if first.startswith(b"#!") and b"python" in first:
                        yield path


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("root", nargs="?", default=os.path.join(os.path.dirname(__file__), ".."))
    p.add_argument("--by-file", action="store_true")
    args = p.parse_args(argv)
    total = 0
    for path in python_files(args.root):
        with open(path, encoding="utf-8") as f:
            n = code_lines(f.read())
        total += n
        if args.by_file:
            print("%6d %s" % (n, os.path.relpath(path, args.root)))
    print("%d code lines in src/ and benchmarks/" % total)
    return 0


if __name__ == "__main__":
    sys.exit(main())
