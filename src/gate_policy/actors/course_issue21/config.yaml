backend: local
train:
  seed: 0
  total_steps: 6000000
  stochastic: true
  num_envs: 32
  action_repeat: 5
  sim: {}
  course: random:5
  observation: gate+next+passed
  actor_lr: 0.001
  critic_lr: 0.001
  polyak_tau: 0.005
  gamma: 0.99
  n_step: 1
  batch_size: 256
  buffer_size: 1000000
  policy_delay: 2
  target_noise: 0.2
  target_noise_clip: 0.5
  ou_sigma: 0.15
  ou_theta: 0.2
  reward_scale: 0.01
  learning_starts: 20000
  updates_per_decision: 0.125
  grad_clip: 0.0
  demo_decisions: 40000
  bc_weight: 1.0
  bc_pretrain_updates: 5000
  bc_anchor_weight: 2.0
  bc_anchor_decisions: 200000
  pd_gains: {}
  demonstrator: racer
  racer_gains: {}
  eval_every_s: 60.0
  eval_every_steps: 0
  eval_episodes: 1000
  eval_screen_episodes: 200
  target_success: 0.95
  solved_lr_scale: 0.1
  solved_update_scale: 0.5
  stop_at_success: 0.0
  checkpoint_every_s: 120.0
  snapshot_minutes:
  - 5.0
  - 20.0
  select_by: time
  report_episodes: 1000
  torch_threads: 2
  critic_layer_norm: false
  update_impl: fused
  update_bf16: false
gate_sim:
  stochastic: true
  ts_s: 0.02
  tau_nominal_s:
  - 0.4
  - 0.4
  - 0.1
  - 0.1
  tau_low_s:
  - 0.35
  - 0.35
  - 0.08
  - 0.08
  tau_high_s:
  - 0.45
  - 0.45
  - 0.13
  - 0.13
  vel_noise_std:
  - 0.02
  - 0.02
  - 0.02
  - 0.02
  vel_noise_clip:
  - 0.05
  - 0.05
  - 0.05
  - 0.05
  pos_noise_std:
  - 0.05
  - 0.05
  - 0.05
  pos_noise_clip:
  - 0.1
  - 0.1
  - 0.1
  pos_noise_period_steps: 25
  noise_scale: 1.0
  tau_scale: 1.0
  latency_steps_min: 0
  latency_steps_max: 0
  bounds_m:
  - - -10.0
    - 2.0
  - - -3.0
    - 3.0
  - - -1.5
    - 2.5
  start_region:
  - - -9.5
    - -3.0
  - - -2.5
    - 2.5
  - - -1.0
    - 2.0
  - - -0.7853981633974483
    - 0.7853981633974483
  max_episode_steps: 2000
  plant: first_order
  plant_zeta:
  - 0.7
  - 0.7
  - 0.7
  - 0.7
  plant_omega_n_rad_s:
  - 4.4
  - 4.4
  - 17.5
  - 17.5
  plant_accel_limit:
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  velocity_estimate_delay_steps: 0
  plant_randomize: false
  plant_first_order_prob: 0.5
  plant_zeta_range:
  - - 0.5
    - 1.0
  - - 0.5
    - 1.0
  - - 0.5
    - 1.0
  - - 0.5
    - 1.0
  plant_omega_n_range_rad_s:
  - - 3.0
    - 6.0
  - - 3.0
    - 6.0
  - - 12.0
    - 24.0
  - - 12.0
    - 24.0
  plant_accel_limit_range:
  - - 0.0
    - 0.0
  - - 0.0
    - 0.0
  - - 0.0
    - 0.0
  - - 0.0
    - 0.0
  gate_offsets: false
  gate_offset_m:
  - 0.15
  - 0.15
  - 0.15
  gate_offset_yaw_rad: 0.2
  gate_reveal_m: 1.5
versions:
  torch: 2.13.0+cpu
  numpy: 2.4.6
  python: 3.11.2
