# course: random 5-gate courses of the wide generator with the 16-input observation (issue 21;
# docs/course.md, "Training"): `default`'s TD3 levers; the racer's demonstrations (it flies onto
# each gate's axis, slows before sharp turns and clears the gate just passed: 69.6 % of wide random
# courses where the chained PD finishes 5.6 %, docs/course.md's table), cloned into the actor once they are in (5000
# supervised steps, then 5000 critic-only updates), and an unfiltered behaviour cloning term that
# keeps the actor near the racer while the critic learns, fading out over 200k decisions; 0.125
# critic updates per decision (updates are the cost, fresh transitions nearly free); evaluations
# every 60 s; the exported actor kept as it stood at 5 and 20 minutes (at_5min/, at_20min/).
# The recipe before issue 21 (12 inputs, v1 courses, PD demonstrations) is `course_v1`.
inherit: default
course: random:5
observation: gate+next+passed
total_steps: 6000000
eval_every_s: 60.0
demonstrator: racer
demo_decisions: 40000
bc_pretrain_updates: 5000
bc_anchor_weight: 2.0
bc_anchor_decisions: 200000
updates_per_decision: 0.125
snapshot_minutes: [5, 20]
