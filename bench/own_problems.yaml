# Problems of our own beside the reference benchmark (bench/optimality.py): the reference
# robot, limits and motors (config/problems/reference.yaml), other poses, durations,
# payloads, and two via points. They have no best known optimum of an external method.
robot: ur10
limits:
  position_min: [-3.14159, -3.14159, -3.14159, -3.14159, -3.14159, -3.14159]
  position_max: [ 3.14159,  3.14159,  3.14159,  3.14159,  3.14159,  3.14159]
  velocity:     [2.16, 2.16, 3.15, 3.2, 3.2, 3.2]          # rad/s, symmetric
  acceleration: [6.0, 6.0, 8.0, 12.0, 12.0, 12.0]          # rad/s^2, symmetric
  jerk:         [40.0, 40.0, 50.0, 80.0, 80.0, 80.0]       # rad/s^3, time-optimal baseline only
  torque:       [330.0, 330.0, 150.0, 54.0, 54.0, 54.0]    # N m, symmetric

# Motor and gear parameters of each joint (energy-loss model).
motors:
  gear_ratio:        [101, 101, 101, 101, 101, 101]                       # G
  torque_constant:   [0.125, 0.125, 0.10, 0.07, 0.07, 0.07]               # km [N m / A]
  back_emf_constant: [0.125, 0.125, 0.10, 0.07, 0.07, 0.07]               # kg [V s / rad]
  resistance:        [0.25, 0.25, 0.40, 0.90, 0.90, 0.90]                 # r  [ohm]
  inductance:        [0.0005, 0.0005, 0.0006, 0.0008, 0.0008, 0.0008]     # l  [H]
  rotor_inertia:     [1.3e-4, 1.3e-4, 7.0e-5, 2.5e-5, 2.5e-5, 2.5e-5]     # Jm [kg m^2]

poses:
  A: [0.0, -1.8, 1.6, -1.4, -1.57, 0.0]
  B: [1.4, -1.1, 0.9, -1.3, -1.57, 0.8]
  W: [0.7, -1.9, 1.9, -1.6, -1.57, 0.4]
  C: [-0.8, -1.2, 1.2, -1.6, -1.57, 0.3]
  D: [0.5, -2.2, 2.2, -1.5, -1.2, -0.6]

problems:
  - id: O1-effort-fixed-AC
    objective: effort
    waypoints: [A, C]
    duration: 1.6
  - id: O2-loss-free-CD-payload
    objective: energy_loss
    waypoints: [C, D]
    payload: {mass: 5.0, com: [0.0, 0.0, 0.08], inertia_diag: [0.01, 0.01, 0.01]}
    duration: free
  - id: O3-loss-fixed-BA-slow
    objective: energy_loss
    waypoints: [B, A]
    duration: 3.0
  - id: O4-effort-two-via
    objective: effort
    waypoints: [A, W, D, B]       # at W and D: passing time, velocity and acceleration free
    duration: 5.0
  - id: O5-loss-two-via-payload-free
    objective: energy_loss
    waypoints: [D, W, A, C]
    payload: {mass: 3.0, com: [0.0, 0.0, 0.05], inertia_diag: [0.01, 0.01, 0.01]}
    duration: free
