"""gate_sim.tools: offline tools: system identification (sysid) and its rosbag front end (identify).

A leaf: may import :mod:`gate_sim.core`, :mod:`gate_sim.envs` and :mod:`gate_sim.ros`; nothing in
gate_sim imports it (tests/test_layering.py).
"""
