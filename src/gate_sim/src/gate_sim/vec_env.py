"""Deprecated (issue 18): moved to :mod:`gate_sim.envs.course_vec_env` (docs/layout.md)."""
from ._moved import moved

moved(__name__, "gate_sim.envs.course_vec_env")
