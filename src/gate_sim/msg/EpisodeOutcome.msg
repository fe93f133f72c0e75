# Outcome of one finished episode of the gate_sim node.
std_msgs/Header header
string outcome          # success | gate_crash | ground_crash | out_of_bounds | timeout; on a course finished (after the last gate) instead of success
uint32 steps
float64 episode_return  # the episode's reward sum (NaN on a course in realtime mode)
float64[8] final_state  # the single gate's frame, SI units; on a course the world frame
string course           # the course's name ("" for the single gate)
int32 target_gate       # index of the target gate at the end (== gates on finished; 0 for the single gate)
int32 gates_passed      # gates passed in order (0 or 1 for the single gate: 1 on success)
