"""Deprecated (issue 18): moved to :mod:`gate_sim.core.dynamics` (docs/layout.md)."""
from ._moved import moved

moved(__name__, "gate_sim.core.dynamics")
