"""The curvature of the objective that is known without second derivatives of the
dynamics: a Gauss–Newton matrix H ⪰ 0 with H ≈ ∇²J (the SQP's ``Nlp.curvature``, and
SLSQP's preconditioner).

    effort        J_s = T Σ_k w_k τ_kᵀ τ_k
                  H_s = 2 T Σ_k w_k J_kᵀ J_k,                     J_k = ∂τ(s_k)/∂x

exactly the Hessian but for the terms τ ∂²τ, small where τ is.

    energy loss   J_s = T Σ_k w_k Σ_j σ(P_kj),   P = i (r i + l di/dt + kg G q̇)
                  H_s = T Σ_k w_k Σ_j [σ'(P_kj) 2 r_j ∇i_kj ∇i_kjᵀ + σ''(P_kj) ∇P_kj ∇P_kjᵀ]

(σ the smoothed max(·, 0) of ``energy``): the copper loss r i² where the motor draws
power, weighted by σ' (a regenerating joint, P < 0, costs nothing and has no
curvature), and the curvature of σ across the switch between drawing and regenerating,
with ∇P ≈ (2 r i + l di/dt + kg G q̇) ∇i + kg G i ∇q̇. What is left out — the terms with
∇²i and the bilinear back-EMF term i q̇, whose integral over a motion is mostly the work
done, fixed by the boundary conditions — the SQP learns by quasi-Newton updates. On a
shared DC bus, σ applies to Σ_j P_j and so does its curvature.
"""
from __future__ import annotations

import numpy as np

from energy_planner.trajectory import energy
from energy_planner.trajectory.objective import Objective


def state_jacobians(basis, z, T, jac_y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """∂q, ∂q̇, ∂q̈ at the points of ``basis`` = (A₀, A₁, A₂) with respect to x, each
    (N, dof, len(x)), through jac_y = ∂y_s/∂x (y_s = (vec z_s, T_s); the identity gives
    them with respect to y_s):

        q̃^(r) = A_r z / T^r:   ∂/∂z[m, j] = A_r[k, m] / T^r (joint j),   ∂/∂T = −r q̃^(r) / T.
    """
    m, dof = z.shape
    by_z = jac_y[:-1].reshape(m, dof * jac_y.shape[1])
    out = []
    for r, a in enumerate(basis):
        d = (a @ by_z).reshape(len(a), dof, -1) / T ** r
        if r:
            d -= (r / T ** (r + 1)) * (a @ z)[:, :, None] * jac_y[-1]
        out.append(d)
    return tuple(out)


def torque_jacobian(dyn, states) -> np.ndarray:
    """∂τ/∂x at N points, shape (N, dof, len(x)), from the dynamics derivatives ``dyn``
    and ``states`` = ``state_jacobians`` at the same points:

        ∂τ/∂x = ∂τ/∂q ∂q/∂x + ∂τ/∂q̇ ∂q̇/∂x + M ∂q̈/∂x.
    """
    d_q, d_qd, d_qdd = states
    return dyn.dtau_dq @ d_q + dyn.dtau_dqd @ d_qd + dyn.mass @ d_qdd


def gauss_newton(problem, points, quadrature, layout, x, smoothing_w: float,
                 dynamics, switching: bool = True) -> np.ndarray:
    """H of the module docstring at x, shape (len(x), len(x)).

    ``points``: per sector the optimizer's evaluation points (``optimizer._SectorPoints``:
    the integrand's first, for energy loss the nodes ∓ δ of the current rate);
    ``dynamics``: per sector τ and its derivatives at those points, at x;
    ``smoothing_w``: the ε of σ; ``switching``: False leaves out what σ adds (σ' = 1,
    σ'' = 0: the copper loss 2 Σ T w J_iᵀ diag(r) J_i alone)."""
    robot = problem.robot
    dof = robot.dof
    weights = quadrature.weights
    n = len(weights)
    hessian = np.zeros((layout.size, layout.size))
    for s, sector in enumerate(points):
        z, T, jac_y = layout.sector_state(x, s)
        # The sector's curvature lies on the variables its y_s depends on.
        reached = np.flatnonzero(np.any(jac_y != 0.0, axis=0))
        jac_y = jac_y[:, reached]
        block = np.ix_(reached, reached)
        rows = sector.integrand
        basis = tuple(a[rows] for a in sector.basis)
        qd, qdd = basis[1] @ z / T, basis[2] @ z / T ** 2
        dyn = dynamics[s].at(rows)
        n_points = len(qd)
        states = state_jacobians(basis, z, T, jac_y)
        d_tau = torque_jacobian(dyn, states).reshape(n_points * dof, -1)
        node_weight = T * weights
        if problem.objective is Objective.EFFORT:
            row_weight = 2.0 * np.repeat(node_weight, dof)
            hessian[block] += (d_tau * row_weight[:, None]).T @ d_tau
            continue
        motors = robot.motors
        g, km = motors.gear_ratio, motors.torque_constant
        joint = np.tile(np.arange(dof), n_points)
        # ∂i/∂x at the points t − δ (rows 0 … n·dof) and t + δ, rows (point, joint).
        d_sides = (d_tau / (g * km)[joint][:, None] +
                   (motors.rotor_inertia * g / km)[joint][:, None] *
                   states[2].reshape(n_points * dof, -1))
        sides = energy.motor_current(motors, dyn.tau, qdd)
        minus, plus = slice(0, n * dof), slice(n * dof, 2 * n * dof)
        delta = energy.RATE_STEP * T
        i = 0.5 * (sides[:n] + sides[n:])
        rate = (sides[n:] - sides[:n]) / (2.0 * delta)
        emf = motors.back_emf_constant * g * 0.5 * (qd[:n] + qd[n:])
        d_current = 0.5 * (d_sides[minus] + d_sides[plus])
        # ι = (i₊ − i₋)/(2δ) with δ = δ̃ T: ∂ι/∂x has the explicit −ι/T at T.
        d_rate = (d_sides[plus] - d_sides[minus]) / (2.0 * delta)
        d_rate -= np.outer(rate.ravel() / T, jac_y[-1])
        velocity = states[1].reshape(n_points * dof, -1)
        d_velocity = 0.5 * (velocity[minus] + velocity[plus])
        power = i * (motors.resistance * i + motors.inductance * rate + emf)
        d_power = ((2.0 * motors.resistance * i + motors.inductance * rate + emf
                    ).ravel()[:, None] * d_current +
                   (motors.inductance * i).ravel()[:, None] * d_rate +
                   (motors.back_emf_constant * g * i).ravel()[:, None] * d_velocity)
        copper = 2.0 * np.tile(motors.resistance, n)
        if not switching:
            slope = np.ones(n * dof)
        elif problem.objective is Objective.ENERGY_LOSS_SHARED_BUS:
            slope, bend = _smooth_derivatives(power.sum(axis=1), smoothing_w)
            slope = np.repeat(slope, dof)
            total = d_power.reshape(n, dof, -1).sum(axis=1)
            hessian[block] += (total * (node_weight * bend)[:, None]).T @ total
        else:
            slope, bend = _smooth_derivatives(power.ravel(), smoothing_w)
            w = np.repeat(node_weight, dof)
            hessian[block] += (d_power * (w * bend)[:, None]).T @ d_power
        hessian[block] += (d_current * (np.repeat(node_weight, dof) * slope * copper)[:, None]
                           ).T @ d_current
    return hessian


def _smooth_derivatives(p: np.ndarray, epsilon: float) -> tuple[np.ndarray, np.ndarray]:
    """σ'(p) and σ''(p) of σ(p) = (p + √(p² + ε²)) / 2."""
    root = np.sqrt(p * p + epsilon * epsilon)
    return 0.5 * (1.0 + p / root), 0.5 * epsilon * epsilon / root ** 3
