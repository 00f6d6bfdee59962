"""Energy-optimal point-to-point trajectories (thesis chapter 3)."""
