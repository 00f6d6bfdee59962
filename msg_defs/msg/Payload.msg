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
