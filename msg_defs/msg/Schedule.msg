# The cell's schedule: every task, and each robot's timeline.
std_msgs/Header header
uint8 objective                    # TrajectoryProblem objective constant
ScheduledTask[] tasks
string[] robot_ids
trajectory_msgs/JointTrajectory[] timelines   # one per robot_ids entry; header.stamp = its start
float64 predicted_energy
float64 realized_energy            # optimized trajectories
float64 idle_energy                # holding still against gravity between tasks
float64 baseline_energy            # every task time-optimal (Ruckig), idle counted
float64 baseline_idle_energy       # the part of baseline_energy spent holding still
float64 min_robot_clearance_m     # closest approach of two robots' timelines (inf: unchecked)
string[] conflicts                 # robot pairs closer than the collision margin, with where and when
uint64[] missing_sequences         # gaps detected in ObjectArrival.sequence
uint64[] duplicate_sequences
