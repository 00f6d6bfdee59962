# Outcome of a request. Every service response and action result of energy_planner
# carries one, next to `bool success` and a human-readable `string message` that
# names the offending field and the reason.
uint8 SUCCESS=0
# The request is malformed: a field is missing, of the wrong length, NaN/inf, out of range,
# or contradicts another field. The message names the field.
uint8 INVALID_REQUEST=1
# The robot id is not loaded by the node.
uint8 UNKNOWN_ROBOT=2
# The request is well formed but has no solution: an unreachable pose, a duration shorter
# than the limits allow, a window no robot can meet.
uint8 INFEASIBLE=3
# The time budget ran out before a feasible point was found.
uint8 TIMEOUT=4
# The requested cost model has not been built (GetCostModel).
uint8 NOT_BUILT=5
# The caller canceled the action.
uint8 CANCELED=6
# An unexpected failure inside the node; the message says what. The node keeps serving.
uint8 INTERNAL=7
# The solver stopped without meeting its tolerances and without a feasible point.
uint8 NOT_CONVERGED=8
# The node's queue of pending requests is full; retry later.
uint8 BUSY=9

uint8 value
