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
ConstraintReport constraints
BaselineReport baseline
