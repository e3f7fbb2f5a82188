# One route through the intersection: approach lane, the turn inside the conflict box,
# exit lane.

uint8 TURN_RIGHT=0
uint8 TURN_STRAIGHT=1
uint8 TURN_LEFT=2

# Approach and exit indices: 0 south, 1 west, 2 north, 3 east.
uint8 APPROACH_SOUTH=0
uint8 APPROACH_WEST=1
uint8 APPROACH_NORTH=2
uint8 APPROACH_EAST=3

# Route id, unique within the map (e.g. "s:left").
string id

# Approach the route enters from and leaves by (APPROACH_*).
uint8 entry_approach
uint8 exit_approach

# Kind of turn (TURN_*).
uint8 turn

# Centre line of the route in the map frame [m], z = 0, in driving order, spaced at most
# IntersectionMap.sample_spacing apart.
geometry_msgs/Point[] points

# Arc lengths along the polyline [m]: where the stop line is crossed (entry into the
# conflict box) and where the box is left.
float64 stop_line_s
float64 box_exit_s
