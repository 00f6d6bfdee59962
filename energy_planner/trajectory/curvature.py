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


def state_jacobian(basis, z, T, jac_y) -> np.ndarray:
    """∂(q, q̇, q̈)/∂x at the points of ``basis`` = (A₀, A₁, A₂), stacked per point: shape
    (N, 3·dof, len(jac_y[0])), row r·dof + j = ∂q_j^(r)/∂x (the state that
    ``DynamicsDerivatives.stacked`` differentiates), through jac_y = ∂y_s/∂x
    (y_s = (vec z_s, T_s); the identity gives them with respect to y_s):

        q^(r) = A_r z / T^r:   ∂/∂z[m, j] = A_r[k, m] / T^r (joint j),   ∂/∂T = −r q^(r) / T.
    """
    m, dof = z.shape
    n_points = len(basis[0])
    by_z = jac_y[:-1].reshape(m, dof * jac_y.shape[1])
    scaled = np.concatenate([basis[0], basis[1] / T, basis[2] / T ** 2])
    out = (scaled @ by_z).reshape(3, n_points, dof, -1)
    state = (scaled @ z).reshape(3, n_points, dof)
    out[1] -= (state[1] / T)[:, :, None] * jac_y[-1]
    out[2] -= (2.0 * state[2] / T)[:, :, None] * jac_y[-1]
    return out.transpose(1, 0, 2, 3).reshape(n_points, 3 * dof, -1)


def torque_jacobian(dyn, states) -> np.ndarray:
    """∂τ/∂x at N points, shape (N, dof, len(x)), from the dynamics derivatives ``dyn``
    and ``states`` = ``state_jacobian`` at the same points:

        ∂τ/∂x = ∂τ/∂q ∂q/∂x + ∂τ/∂q̇ ∂q̇/∂x + M ∂q̈/∂x   (one batched product).
    """
    return dyn.stacked @ states


def gauss_newton(problem, points, quadrature, layout, x, smoothing_w: float,
                 dynamics, switching: bool = True) -> np.ndarray:
    """H of the module docstring at x, shape (len(x), len(x)).

    ``points``: per sector the optimizer's evaluation points (``optimizer._SectorPoints``:
    the integrand's first, for energy loss the nodes ∓ δ of the current rate);
    ``dynamics``: per sector τ and its derivatives at those points, at x;
    ``smoothing_w``: the ε of σ; ``switching``: False leaves out what σ adds (σ' = 1,
    σ'' = 0: the copper loss 2 Σ T w J_iᵀ diag(r) J_i alone).

    Each sector's terms are Gram matrices GᵀG of weighted rows, G stacked so that one
    product forms them: for energy loss, per node, the rows √(T w σ'') ∇P and
    √(T w σ' 2 r) ∇i, both linear in the state derivatives at t ∓ δ (∇i = ½ (∇i₋ + ∇i₊),
    ∇ι = (∇i₊ − ∇i₋) / 2δ − ι/T ∇T, ∇q̇ = ½ (∇q̇₋ + ∇q̇₊)), so that one batched product of
    per-node matrices with ∂(q, q̇, q̈)/∂x at both sides gives them."""
    weights = quadrature.weights
    hessian = np.zeros((layout.size, layout.size))
    for s, sector in enumerate(points):
        z, T, jac_y = layout.sector_state(x, s)
        # The sector's curvature lies on the variables its y_s depends on.
        reached = layout.sector_columns(s)
        jac_y = jac_y[:, reached]
        rows = sector.integrand
        basis = tuple(a[rows] for a in sector.basis)
        dyn = dynamics[s].at(rows)
        states = state_jacobian(basis, z, T, jac_y)
        node_weight = T * weights
        if problem.objective is Objective.EFFORT:
            gram = torque_jacobian(dyn, states) * np.sqrt(2.0 * node_weight)[:, None, None]
        else:
            gram = _energy_loss_rows(problem, basis, z, T, dyn, states, jac_y[-1],
                                     node_weight, smoothing_w, switching)
        gram = gram.reshape(-1, len(reached))
        hessian[np.ix_(reached, reached)] += gram.T @ gram
    return hessian


def _energy_loss_rows(problem, basis, z, T, dyn, states, jac_t, node_weight,
                      smoothing_w, switching) -> np.ndarray:
    """The rows G of one sector's energy-loss Gram matrix, shape (n, rows, len(x)) for n
    nodes (``gauss_newton``): the dof rows of ∇P_j (one row of ∇Σ_j P_j on a shared bus)
    weighted by √(T w σ''), then the dof rows of ∇i_j weighted by √(T w σ' 2 r_j)."""
    motors = problem.robot.motors
    dof = problem.robot.dof
    n = len(node_weight)
    g, km = motors.gear_ratio, motors.torque_constant
    qdd = basis[2] @ z / T ** 2
    qd = basis[1] @ z / T
    # ∂i/∂(q, q̇, q̈) at a point: ∂τ/∂(q, q̇, q̈) / (G km) + (Jm G / km) on q̈.
    by_state = dyn.stacked / (g * km)[None, :, None]
    by_state[:, :, 2 * dof:] += np.diag(motors.rotor_inertia * g / km)
    sides = energy.motor_current(motors, dyn.tau, qdd)
    delta = energy.RATE_STEP * T
    i = 0.5 * (sides[:n] + sides[n:])
    rate = (sides[n:] - sides[:n]) / (2.0 * delta)
    emf = motors.back_emf_constant * g * 0.5 * (qd[:n] + qd[n:])
    power = i * (motors.resistance * i + motors.inductance * rate + emf)
    # ∇P = a ∇i + b ∇ι + c ∇q̇ with a = 2 r i + l ι + kb G q̇, b = l i, c = kb G i.
    a = 2.0 * motors.resistance * i + motors.inductance * rate + emf
    b = motors.inductance * i
    c = motors.back_emf_constant * g * i
    if not switching:
        slope, bend = np.ones_like(power), None
    elif problem.objective is Objective.ENERGY_LOSS_SHARED_BUS:
        slope, bend = _smooth_derivatives(power.sum(axis=1), smoothing_w)
        slope = np.repeat(slope[:, None], dof, axis=1)
    else:
        slope, bend = _smooth_derivatives(power, smoothing_w)
    # Per node, the matrices that take the state derivatives at t − δ and at t + δ
    # (side by side) to the rows.
    eye = np.arange(dof)
    current = 0.5 * np.concatenate([by_state[:n], by_state[n:]], axis=2)
    current *= np.sqrt(node_weight[:, None] * slope * 2.0 * motors.resistance)[:, :, None]
    blocks = [current]
    if bend is not None:
        power_rows = np.concatenate([(0.5 * a - 0.5 * b / delta)[:, :, None] * by_state[:n],
                                     (0.5 * a + 0.5 * b / delta)[:, :, None] * by_state[n:]],
                                    axis=2)
        power_rows[:, eye, dof + eye] += 0.5 * c
        power_rows[:, eye, 4 * dof + eye] += 0.5 * c
        if problem.objective is Objective.ENERGY_LOSS_SHARED_BUS:
            power_rows = power_rows.sum(axis=1, keepdims=True)
        blocks.insert(0, power_rows)
    both = np.concatenate([states[:n], states[n:]], axis=1)
    out = np.concatenate(blocks, axis=1) @ both
    if bend is not None:
        # ι = (i₊ − i₋)/(2δ) with δ = δ̃ T: ∂ι/∂x has the explicit −ι/T at T.
        explicit = -(b * rate / T)
        if problem.objective is Objective.ENERGY_LOSS_SHARED_BUS:
            explicit = explicit.sum(axis=1, keepdims=True)
        rows = explicit.shape[1]
        out[:, :rows] += explicit[:, :, None] * jac_t
        out[:, :rows] *= np.sqrt(node_weight[:, None] * bend.reshape(n, -1))[:, :, None]
    return out


def _smooth_derivatives(p: np.ndarray, epsilon: float) -> tuple[np.ndarray, np.ndarray]:
    """σ'(p) and σ''(p) of σ(p) = (p + √(p² + ε²)) / 2."""
    root = np.sqrt(p * p + epsilon * epsilon)
    return 0.5 * (1.0 + p / root), 0.5 * epsilon * epsilon / root ** 3
