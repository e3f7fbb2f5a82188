# Progress of a simulation episode, published by the bridge every step.

uint8 END_NONE=0
uint8 END_ALL_CLEARED=1
uint8 END_TIME_LIMIT=2
uint8 END_ABORTED=3

# stamp: simulation time of the step (seconds since the episode start).
std_msgs/Header header

# Simulation step index (VehicleStateArray.step).
uint32 step

# Seed the episode was generated from.
uint32 seed

# Vehicles that have crashed so far, and vehicles that have crossed the conflict box and
# left the scene, each sorted; both grow monotonically.
string[] crashed_ids
string[] cleared_ids

# True on the last message of the episode; end_reason (END_*) says why.
bool done
uint8 end_reason
