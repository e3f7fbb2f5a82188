# How far the viewpoints of a group agree on the order of one conflicting pair.

uint8 EXACT=0
uint8 BASIC=1
uint8 INCONSISTENT=2

# The pair, in sorted order (vehicle_a < vehicle_b).
string vehicle_a
string vehicle_b

# EXACT: every viewpoint agrees; BASIC: a majority agrees; INCONSISTENT: no majority.
uint8 consistency

# Share of viewpoints that put vehicle_a first, in [0, 1].
float64 a_first_share

# The vehicle the round settled on to pass first; "" while unresolved.
string decided_first
