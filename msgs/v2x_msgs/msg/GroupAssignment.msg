# A division of the vehicles into groups (motif adjacency + spectral clustering).

# stamp: simulation time of the states the division was computed from; frame_id: "".
std_msgs/Header header

# Step of the VehicleStateArray the division was computed from.
uint32 step

# Increases by one whenever the membership changes; viewpoints, records and pass orders
# name the division they belong to. The first division's id is its step + 1, so that a
# divider that starts late (restarted) gives ids above every earlier one.
uint32 division_id

# Number of groups (= the length of groups).
uint32 k

# Mean silhouette score of the clustering, in [-1, 1]; NaN when undefined (k = 1).
float64 silhouette

# The groups; every active vehicle of the states (not crashed, and before the end of the
# conflict box or of a conflict zone of its own) is in exactly one.
VehicleGroup[] groups
