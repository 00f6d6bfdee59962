# A static obstacle in the world (cell) frame (collision clearance): a box, or a
# cylinder whose axis is its local z, placed by its center's pose.
string name

uint8 BOX=0
uint8 CYLINDER=1
uint8 shape

geometry_msgs/Pose pose         # its center in the world frame (unit quaternion)
float64[] dimensions            # BOX: edge lengths x, y, z; CYLINDER: radius, length [m]
