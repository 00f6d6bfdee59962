# An object on conveyor 1, as a cell PLC bridge reports it. The scheduler refuses a bad
# one at once on `arrival_errors` (ArrivalError, naming the field); the limits named
# below are keys of the cell file (config/cells/<cell>.yaml).
std_msgs/Header header             # stamp: when the message was sent
string object_id                   # not blank, at most 256 characters (any unicode)
uint64 sequence                    # increments by one per object; gaps and duplicates are reported
# When the object is at `position` (the cell clock; nanosec < 1e9); the object must reach
# a picking area within scheduling.max_lead_s from now.
builtin_interfaces/Time reference_time
# On the belt, in the conveyor frame at reference_time [m]: x along the belt, y lateral
# (|y| <= conveyor_in.width / 2), z = 0 (the grasp height) within scheduling.pick_tolerance_m.
geometry_msgs/Point position
float64 mass                       # [kg]: 0 for the cell's object, else at most max_object_mass_kg
