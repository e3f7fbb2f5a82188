# One vehicle's place in a pass order.

# Vehicle id (VehicleState.id) and the group it belongs to (VehicleGroup.group_id).
string vehicle_id
uint32 group_id
