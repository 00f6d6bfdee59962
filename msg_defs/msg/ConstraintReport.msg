# Largest ratio |value| / limit over the returned trajectory, checked independently of the
# optimizer on a dense uniform grid (<= 1 means within the limit). Position uses the
# distance to the nearer bound relative to the half range: 1 means on a bound.
float64 max_torque_ratio
float64 max_velocity_ratio
float64 max_acceleration_ratio
float64 max_position_ratio
# Largest deviation of the trajectory from the given waypoint conditions.
float64 max_boundary_error
# Smallest distance between two checked bodies (robot links, obstacles) by the independent
# clearance check [m]; NaN where collisions were not checked.
float64 min_clearance_m
