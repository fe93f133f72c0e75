# paper: the paper's recipe (section "Training Results"): TrainConfig's defaults are the paper's
# hyperparameters (one drone, 50 Hz decisions, Adam 1e-5 / 2e-5, tau 1e-3, 10k random warm-up
# decisions, 2.5M steps), so this preset only sets how the learning curve is drawn and which
# actor is exported: an evaluation of 200 episodes every 25k simulator steps, ranked by
# (success, mean return) as in the paper. docs/training.md, "Presets".
eval_every_steps: 25000
eval_episodes: 200
eval_screen_episodes: 0
select_by: return
