"""gate_sim.envs: the gymnasium envs (GateFlightEnv, GateCourseEnv, the vectorised VecGateCourse /
VecGateFlight) and their renderers; registered as ``gate_sim/GateFlight-v0`` and
``gate_sim/GateCourse-v0`` by :mod:`gate_sim`.

Imports only :mod:`gate_sim.core` (tests/test_layering.py).
"""
