# gate_sim overrides for tests/ros/step_test.test: a vx response and a command latency unlike the
# defaults (tau 0.4 s, no latency), so the rostest shows identify finds what the simulator flies.
gate_sim:
  tau_nominal_s: [0.3, 0.4, 0.1, 0.1]
  latency_steps_min: 2
  latency_steps_max: 2
