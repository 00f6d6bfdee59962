# A line of twelve UR10s along one conveyor (issue 19), the scale of Bukata et al.,
# "Energy Optimization of Robotic Cells" (IEEE TII 2017).
# Format: energy_planner/cell.py. World frame: z up, metres, radians.
#
# Layout: the robots of config/cells/pick_and_place.yaml repeated along the conveyors
# every 1.60 m (x = 0, 1.60, … 17.60 m), each with its base 0.70 m beside conveyor 1,
# its picking area the 0.90 m of conveyor 1 in front of it (belt coordinates
# [0.55, 1.45] + 1.60 k) and its place point on conveyor 2 behind it. A UR10 reaches
# 1.3 m, so neighbours share space above the belts: the scheduler checks every pair of
# robots at every sample of their timelines and retimes, reassigns or drops what comes
# closer than the collision margin (scheduling/conflicts.py).
#
# Every robot is the first one moved along the belt (same model, orientation, home;
# picking area and place point shifted with the base), so all of them share the first
# robot's cost models (Cell.model_robot): one build per kind of task (from home, from
# the place pose) and objective, not 12. The scheduler takes the MILP (scheduling/
# milp.py): the dynamic program's state space N_t^12 does not fit.
cell_id: line12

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
  collision: {a: [0.0, 0.0, 0.09], b: [0.0, 0.0, 0.11], radius: 0.09,
              touches: [conveyor_in, conveyor_out]}
max_object_mass_kg: 10.0            # the heaviest ObjectArrival.mass: the UR10's rated payload

approach_height: 0.15               # the waypoints above the pick and place points [m]

robots:
  - name: robot1
    model: ur10
    base: {position: [0.00, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [0.55, 1.45]
    place: [0.00, 1.40, 0.30]
  - name: robot2
    model: ur10
    base: {position: [1.60, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [2.15, 3.05]
    place: [1.60, 1.40, 0.30]
  - name: robot3
    model: ur10
    base: {position: [3.20, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [3.75, 4.65]
    place: [3.20, 1.40, 0.30]
  - name: robot4
    model: ur10
    base: {position: [4.80, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [5.35, 6.25]
    place: [4.80, 1.40, 0.30]
  - name: robot5
    model: ur10
    base: {position: [6.40, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [6.95, 7.85]
    place: [6.40, 1.40, 0.30]
  - name: robot6
    model: ur10
    base: {position: [8.00, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [8.55, 9.45]
    place: [8.00, 1.40, 0.30]
  - name: robot7
    model: ur10
    base: {position: [9.60, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [10.15, 11.05]
    place: [9.60, 1.40, 0.30]
  - name: robot8
    model: ur10
    base: {position: [11.20, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [11.75, 12.65]
    place: [11.20, 1.40, 0.30]
  - name: robot9
    model: ur10
    base: {position: [12.80, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [13.35, 14.25]
    place: [12.80, 1.40, 0.30]
  - name: robot10
    model: ur10
    base: {position: [14.40, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [14.95, 15.85]
    place: [14.40, 1.40, 0.30]
  - name: robot11
    model: ur10
    base: {position: [16.00, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [16.55, 17.45]
    place: [16.00, 1.40, 0.30]
  - name: robot12
    model: ur10
    base: {position: [17.60, 0.70, 0.0], yaw: 0.0}
    home: [-1.57, -1.57, 1.57, -1.57, -1.57, 0.0]
    picking_area: [18.15, 19.05]
    place: [17.60, 1.40, 0.30]

planning:
  interior_control_points: 2
  quadrature_points: 8
  hull_refinement: 1
  time_budget_s: 60.0
  sample_period_s: 0.02

scheduling:
  n_time_points: 600                # N_t of the time grid (the MILP's, as the DP's would be)
  long_time_factor: 3.0             # T4 = factor * T2 of the cost models
  commit_lead_s: 1.0                # tasks starting sooner than this are not re-planned
  pick_tolerance_m: 0.01            # the gripper's capture range [m]
  max_lead_s: 600.0                 # refuse arrivals reaching a picking area later [s]
  share_cost_models: true           # robots placed alike share C*(T) (Cell.model_robot)

# What `make demo CELL=line12` sends: 8 objects 0.20 m apart (2 s at the
# belt's 0.10 m/s), already on conveyor 1 when the cell starts; the MILP chooses which
# of the 12 robots take them. The number bounds the first run, about an hour on a
# 2-core machine: its time is the builds and the optimizations, not the schedule. Each
# scheduler realizes its tasks one after another, and each object costs it three to
# five solves at a trajectory_service (the time-optimal start, for the shared bus the
# energy-loss start, up to three pick iterations, retimes of conflicting neighbours),
# tens of seconds each on such a machine; the 12 objects of line4 take its shared-bus
# scheduler about half an hour. The MILP itself schedules 12 robots x 100 tasks in
# seconds (bench/scheduler_milp.py).
arrivals:
  spacing: 0.20
  first_position: -0.20
  count: 8

obstacles:
  - {name: conveyor_in, box: [21.6, 0.40, 0.10], position: [8.80, 0.0, 0.05]}
  - {name: conveyor_out, box: [21.6, 0.40, 0.10], position: [8.80, 1.40, 0.05]}
  - {name: robot1_base, cylinder: {radius: 0.30, length: 0.25}, position: [0.00, 0.70, 0.125],
     ignored_by: [robot1]}
  - {name: robot2_base, cylinder: {radius: 0.30, length: 0.25}, position: [1.60, 0.70, 0.125],
     ignored_by: [robot2]}
  - {name: robot3_base, cylinder: {radius: 0.30, length: 0.25}, position: [3.20, 0.70, 0.125],
     ignored_by: [robot3]}
  - {name: robot4_base, cylinder: {radius: 0.30, length: 0.25}, position: [4.80, 0.70, 0.125],
     ignored_by: [robot4]}
  - {name: robot5_base, cylinder: {radius: 0.30, length: 0.25}, position: [6.40, 0.70, 0.125],
     ignored_by: [robot5]}
  - {name: robot6_base, cylinder: {radius: 0.30, length: 0.25}, position: [8.00, 0.70, 0.125],
     ignored_by: [robot6]}
  - {name: robot7_base, cylinder: {radius: 0.30, length: 0.25}, position: [9.60, 0.70, 0.125],
     ignored_by: [robot7]}
  - {name: robot8_base, cylinder: {radius: 0.30, length: 0.25}, position: [11.20, 0.70, 0.125],
     ignored_by: [robot8]}
  - {name: robot9_base, cylinder: {radius: 0.30, length: 0.25}, position: [12.80, 0.70, 0.125],
     ignored_by: [robot9]}
  - {name: robot10_base, cylinder: {radius: 0.30, length: 0.25}, position: [14.40, 0.70, 0.125],
     ignored_by: [robot10]}
  - {name: robot11_base, cylinder: {radius: 0.30, length: 0.25}, position: [16.00, 0.70, 0.125],
     ignored_by: [robot11]}
  - {name: robot12_base, cylinder: {radius: 0.30, length: 0.25}, position: [17.60, 0.70, 0.125],
     ignored_by: [robot12]}
