# course_plants: `course` (random 5-gate courses of the wide generator, 16 inputs, its TD3
# levers and the racer's demonstrations) on a randomised mix of both plants, drawn per episode (docs/plant.md): half
# the episodes the paper's first-order plant, half the second plant (zeta 0.5-1.0, omega_n
# 3-6 rad/s horizontal and 12-24 rad/s vertical / yaw, acceleration limits 2.5-6 m/s^2
# horizontal, 3-8 m/s^2 vertical, 4-12 rad/s^2 yaw, the velocity estimate one period old), and
# 0-2 periods (0-40 ms) of command latency for both: gate_sim.core.plant.NAMED_PLANTS["mix"],
# what `evaluate --plant mix` flies. The trainer's evaluations use the same mix.
inherit: course
sim:
  plant_randomize: true
  plant_first_order_prob: 0.5
  plant_zeta_range: [[0.5, 1.0], [0.5, 1.0], [0.5, 1.0], [0.5, 1.0]]
  plant_omega_n_range_rad_s: [[3.0, 6.0], [3.0, 6.0], [12.0, 24.0], [12.0, 24.0]]
  plant_accel_limit_range: [[2.5, 6.0], [2.5, 6.0], [3.0, 8.0], [4.0, 12.0]]
  velocity_estimate_delay_steps: 1
  latency_steps_min: 0
  latency_steps_max: 2
