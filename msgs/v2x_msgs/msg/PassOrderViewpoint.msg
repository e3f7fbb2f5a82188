# One vehicle's view of the pass order inside its group (intra-group negotiation, V2V).

# stamp: simulation time the viewpoint was formed.
std_msgs/Header header

# The vehicle holding this view (VehicleState.id).
string vehicle_id

# The division and group being negotiated (GroupAssignment.division_id,
# VehicleGroup.group_id).
uint32 division_id
uint32 group_id

# Negotiation round, 1 for the first proposal.
uint32 round

# The vehicle's decision for each conflicting pair of its group; empty when the vehicle
# abstains (its reasoner failed), so that the coordinator need not wait for it.
PairDecision[] decisions
