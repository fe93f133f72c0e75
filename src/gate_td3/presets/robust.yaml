# robust: `default` plus domain randomisation, drawn per episode: tau from 0.5x the paper's lower
# (0.35, 0.35, 0.08, 0.08 s) to 2x its upper (0.45, 0.45, 0.13, 0.13 s) stochastic bound, 0-3
# periods (0-60 ms) of command latency, noise x1.5. The trainer's evaluations (and so the
# exported best actor) use the same randomised model. docs/training.md, "Presets".
inherit: default
sim:
  tau_low_s: [0.175, 0.175, 0.04, 0.04]
  tau_high_s: [0.9, 0.9, 0.26, 0.26]
  latency_steps_min: 0
  latency_steps_max: 3
  noise_scale: 1.5
