# A waypoint of a point-to-point motion (thesis 3.1, Figs. 3.1 and 3.2).
#
# Each of position, velocity, acceleration and passing time is either given or free;
# free conditions become decision variables of the optimization. A waypoint is given
# in joint space (joint positions) or in task space (the pose of the robot's tool
# frame in the robot base frame), in which case inverse kinematics yields the joint
# conditions. Velocity and acceleration default to given and zero.

uint8 JOINT_SPACE=0
uint8 TASK_SPACE=1
uint8 space

# JOINT_SPACE: joint positions [rad], one per joint in the robot's joint order.
float64[] positions
# JOINT_SPACE: the position is a decision variable (interior waypoints only); `positions`,
# if given, is only the initial guess.
bool position_free

# TASK_SPACE: pose of the tool frame in the robot base frame (unit quaternion).
geometry_msgs/Pose pose

# The velocity is a decision variable. Otherwise it is given: `velocities` [rad/s]
# (JOINT_SPACE; empty means zero) or `twist` of the tool frame (TASK_SPACE; linear [m/s]
# and angular [rad/s], in the tool frame).
bool velocity_free
float64[] velocities
geometry_msgs/Twist twist

# The acceleration is a decision variable. Otherwise it is given: `accelerations`
# [rad/s^2] (JOINT_SPACE; empty means zero) or `accel` of the tool frame (TASK_SPACE).
bool acceleration_free
float64[] accelerations
geometry_msgs/Accel accel

# Passing time, measured from the start of the motion [s]. The first waypoint passes at 0
# and the last at the motion's duration (TrajectoryProblem.duration_*), so `time_given`
# applies to interior waypoints only.
bool time_given
float64 time_s
