# A rigid payload carried by the robot's tool frame. mass == 0 means no payload.
float64 mass                           # [kg]
geometry_msgs/Vector3 center_of_mass   # in the tool frame [m]
# Rotational inertia about the center of mass, tool-frame axes [kg m^2].
float64 ixx
float64 ixy
float64 ixz
float64 iyy
float64 iyz
float64 izz
# Its shape, for collision clearance: a capsule in the tool frame, the points
# within radius of the segment [a, b]; radius == 0 means none. It keeps the collision
# margin from every obstacle of the problem but those named in touches (which it touches
# by design: the belt it is picked from, the one it is placed on).
float64 radius                         # [m]
geometry_msgs/Point a                  # in the tool frame [m]
geometry_msgs/Point b
string[] touches
