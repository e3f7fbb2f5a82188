# The states of every vehicle in the scene at one simulation step.

# stamp: simulation time of the step (the /clock time); frame_id: "map".
std_msgs/Header header

# Simulation step index, from 0 at the start of the episode. Commands that answer these
# states carry the same step (AccelerationCommandArray.step).
uint32 step

# One entry per vehicle still in the scene, in no particular order; ids are unique.
VehicleState[] vehicles
