# Outcome of one finished episode of the gate_sim node.
std_msgs/Header header
string outcome          # success | gate_crash | ground_crash | out_of_bounds | timeout
uint32 steps
float64 episode_return
float64[8] final_state  # gate frame, SI units
