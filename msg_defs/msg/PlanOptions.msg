# Solver options of a planning request. Zero means "the node's default" (see the node's
# parameters in docs/NODES.md).
uint32 interior_control_points   # free B-spline control points per sector and joint
uint32 quadrature_points         # Gauss-Legendre points per sector
uint32 hull_refinement           # refinement of the convex-hull limits (SolverOptions)
uint32 max_interior_control_points  # refine the splines up to this k while the cost falls
                                    # (equal to interior_control_points: no refinement)
float64 refinement_tolerance     # relative cost improvement per refinement that goes on
float64 sample_period_s          # period of the returned JointTrajectory points [s]
float64 time_budget_s            # wall-clock budget of the solve [s]
uint32 starts                    # initial guesses tried per plan
string solver                    # "sqp" (energy_planner's) or "slsqp" (NLopt's); "": the node's
string knot_placement            # "chebyshev-lobatto" or "uniform"; "": the node's
float64 smoothing_w              # epsilon of the energy-loss integrands' smooth max [W]; 0: the objective's
bool skip_baseline               # do not compute the Ruckig time-optimal baseline
bool compute_duration_slope      # fill TrajectoryPlan.duration_slope (given durations)

# Warm start from an earlier plan through the same waypoints: its TrajectoryPlan fields
# interior_control_points, spline_coordinates and sector_durations_s. The plan is
# time-scaled to this problem's duration and tried before the default initial guess.
# Empty: no warm start.
uint32 warm_start_interior_control_points
float64[] warm_start_spline_coordinates
float64[] warm_start_sector_durations_s

# Collision clearance: every checked pair of the robot's collision model and the
# problem's obstacles at least collision_margin_m apart. DEFAULT: the node's parameter
# check_collisions (on; without effect for a robot without a collision model).
uint8 COLLISIONS_DEFAULT=0
uint8 COLLISIONS_ON=1
uint8 COLLISIONS_OFF=2
uint8 collisions
float64 collision_margin_m      # [m]; 0: the default (0.02)
