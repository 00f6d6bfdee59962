"""The Gauss–Newton curvature (``trajectory.curvature``) against Jacobians by central
differences of the residuals it is built from: H = Σ Jᵀ W J with J = ∂r/∂x of the torques
(effort), and of the motor currents and powers (energy loss), recomputed here from the
motor model, with the weights (2 T w; σ'(P) 2r T w and σ''(P) T w) frozen at x."""
import numpy as np
import pinocchio as pin
import pytest

from energy_planner.robot import Payload
from energy_planner.trajectory import energy
from energy_planner.trajectory.dynamics import inverse_dynamics
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import TrajectoryOptimizer
from energy_planner.trajectory.problem import Duration, SolverOptions, TrajectoryProblem, Waypoint

A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
W = np.array([0.7, -1.9, 1.9, -1.6, -1.57, 0.4])
STEP = 1e-6
PAYLOAD = Payload(8.0, [0.0, 0.0, 0.05], np.diag([0.02] * 3))


def optimizer_of(ur10, objective):
    """Two sectors, a free-velocity via point and free durations: every kind of column."""
    waypoints = (Waypoint(A), Waypoint(W, velocity=None, acceleration=None), Waypoint(B))
    problem = TrajectoryProblem(ur10.with_payload(PAYLOAD), waypoints, objective,
                                Duration.free(), SolverOptions(check_collisions=False,
                                                               smoothing_w=5.0))
    return TrajectoryOptimizer(problem)


def node_states(optimizer, x):
    """Per sector (T, q̇, q̈, τ) at every evaluation point."""
    out = []
    for s, points in enumerate(optimizer.points):
        z, T, _ = optimizer.layout.sector_state(x, s)
        a0, a1, a2 = points.basis
        q, qd, qdd = a0 @ z, a1 @ z / T, a2 @ z / T ** 2
        out.append((T, qd, qdd, inverse_dynamics(pin.ModelPool(optimizer.robot.model, 1),
                                                 q, qd, qdd)))
    return out


def residuals(optimizer, x, frozen=None):
    """The weighted residuals whose Gauss–Newton matrix ``curvature`` is, and (at
    frozen=None) the weights themselves, evaluated at x."""
    problem, motors = optimizer.problem, optimizer.robot.motors
    weights = optimizer.quadrature.weights
    parts, found = [], []
    for s, (T, qd, qdd, tau) in enumerate(node_states(optimizer, x)):
        points = optimizer.points[s]
        integrand = points.integrand
        if frozen is not None:
            T_weight, slope, bend = frozen[s]
        else:
            T_weight, slope, bend = T, None, None
        w = np.repeat(T_weight * weights, optimizer.robot.dof)
        if problem.objective is Objective.EFFORT:
            parts.append(np.sqrt(2.0 * w) * tau[integrand].ravel())
            found.append((T, None, None))
            continue
        # The integrand's points: the nodes − δ, then the nodes + δ.
        n = len(weights)
        current = energy.motor_current(motors, tau, qdd)[integrand]
        delta = energy.RATE_STEP * T
        rate = (current[n:] - current[:n]) / (2.0 * delta)
        i = 0.5 * (current[:n] + current[n:])
        velocity = 0.5 * (qd[integrand][:n] + qd[integrand][n:])
        power = i * (motors.resistance * i + motors.inductance * rate +
                     motors.back_emf_constant * motors.gear_ratio * velocity)
        p = power.ravel()
        if frozen is None:
            eps = problem.smoothing_w
            root = np.sqrt(p * p + eps * eps)
            slope, bend = 0.5 * (1.0 + p / root), 0.5 * eps * eps / root ** 3
        found.append((T, slope, bend))
        copper = 2.0 * np.tile(motors.resistance, len(weights))
        parts += [np.sqrt(w * slope * copper) * i.ravel(), np.sqrt(w * bend) * p]
    return np.concatenate(parts), found


@pytest.mark.parametrize('objective', [Objective.EFFORT, Objective.ENERGY_LOSS])
def test_the_gauss_newton_matrix_is_that_of_its_residuals_by_central_differences(ur10,
                                                                                  objective):
    optimizer = optimizer_of(ur10, objective)
    rng = np.random.default_rng(7)
    x = optimizer.layout.initial_guess()
    x += 0.05 * rng.standard_normal(x.size) * (x > 0.05)     # durations stay positive
    _, frozen = residuals(optimizer, x)
    jac = np.empty((len(residuals(optimizer, x, frozen)[0]), x.size))
    for k in range(x.size):
        e = np.zeros(x.size)
        e[k] = STEP * max(1.0, abs(x[k]))
        jac[:, k] = (residuals(optimizer, x + e, frozen)[0] -
                     residuals(optimizer, x - e, frozen)[0]) / (2.0 * e[k])
    expected = jac.T @ jac
    analytic = optimizer.curvature(x)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(analytic, expected, atol=1e-5 * scale)
    assert np.linalg.eigvalsh(analytic).min() >= -1e-9 * scale
