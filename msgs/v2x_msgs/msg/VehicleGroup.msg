# One group of vehicles that negotiate their pass order together (V2V).

# Group id, unique within one GroupAssignment; 0-based.
uint32 group_id

# Ids of the member vehicles (VehicleState.id), sorted.
string[] vehicle_ids
