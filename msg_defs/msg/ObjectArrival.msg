# An object on conveyor 1, as a cell PLC bridge reports it.
std_msgs/Header header             # stamp: when the message was sent
string object_id
uint64 sequence                    # increments by one per object; gaps and duplicates are reported
builtin_interfaces/Time reference_time   # when the object passes the conveyor's reference point
geometry_msgs/Point position       # on the belt, in the conveyor frame at reference_time [m]
float64 mass                       # [kg]
