"""gate_policy: flies a trained gate policy as a ROS node."""
