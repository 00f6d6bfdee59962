"""Analytic gradients of the objective and of every constraint against central differences.

Randomized problems: 2–3 waypoints, every combination of free conditions, given/free/
bounded durations, the three objectives, with and without payload. Tolerance: relative
1e-5 of the gradient's norm (central differences with h = 1e-6 carry O(h²) truncation and
O(ε/h) round-off; 1e-5 is well above both and far below any real error).
"""
import numpy as np
import pytest

from energy_planner.robot import Payload
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import TrajectoryOptimizer
from energy_planner.trajectory.problem import (Duration, SolverOptions, TrajectoryProblem,
                                               Waypoint)

A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
W = np.array([0.7, -1.9, 1.9, -1.6, -1.57, 0.4])
STEP = 1e-6
TOLERANCE = 1e-5


def random_problem(robot, seed):
    rng = np.random.default_rng(seed)
    objective = list(Objective)[seed % 3]
    if rng.random() < 0.5:
        robot = robot.with_payload(Payload(8.0, [0.0, 0.0, 0.05], np.diag([0.02] * 3)))
    via = rng.random() < 0.7
    start = Waypoint(A, velocity=None if rng.random() < 0.3 else 0.0,
                     acceleration=None if rng.random() < 0.3 else 0.0)
    goal = Waypoint(B, velocity=None if rng.random() < 0.3 else 0.0)
    waypoints = [start]
    if via:
        waypoints.append(Waypoint(None if rng.random() < 0.3 else W, velocity=None,
                                  acceleration=None if rng.random() < 0.5 else 0.0,
                                  time=1.7 if rng.random() < 0.3 else None,
                                  position_guess=W))
    waypoints.append(goal)
    duration = [Duration.given(3.5), Duration.free(), Duration.bounded(2.0, 5.0)][seed % 3 if
                                                                                     via else 0]
    # The clearance rows' Jacobian has its own test (test_collision.py); here the rows of
    # the dynamics and the hull.
    options = SolverOptions(interior_control_points=int(rng.integers(2, 6)),
                            quadrature_points=int(rng.integers(8, 20)),
                            check_collisions=False)
    return TrajectoryProblem(robot, tuple(waypoints), objective, duration, options), rng


def perturbed_point(optimizer, rng):
    x = optimizer.layout.initial_guess()
    lower, upper = optimizer.layout.bounds()
    x = x + 0.05 * rng.standard_normal(x.size)
    return np.clip(x, lower + 1e-3, upper - 1e-3)


@pytest.mark.parametrize('seed', range(12))
def test_objective_gradient_matches_central_differences(ur10, seed):
    problem, rng = random_problem(ur10, seed)
    optimizer = TrajectoryOptimizer(problem)
    x = perturbed_point(optimizer, rng)
    analytic = optimizer.evaluate(x).gradient
    numeric = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = STEP
        numeric[i] = (optimizer.evaluate(x + e).cost - optimizer.evaluate(x - e).cost) / (2 * STEP)
    np.testing.assert_allclose(analytic, numeric, atol=TOLERANCE * np.linalg.norm(numeric))


@pytest.mark.parametrize('seed', range(12))
def test_constraint_jacobian_matches_central_differences(ur10, seed):
    problem, rng = random_problem(ur10, seed)
    optimizer = TrajectoryOptimizer(problem)
    x = perturbed_point(optimizer, rng)
    optimizer.set_working_set(x, margin=np.inf)       # every row
    ev = optimizer.evaluate(x)
    assert ev.inequality_jacobian.shape == (ev.inequality.size, x.size)
    numeric = np.zeros_like(ev.inequality_jacobian)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = STEP
        numeric[:, i] = (optimizer.evaluate(x + e).inequality -
                         optimizer.evaluate(x - e).inequality) / (2 * STEP)
    scale = np.maximum(np.abs(numeric).max(axis=1, keepdims=True), 1.0)
    np.testing.assert_allclose(ev.inequality_jacobian / scale, numeric / scale, atol=TOLERANCE)
