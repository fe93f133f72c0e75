"""Deprecated (issue 18): split into gate_sim.core.course_rules, course_file, course_obs,
course_source and course_progress (docs/layout.md); ``python -m gate_sim.course`` still runs."""
import sys

from ._moved import moved

moved(__name__, "gate_sim.core.course_rules", "gate_sim.core.course_file",
      "gate_sim.core.course_obs", "gate_sim.core.course_source", "gate_sim.core.course_progress")

if __name__ == "__main__":
    from .core.course_source import main

    sys.exit(main())
