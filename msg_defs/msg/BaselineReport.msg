# The time-optimal reference (Ruckig, jerk-limited) through the same waypoints.
bool available
string message                    # e.g. that it stops at every interior waypoint
float64 time_optimal_duration_s
float64 time_optimal_cost         # the request's objective, exact formulas
float64 equal_duration_cost       # Ruckig stretched to the planned duration
float64 max_torque_ratio          # of the time-optimal motion
