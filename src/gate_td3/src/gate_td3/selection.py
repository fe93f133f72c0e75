"""Which evaluation's actor the trainer exports (``TrainConfig.select_by``; docs/training.md).

``time`` (default): among evaluations whose success is within :data:`SUCCESS_TOLERANCE_PCT` of
the best success so far, the one with the shortest mean time to the gate. ``return``: the highest
(success, mean return), the paper's ranking; Algorithm 1 pays its proximity term on every
approaching step, so a higher return can mean a slower actor. Selection sees only the trainer's
evaluation seeds; the run's reported figure uses fresh ones (:data:`REPORT_SEED_OFFSET`).
"""
from __future__ import annotations

import math
from typing import Dict, Optional

#: ``select_by`` values.
SELECT_MODES = ("time", "return")
#: Success (percentage points) below the best that still counts as "at the top" for ``time``.
SUCCESS_TOLERANCE_PCT = 0.5
#: Seed offsets (added to ``TrainConfig.seed``) of the trainer's evaluations (model selection)
#: and of the final report of the exported actor. Episode i of an evaluation uses offset + i, so
#: the two sets stay disjoint for up to 1e6 episodes each.
SELECTION_SEED_OFFSET = 1_000_003
REPORT_SEED_OFFSET = 2_000_003


def _num(row, key, default):
    v = row.get(key, default)
    try:
        v = float(v)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


class Selector:
    """Decides, one evaluation row at a time, whether the row's actor replaces the exported one.

    :param mode: ``"time"`` or ``"return"`` (see the module docstring).
    """

    def __init__(self, mode: str = "time"):
        if mode not in SELECT_MODES:
            raise ValueError("select_by must be one of %s, got %r"
                             % (", ".join(SELECT_MODES), mode))
        self.mode = mode
        self.best: Optional[Dict] = None  #: the row of the exported actor
        self.top_success = -math.inf  #: best success so far, %

    def offer(self, row: Dict) -> bool:
        """Record ``row`` (keys ``eval_success_pct``, ``eval_return_mean``,
        ``eval_time_to_gate_mean_s``); True if its actor should become the exported one."""
        success = _num(row, "eval_success_pct", -1.0)
        self.top_success = max(self.top_success, success)
        if self.best is None:
            self.best = row
            return True
        best_success = _num(self.best, "eval_success_pct", -1.0)
        if self.mode == "return":
            key = (success, _num(row, "eval_return_mean", -math.inf))
            better = key > (best_success, _num(self.best, "eval_return_mean", -math.inf))
        else:
            floor = self.top_success - SUCCESS_TOLERANCE_PCT
            if success < floor:
                better = False
            elif best_success < floor:  # the exported actor fell out of the top group
                better = True
            else:
                t = _num(row, "eval_time_to_gate_mean_s", math.inf)
                better = t < _num(self.best, "eval_time_to_gate_mean_s", math.inf)
        if better:
            self.best = row
        return better

    def replay(self, rows):
        """Rebuild the state from earlier rows (a resumed run); returns the best row or None.
        A row whose actor failed its export check (``export_failed``) counts for the top success
        but is never the exported one."""
        for r in rows:
            before = self.best
            if self.offer(r) and r.get("export_failed"):
                self.best = before
        return self.best
