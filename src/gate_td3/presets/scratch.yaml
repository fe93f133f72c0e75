# scratch: TD3 alone, no demonstrations, no behaviour cloning, no controller in the loop:
# `default`'s levers (32 drones, 10 Hz decisions, rewards x0.01, Adam 1e-3, 0.25 updates per
# decision, after solving lr x0.1 and half the updates) with 5k random warm-up decisions (not
# 20k), batch 128 (half the cost per update: twice the updates per wall second), 8-step returns
# (the gate's pass reward reaches the start of an approach in fewer updates), a start-region
# curriculum (training starts at 0.2 of the start region's distance from the gate, growing to
# the whole region over the first 20k decisions, or until the run first passes 95 %, whichever
# comes first; evaluations always from the whole region), the post-solve schedule from the first
# full evaluation >= 99 % (not 95 %) and evaluations every 10 s. docs/training.md, "scratch".
inherit: default
demo_decisions: 0
bc_weight: 0.0
learning_starts: 5000
batch_size: 128
n_step: 8
eval_every_s: 10.0
start_curriculum_decisions: 20000
start_curriculum_until_solved: true
solved_schedule_success: 0.99
