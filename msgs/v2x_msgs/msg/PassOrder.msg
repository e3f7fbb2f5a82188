# An order in which vehicles pass the intersection's conflict points.

# SOURCE_INDIVIDUAL: one vehicle's own decision (IVD); SOURCE_INTRA_GROUP: the consensus
# of one group (IGN); SOURCE_INTER_GROUP: the roadside unit's global order (I&IGN);
# SOURCE_FALLBACK: the deterministic fallback after failed negotiation.
uint8 SOURCE_INDIVIDUAL=0
uint8 SOURCE_INTRA_GROUP=1
uint8 SOURCE_INTER_GROUP=2
uint8 SOURCE_FALLBACK=3

# stamp: simulation time the order was settled.
std_msgs/Header header

# The division the order belongs to (GroupAssignment.division_id).
uint32 division_id

# Who produced the order (SOURCE_*).
uint8 source

# The vehicles, first to pass first. An intra-group order lists one group's members;
# an individual order is the deciding vehicle's view (decided_by).
PassOrderEntry[] entries

# Vehicle that made the order: the deciding vehicle (SOURCE_INDIVIDUAL), the group's
# coordinator (SOURCE_INTRA_GROUP, and SOURCE_FALLBACK below the RSU); "" for the RSU.
string decided_by
