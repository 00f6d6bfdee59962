# The optimal energy of a robot-task pair as a function of its execution time T
# (thesis 4.3.3, eq. 4.3.10), fitted from four optimizations and samples between them.
#   EFFORT form:       C*(T) = G1/T^3 + G2/T + G3 T + r(T)
#   ENERGY_LOSS form:  C*(T) = G1/T^3 + G2/T^2 + G3/T + G4 + G5 T + r(T)
# r: the residuals C*(Ti) - form(Ti) at the samples, interpolated by the monotone piecewise
# cubic of Fritsch and Carlson, constant beyond the first and last sample
# (energy_planner.scheduling.cost_model.CostModel).

string robot_id
string task_id
string key                         # cache key (robot model, task, objective, solver settings)
uint8 objective                    # TrajectoryProblem objective constant

uint8 EFFORT_FORM=0
uint8 ENERGY_LOSS_FORM=1
uint8 form
float64[] coefficients

float64 t_min_s                    # T1: the minimum feasible execution time
float64 t_opt_s                    # argmin C*(T) over the samples (T2, or a cheaper one between)
float64 t_max_s                    # T4: the end of the fitted range
float64[] sample_times_s           # T1..T4, then the samples between them
float64[] sample_costs             # C*(Ti) from the optimizer
float64[] sample_slopes            # dC*/dT(Ti) by the envelope theorem
float64 max_relative_error         # of the form alone (without r) at the samples
builtin_interfaces/Time built_at
