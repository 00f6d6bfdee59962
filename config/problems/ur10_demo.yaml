# Motions of the UR10 that `make demo` plans through the trajectory_service node.
# Format: energy_planner/problem_file.py (limits and motors from config/robots/ur10.yaml).
robot: ur10
poses:
  home:     [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
  pick:     [1.2, -1.2, 1.6, -1.95, -1.57, 1.2]
  above:    [1.0, -1.5, 1.5, -1.6, -1.57, 1.0]
  place:    [-0.9, -1.0, 1.2, -1.8, -1.57, -0.9]
problems:
  - id: home-to-pick-effort
    objective: effort
    waypoints: [home, pick]
    duration: 2.5
  - id: home-to-pick-energy-free
    objective: energy_loss
    waypoints: [home, pick]
    duration: free
  - id: pick-above-place-payload
    objective: energy_loss
    waypoints: [pick, above, place]
    payload: {mass: 8.0, com: [0.0, 0.0, 0.05], inertia_diag: [0.02, 0.02, 0.02]}
    duration: 4.0
  - id: pick-place-shared-bus
    objective: energy_loss_shared_bus
    waypoints: [pick, place]
    payload: {mass: 8.0, com: [0.0, 0.0, 0.05], inertia_diag: [0.02, 0.02, 0.02]}
    duration: 3.0
