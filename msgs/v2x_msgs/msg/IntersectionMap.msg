# Static description of the intersection, published once per episode (transient local).

# stamp: when the map was built (simulation time); frame_id: "map".
std_msgs/Header header

# Lane width [m].
float64 lane_width

# The conflict box is |x| <= box_half_size and |y| <= box_half_size [m]; its sides are
# the stop lines.
float64 box_half_size

# Speed limit on every lane [m/s].
float64 speed_limit

# Largest distance between consecutive route points [m].
float64 sample_spacing

# Every route a vehicle can follow.
Route[] routes
