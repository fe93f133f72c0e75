"""Deprecated (issue 18): moved to :mod:`gate_sim.ros.markers` (docs/layout.md)."""
from ._moved import moved

moved(__name__, "gate_sim.ros.markers")
