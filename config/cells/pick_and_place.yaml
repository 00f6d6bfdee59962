# The pick-and-place cell of thesis 4.4 (Fig. 4.5): two UR10s between two parallel
# conveyors. Conveyor 1 carries the objects at a constant speed past both robots; each
# robot picks in its own picking area on conveyor 1 and places on conveyor 2, behind it.
# Format: energy_planner/cell_file.py. World frame: z up, metres, radians.
cell_id: pick_and_place

conveyor_in:                        # conveyor 1
  origin: [-1.0, 0.0, 0.30]         # belt coordinate s = 0, at grasp height [m]
  direction: [1.0, 0.0, 0.0]        # of travel, horizontal
  speed: 0.10                       # [m/s]
  width: 0.40                       # [m]: ObjectArrival.position.y is within ±width/2
conveyor_out:                       # conveyor 2 (drawn; each robot's place pose is on it)
  origin: [-1.0, 1.40, 0.30]
  direction: [1.0, 0.0, 0.0]

object:                             # every object; ObjectArrival.mass overrides the mass
  mass: 8.0                         # [kg] (the UR10 carries 10 kg)
  center_of_mass: [0.0, 0.0, 0.10]  # in the tool frame [m]
  inertia_diag: [0.06, 0.06, 0.04]  # about the center of mass [kg m^2]
  # Its capsule in the tool frame (z points down at the grasp): the 0.20 m tall object
  # hangs below the gripper. It keeps the collision margin from every obstacle but the
  # belts it is picked from and placed on, and from the other robot.
  collision: {a: [0.0, 0.0, 0.09], b: [0.0, 0.0, 0.11], radius: 0.09,
              touches: [conveyor_in, conveyor_out]}
max_object_mass_kg: 10.0            # the heaviest ObjectArrival.mass: the UR10's rated payload

approach_height: 0.15               # the waypoints above the pick and place points [m]

robots:
  - name: robot1
    model: ur10                     # config/robots/ur10.yaml
    base: {position: [0.0, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [0.55, 1.45]      # belt coordinates s [m] on conveyor 1
    place: [0.0, 1.40, 0.30]        # tool position on conveyor 2 [m]
  - name: robot2
    model: ur10
    base: {position: [1.60, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [2.15, 3.05]
    place: [1.60, 1.40, 0.30]

# The optimizations of the cell's tasks (four sectors each): a coarser discretization
# than the single-motion default keeps one solve to seconds. Any field of SolverOptions
# (energy_planner/trajectory/problem.py; solver, starts, max_interior_control_points,
# ...); the cell's tasks and cost models are planned with these, whatever defaults the
# trajectory_service nodes were started with.
planning:
  interior_control_points: 2
  quadrature_points: 8
  hull_refinement: 1
  time_budget_s: 60.0
  sample_period_s: 0.02

scheduling:
  n_time_points: 200                # N_t of the dynamic program
  long_time_factor: 3.0             # T4 = factor * T2 of the cost models
  commit_lead_s: 1.0                # tasks starting sooner than this are not re-planned
  pick_tolerance_m: 0.01            # the gripper's capture range [m]
  max_lead_s: 600.0                 # refuse arrivals reaching a picking area later [s]

# The six objects of thesis 4.4, already on conveyor 1 in order when the cell starts:
# what `make demo` sends as ObjectArrival messages (reference_time = the cell start).
arrivals:
  spacing: 0.45                     # [m] between consecutive objects
  first_position: -0.20             # belt coordinate s of the first object [m]
  count: 6

# Static obstacles (energy_planner/geometry.py), world frame: every robot's plans keep
# the collision margin from those it does not ignore. Boxes: full edge lengths; a
# cylinder's axis is vertical unless turned by rpy. Belt tops at 0.10 m: the objects,
# grasped at 0.30 m, are 0.20 m tall. Each robot's base with its swept shoulder is an
# obstacle for the other.
obstacles:
  - {name: conveyor_in, box: [6.0, 0.40, 0.10], position: [1.30, 0.0, 0.05]}
  - {name: conveyor_out, box: [6.0, 0.40, 0.10], position: [1.30, 1.40, 0.05]}
  - {name: robot1_base, cylinder: {radius: 0.30, length: 0.25}, position: [0.0, 0.70, 0.125],
     ignored_by: [robot1]}
  - {name: robot2_base, cylinder: {radius: 0.30, length: 0.25}, position: [1.60, 0.70, 0.125],
     ignored_by: [robot2]}
