# Solver options of a planning request. Zero means "the node's default" (see the node's
# parameters in README).
uint32 interior_control_points   # free B-spline control points per sector and joint
uint32 quadrature_points         # Gauss-Legendre points per sector
float64 sample_period_s          # period of the returned JointTrajectory points [s]
float64 time_budget_s            # wall-clock budget of the solve [s]
bool skip_baseline               # do not compute the Ruckig time-optimal baseline
