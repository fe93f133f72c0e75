"""Deprecated (issue 18): moved to :mod:`gate_td3.torch_policy` (docs/layout.md)."""
from gate_sim._moved import moved

moved(__name__, "gate_td3.torch_policy")
