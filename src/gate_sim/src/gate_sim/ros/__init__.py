"""gate_sim.ros: the ROS side: the workspace's ROS interface (topic and parameter names), its
parameter declarations, message conversions, the lockstep and realtime nodes, markers and the PX4
stand-in.

Imports :mod:`gate_sim.core` and :mod:`gate_sim.envs`, never :mod:`gate_sim.tools`
(tests/test_layering.py). Importing the package needs no rospy (gate_policy uses interface and
param_decl on the vehicle).
"""
