"""Benchmark rows and the markdown table: register, run, print.

A row is a function ``f(seconds) -> (name, value, unit[, note])``; one that cannot run here
raises :class:`SkipRow` and is listed as skipped with the reason. :func:`time_loop` is the
shared timing rule: the best of three equal windows (the machine may be shared).
"""
from __future__ import annotations

import importlib
import os
import platform
import time
from dataclasses import dataclass
from typing import Callable, List, Optional

import numpy as np

from gate_sim.core import spec


class SkipRow(Exception):
    """Raised by a row function that cannot run here; the message says why."""


@dataclass
class Row:
    func: Callable[[float], tuple]
    name: str
    group: str = "sim"


@dataclass
class Result:
    name: str
    value: Optional[float]
    unit: str
    note: str = ""
    group: str = "sim"
    skipped: Optional[str] = None


#: Registered rows, in the order they print.
ROWS: List[Row] = []


def register(func=None, *, name=None, group="sim"):
    """Register a row function ``f(seconds) -> (name, value, unit[, note])``.

    Use as ``@register``, ``@register(group="td3")`` or ``register(f, name="...")``; ``name`` is
    what ``--only`` matches and what a skipped row prints (default: the function name).
    """

    def deco(f):
        ROWS.append(Row(f, name or getattr(f, "__name__", "row"), group))
        return f

    return deco(func) if func is not None else deco


def guarded(func):
    """An optional row: a missing dependency or an unreachable service becomes a skipped row."""

    def row(seconds):
        try:
            return func(seconds)
        except SkipRow:
            raise
        except ImportError as e:
            raise SkipRow("not available here (%s)" % e)
        except Exception as e:  # e.g. no ROS master, a node that did not answer
            raise SkipRow("%s: %s" % (type(e).__name__, e))

    return row


def skip_row(reason):
    """A row that is always skipped with ``reason``."""

    def row(seconds):
        raise SkipRow(reason)

    return row


def register_module_rows(modname, name, group):
    """The rows of an optional benchmark module (its ``register_rows()``), each :func:`guarded`;
    one skipped row named ``name`` when the module cannot be imported or registers nothing."""
    try:
        mod = importlib.import_module(modname)
    except ImportError as e:
        register(skip_row("%s not available (%s)" % (modname, e)), name=name, group=group)
        return
    before = len(ROWS)
    if callable(getattr(mod, "register_rows", None)):
        mod.register_rows()
    if len(ROWS) == before:
        register(skip_row("%s registered no rows" % modname), name=name, group=group)
    for row in ROWS[before:]:
        row.func = guarded(row.func)


def time_loop(step, seconds, warmup=0.05, chunks=3):
    """Call ``step()`` (returns units done) for ``warmup``, then for ``seconds`` split into
    ``chunks`` equal windows; return the best window's units per second (the machine may be
    shared, and interference only ever slows a window down)."""
    t_end = time.perf_counter() + warmup
    while time.perf_counter() < t_end:
        step()
    best = 0.0
    for _ in range(chunks):
        done = 0
        t0 = time.perf_counter()
        t_end = t0 + seconds / chunks
        while True:
            done += step()
            t = time.perf_counter()
            if t >= t_end:
                break
        best = max(best, done / (t - t0))
    return best


def run(seconds, only=None, rows=None):
    """Run the registered rows (or ``rows``) whose name contains ``only``, ``seconds`` each."""
    results = []
    for row in rows if rows is not None else ROWS:
        if only and only not in row.name:
            continue
        try:
            out = row.func(seconds)
        except SkipRow as exc:
            results.append(Result(row.name, None, "", group=row.group, skipped=str(exc)))
            continue
        name, value, unit = out[:3]
        note = out[3] if len(out) > 3 else ""
        results.append(Result(name, float(value), unit, note, row.group))
    return results


def _fmt(v):
    if v is None:
        return "-"
    if v >= 100:
        return "{:,.0f}".format(v)
    return "{:.3g}".format(v)


def format_table(results):
    lines = ["| benchmark | value | unit | note |", "|---|---:|---|---|"]
    for r in results:
        if r.skipped is not None:
            lines.append("| %s | - | - | skipped: %s |" % (r.name, r.skipped))
        else:
            lines.append("| %s | %s | %s | %s |" % (r.name, _fmt(r.value), r.unit, r.note))
    return "\n".join(lines)


def header(seconds):
    return "gate_sim bench: Python %s, numpy %s, %s, %s CPUs, %.2f s per row, Ts = %.3f s" % (
        platform.python_version(), np.__version__, platform.machine(), os.cpu_count(), seconds,
        spec.TS_S)


def list_rows():
    """``group name`` per registered row (``--list``)."""
    return ["%-8s %s" % (row.group, row.name) for row in ROWS]


def seconds_and_header(parser, args):
    """Time per row from ``--seconds`` / ``--quick`` (an error through ``parser`` unless > 0);
    prints the table header. Shared by the benchmark entry points."""
    import sys

    seconds = args.seconds if args.seconds is not None else (0.25 if args.quick else 1.5)
    if not seconds > 0:
        parser.error("--seconds must be > 0")
    print(header(seconds))
    print()
    sys.stdout.flush()
    return seconds
