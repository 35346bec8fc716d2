# One dog's message for one round of approach 2: its Lagrange multipliers (Algorithm 1, the
# distributed dual subgradient), or the problem blocks it relays (dual.step: relay).
# header.stamp is the stamp of the mocap frame the control step answers: a receiver drops
# messages of another control step, so rounds of different steps are never mixed.
std_msgs/Header header

# Sender's body name, e.g. dog_0.
string dog

# Round t of the control step (1-based). mu holds mu_k^t.
uint32 round

# mu_k^t, one multiplier per coupling constraint (row of A^C): sheep-major, zone-minor.
float64[] mu

# Sender's local residual after this round (change of its primal iterate, m/s). Relay: the
# number of its neighbours that have not yet said they hold every block.
float64 residual

# dual.step relay (empty otherwise): the blocks the sender holds for this step, one per dog
# named in block_dogs. A dog's block is its columns of the normalized A^C, sheep-major rows of
# (x, y), then its nominal velocity (x, y): 2 M + 2 numbers, concatenated in block_dogs order.
string[] block_dogs
float64[] blocks

# Algorithm 1: the sender has ended this step (mu is its final value, which stands in for it
# from now on). Relay: the sender holds the block of every dog of its piece of the graph.
bool complete

# Relay: dogs whose block above is of a later frame than header.stamp (a neighbour that went on
# to the next control step before this one ended; the receiver's answer then says it is not exact).
string[] stand_in_dogs

# Relay: this message repeats the sender's state after its round_timeout (it heard nothing new);
# a dog that has stopped answers it. (Algorithm 1 resends its last two rounds as they were.)
bool resent
