# An ObjectArrival the scheduler refused, published on `arrival_errors` as soon as it is
# taken. The arrival is not scheduled; a corrected one may be sent with the same sequence.
std_msgs/Header header             # stamp: when it was refused (the cell clock)
uint64 sequence                    # of the refused arrival
string object_id                   # of the refused arrival
# INVALID_REQUEST: a malformed field (or a sequence number already taken, or too far
# ahead); INFEASIBLE: well formed, but beyond the cell's planning horizon; INTERNAL: the
# scheduler failed to take it (it keeps running).
ErrorCode error_code
string field                       # the offending field, e.g. "position.z"; empty for INTERNAL
string message                     # "<field>: <reason>"
