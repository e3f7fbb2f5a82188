# Kinematic state of one connected automated vehicle (CAV).
#
# Frame: "map" (REP-103, right-handed): origin at the centre of the intersection,
# x east, y north, z up. Angles are counter-clockwise from +x.

# Vehicle id, unique and stable for the whole episode (e.g. "cav3").
string id

# Position of the centre of the body [m], map frame.
float64 x
float64 y

# Yaw of the body [rad], counter-clockwise from +x, in (-pi, pi].
float64 heading

# Velocity [m/s], map frame.
float64 vx
float64 vy

# Signed speed along the heading [m/s]; >= 0 while driving forward.
float64 speed

# Longitudinal acceleration currently applied [m/s^2].
float64 acceleration

# Body size [m]: length along the heading, width across it.
float64 length
float64 width

# Route the vehicle follows: an id of IntersectionMap.routes (e.g. "s:left").
string route_id

# Lane the vehicle is on now, as "from:to:index" of the simulator's road graph (e.g. "o0:ir0:0").
string lane_id

# Arc length travelled along the route's polyline from its first point [m].
float64 route_s

# True once the vehicle has collided; it then takes no further part in negotiation.
bool crashed
