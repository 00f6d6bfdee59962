# The result of an energy-optimal planning request.

# Sampled at the requested period: positions, velocities, accelerations and
# effort = the planned joint torques [N m].
trajectory_msgs/JointTrajectory trajectory

uint8 objective                    # TrajectoryProblem objective constant
float64 cost                       # exact objective of the planned trajectory
float64 duration_s
float64[] waypoint_times_s         # passing time of each waypoint
float64 solve_time_s
uint32 iterations                  # objective evaluations
string termination                 # why the solver stopped
string start                       # the initial guess the plan came from
ConstraintReport constraints
BaselineReport baseline

# dC*/dT: how the optimal cost changes with the given duration, by the envelope theorem
# (PlanOptions.compute_duration_slope; NaN otherwise) [cost unit per s].
float64 duration_slope

# The planned B-splines: per sector, its reduced coordinates z (interior_control_points
# + 6 rows, one column per joint, row-major; see docs/FORMULATION.md), sector after
# sector; the clamped knot vector on normalized time [0, 1] that every sector shares; and
# the sector durations. Feed them to PlanOptions.warm_start_* to start a neighbouring
# problem from this plan.
uint32 interior_control_points
float64[] spline_coordinates
float64[] knots
float64[] sector_durations_s
