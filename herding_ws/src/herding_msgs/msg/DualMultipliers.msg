# One dog's Lagrange multipliers for one round of Algorithm 1 (distributed dual subgradient).
# header.stamp is the stamp of the mocap frame the control step answers: a receiver drops
# messages of another control step, so rounds of different steps are never mixed.
std_msgs/Header header

# Sender's body name, e.g. dog_0.
string dog

# Round t of the control step (1-based). mu holds mu_k^t.
uint32 round

# mu_k^t, one multiplier per coupling constraint (row of A^C): sheep-major, zone-minor.
float64[] mu

# Sender's local residual after this round (change of its primal iterate, m/s).
float64 residual
