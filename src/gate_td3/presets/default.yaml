# default: the tuned recipe: 32 drones, decisions at 10 Hz (action repeat 5, as the flight node),
# rewards x0.01 for learning, larger learning rates and Polyak tau, 0.25 critic updates per
# decision, PD demonstrations (20k decisions) with Q-filtered behaviour cloning, and once solved
# lr x0.1 and half the updates (docs/training.md, "Stability"); the actor is unchanged.
# docs/training.md, "Presets".
total_steps: 1000000
num_envs: 32
action_repeat: 5
actor_lr: 1.0e-3
critic_lr: 1.0e-3
polyak_tau: 5.0e-3
reward_scale: 0.01
learning_starts: 20000
updates_per_decision: 0.25
demo_decisions: 20000
bc_weight: 1.0
solved_lr_scale: 0.1
solved_update_scale: 0.5
