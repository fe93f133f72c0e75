"""gate_sim.core: the numpy task core: the spec, dynamics, noise, the sim step, frames, reward,
episodes, the SimConfig and the course contract (file, generator, rules, observation and reward).

Imports nothing from :mod:`gate_sim.envs`, :mod:`gate_sim.ros` or :mod:`gate_sim.tools`
(tests/test_layering.py); needs only numpy (and PyYAML for course files) and Python 3.8.
"""
