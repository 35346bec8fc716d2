# What one dog controller did for one control step.
# header.stamp is the stamp of the mocap frame the step answers.
std_msgs/Header header

# Body name of the dog, e.g. dog_0.
string dog

# centralized | one_to_one | dual_subgradient
string controller

# Sheep whose constraints this dog holds (one_to_one); empty for the coupled controllers.
string[] assigned_sheep

# Barrier values h (eq. 3), one per (sheep, zone) pair; labels name them as "sheep_0/zone_0".
string[] h_labels
float64[] h

# Solver outcome.
uint8 STATUS_SOLVED = 0
uint8 STATUS_MAX_ITER = 1
uint8 STATUS_INFEASIBLE = 2
uint8 STATUS_FAILED = 3
uint8 qp_status
string qp_status_text

# Wall time from the frame's arrival to the command, seconds; iterations (solver iterations,
# or rounds of approach 2: Algorithm 1's rounds, the relay's messages); the stopping residual
# of Algorithm 1 (-1 when not defined; the relay: blocks of its piece that never arrived).
float64 solve_time
uint32 iterations
float64 residual

# Approach 2: round timeouts in this control step, one per neighbour waited for (the rounds
# were sent again; a neighbour silent for ten in a row stood in with its last value).
uint32 missed_rounds

# The world-frame velocity this dog commands, m/s, and whether it was speed-limited.
float64 commanded_speed
bool saturated

# faithful | robust (scenario key mode). In robust mode, the largest slack this dog's solve put
# on a barrier row (normalized row, m/s): 0 when every row it solves holds within the speed limit.
string mode
float64 slack

# Faults. Bodies whose pose was missing from this frame (stale or dropped): their positions
# were predicted (sheep: eq. 1 from the last pose; dogs: held), or, past the stale timeout, the
# dog stopped (stopped_stale). The dogs this dog counts as alive (status heard within the
# liveness timeout), and what it did about a fault in this step (empty in most steps).
string[] stale_bodies
bool stopped_stale
string[] alive_dogs
string[] events

# Whether the command as sent (after the speed limit) still satisfies the barrier rows this dog
# solves: BARRIER_MET, BARRIER_VIOLATED, or BARRIER_UNKNOWN (Algorithm 1: a row needs every
# dog's velocity, which one dog does not have).
int8 BARRIER_UNKNOWN = -1
int8 BARRIER_VIOLATED = 0
int8 BARRIER_MET = 1
int8 barrier_met

# Approach 2: the communication graph this step ran on (dual.graph among the live dogs, cut to
# dual.comm_radius on this frame): the dogs this one exchanged messages with, and the connected
# pieces of the graph (1: connected; more: each piece shared b in proportion to its dogs, and
# the coupling between pieces was lost). graph_pieces is 0 for the other controllers.
string[] neighbours
uint32 graph_pieces

# nominal.external: the dogs whose nominal in this step's QP came from outside
# (/<dog>/nominal_velocity, stamped within nominal.timeout of the frame); the others' was their
# own (the guard's). This dog's, or every live dog's where the QP is joint (centralized); empty
# without nominal.external.
string[] external_nominals
# nominal.external: the dogs whose nominal this step's QP was to take from outside and had none
# stamped within nominal.timeout of the frame, so took their own (the guard's) in its place: the
# steps a planner above the barrier was not in charge of. Empty without nominal.external.
string[] own_nominals

# estimation.herd: online: the herd's eq. (1) as this dog has learnt it from the frames, after
# this frame: herd_names (k_S, R_S, k_G, x_G, y_G, k_D), each one's estimate and its standard
# deviation (NaN where the estimate gives none). Every dog computes the same estimate from the
# same frames. Empty with estimation.herd: fixed (the scenario's gains).
string[] herd_names
float64[] herd_estimate
float64[] herd_std
