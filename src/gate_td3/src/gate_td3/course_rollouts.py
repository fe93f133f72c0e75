"""The race-course names of :mod:`gate_td3.rollouts` (the one rollout loop and summary)."""
from __future__ import annotations

from gate_sim.core import spec

from .rollouts import COURSE, lap_time_vs, run_controller, summarize  # noqa: F401


def summarize_course(res, ts_s=spec.TS_S):
    """:func:`gate_td3.rollouts.summarize` with the course row (:data:`COURSE`)."""
    return summarize(res, ts_s, COURSE)
