# An energy-optimal point-to-point planning problem (thesis 3.1 and 3.4).

string robot_id

# At least two; the motion starts at waypoints[0] at t = 0.
Waypoint[] waypoints

uint8 EFFORT=0                  # integral of tau^T tau dt
uint8 ENERGY_LOSS=1             # integral of sum_j max(i_j v_j, 0) dt
uint8 ENERGY_LOSS_SHARED_BUS=2  # integral of max(sum_j i_j v_j, 0) dt (common DC bus)
uint8 TIME=3                    # the duration: fastest motion within every limit (needs a free
                                # or bounded duration)
uint8 objective

uint8 DURATION_GIVEN=0          # the motion takes exactly duration_s
uint8 DURATION_FREE=1           # the duration is optimized
uint8 DURATION_BOUNDED=2        # optimized within [duration_min_s, duration_max_s]
uint8 duration_mode
float64 duration_s
float64 duration_min_s
float64 duration_max_s

Payload payload
PlanOptions options

# Static obstacles in the world frame of the service's robot model (a shipped robot
# stands at its origin: a client whose robot stands elsewhere in a cell sends them
# relative to its base), avoided besides those of the robot's collision model (the robot
# needs one) when collision clearance is on (PlanOptions.collisions).
Obstacle[] obstacles
