# course_v1: the `course` preset before issue 21, kept so its runs reproduce: random 5-gate
# courses with the 12-input observation (docs/course.md, "Training"), of
# issue 11's generator ranges (random:5:v1: the courses this preset trained on before issue 20
# made the wider ranges random:N's default; the numbers below were measured on them):
# `default`'s TD3 levers; PD demonstrations chained gate by gate (on the first 8 inputs) from a
# demonstrator that keeps full forward speed (v_forward_min 2 m/s, softer lateral gains: it
# clears a passed gate's frame before it turns, 63 % completion instead of the baseline's 4 %);
# 40k demonstration decisions; 0.125 critic updates per decision (updates are the cost, fresh
# transitions nearly free); more steps; evaluations every 60 s.
inherit: default
course: random:5:v1
observation: gate+next
total_steps: 6000000
eval_every_s: 60.0
pd_gains:
  v_forward_min: 2.0
  kp_y: 1.0
  kd_y: 0.1
demo_decisions: 40000
updates_per_decision: 0.125
