# One object's task in a schedule.
string object_id
uint64 sequence
string robot_id                    # empty when UNSCHEDULABLE

uint8 SCHEDULED=0
uint8 STARTED=1
uint8 DONE=2
uint8 UNSCHEDULABLE=3
uint8 status
string reason                      # why UNSCHEDULABLE

builtin_interfaces/Time start
builtin_interfaces/Time finish
builtin_interfaces/Time pick_time  # when the gripper reaches the object
float64 execution_time_s
float64 predicted_energy           # from the cost model C*(T)
float64 realized_energy            # of the optimized trajectory at the chosen time
