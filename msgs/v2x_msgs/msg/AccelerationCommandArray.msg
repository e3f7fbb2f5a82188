# The action planner's commands for one control step.

# stamp: the stamp of the VehicleStateArray the commands answer.
std_msgs/Header header

# The VehicleStateArray.step these commands answer (the lock-step key).
uint32 step

# At most one command per vehicle; only vehicles present in those states.
AccelerationCommand[] commands
