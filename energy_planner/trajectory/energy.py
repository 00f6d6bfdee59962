"""Instantaneous energy consumption E(t) inside the optimizer, with its partial derivatives
(thesis 3.1).

    effort                 E = τᵀτ
    energy loss            E = Σ_j σ(P_j),        P_j = i_j v_j
    energy loss, shared    E = σ(Σ_j P_j)         (drives on a common DC bus)

    i_j = (τ_j / G_j + Jm_j G_j q̈_j) / km_j
    v_j = r_j i_j + l_j di_j/dt + kg_j G_j q̇_j

σ is a smooth surrogate of max(·, 0), σ(x) = (x + √(x² + ε²)) / 2, which over-estimates
max(x, 0) by at most ε/2; every cost the product reports is computed with the exact
max by ``evaluate``. The current rate di/dt needs τ̇; instead of the second-order
derivatives of the dynamics we take central differences in time at each node t, from
the recursive inverse dynamics at the two points t ± δ alone,

    i(t) ≈ (i(t − δ) + i(t + δ)) / 2,   di/dt(t) ≈ (i(t + δ) − i(t − δ)) / (2δ),
    q̇(t) ≈ (q̇(t − δ) + q̇(t + δ)) / 2,   δ = δ̃ T,

each with an error O(δ²), so that the dynamics and its derivatives are computed at two
points per node, not three. The gradient of this integrand is exact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from energy_planner.robot import MotorParameters
from energy_planner.trajectory.objective import Objective

# ε [W] per objective: the power below which σ departs visibly from max(·, 0). Where a
# motor switches between drawing and regenerating, σ is stiff over |P| ≲ ε (σ'' = 1/(2ε)
# at P = 0), so that the SQP's quadratic model holds only for steps that move those powers
# by about ε. Measured against 0.05 W on the solvers benchmark's energy-loss plans: 0.2 W
# takes 30–50 % fewer SQP iterations (P4 84 → 44, P6 117 → 65, the demo cell's task
# 80 → 57) for exact costs within +0.07 % (0.5 W: +0.24 %). On a shared bus σ smooths the
# sum of every motor's power: on the demo cell's eight shared-bus tasks (from home and from
# place, three durations and free) 1 W gives every exact cost below 0.2 W's (−0.1 … −23 %,
# the free-duration plans reaching cheaper basins) in three quarters of the time.
DEFAULT_SMOOTHING_W = {Objective.ENERGY_LOSS: 0.2, Objective.ENERGY_LOSS_SHARED_BUS: 1.0}
# δ̃: half-width of the current-rate difference in normalized time.
RATE_STEP = 1e-4


def smooth_positive(x: np.ndarray, epsilon: float) -> tuple[np.ndarray, np.ndarray]:
    """σ(x) = (x + √(x² + ε²)) / 2 and σ'(x)."""
    root = np.sqrt(x * x + epsilon * epsilon)
    return 0.5 * (x + root), 0.5 * (1.0 + x / root)


@dataclass(frozen=True)
class IntegrandValue:
    """E at the N nodes, (N,), and its partial derivatives with respect to τ, q̇, q̈ at
    the points the integrand is evaluated at, each (P, dof): the N nodes for effort
    (P = N), the N points t − δ then the N points t + δ for energy loss (P = 2N).
    ``d_qd`` and ``d_qdd`` are None where E depends on τ alone; ``d_duration`` (N,) is
    the explicit derivative with respect to the sector duration T (through δ = δ̃ T), or
    None.
    """

    value: np.ndarray
    d_tau: np.ndarray
    d_qd: np.ndarray | None = None
    d_qdd: np.ndarray | None = None
    d_duration: np.ndarray | None = None


def needs_current_rate(objective: Objective) -> bool:
    """Whether the integrand depends on di/dt, i.e. on τ at t ± δ."""
    return objective is not Objective.EFFORT


def effort(tau: np.ndarray) -> IntegrandValue:
    """E = τᵀτ at N points; τ of shape (N, dof)."""
    return IntegrandValue(value=np.einsum('ni,ni->n', tau, tau), d_tau=2.0 * tau)


def motor_current(motors: MotorParameters, tau: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """i = (τ/G + Jm G q̈) / km, shape (N, dof)."""
    g = motors.gear_ratio
    return (tau / g + motors.rotor_inertia * g * qdd) / motors.torque_constant


def energy_loss(motors: MotorParameters, tau, qd, qdd, duration: float, *,
                shared_bus: bool, smoothing: float,
                rate_step: float = RATE_STEP) -> IntegrandValue:
    """The (smoothed) electrical power drawn by the motors at N nodes.

    Args:
        tau, qd, qdd: At the N points t − δ, then the N points t + δ: shape (2N, dof).
        duration: T of the sector, so that δ = rate_step · T.
        shared_bus: Apply σ to the sum over joints instead of to every joint.
        smoothing: ε of σ [W].

    With a = ∂P/∂i = 2 r i + l di/dt + kg G q̇ and b = ∂P/∂(di/dt) = l i, the power at
    a node depends on the currents at t ∓ δ through ∂P/∂i(t ∓ δ) = a/2 ∓ b/(2δ), and on
    q̇ there through kg G i / 2.
    """
    n = len(tau) // 2
    g, km = motors.gear_ratio, motors.torque_constant
    di_dtau = 1.0 / (g * km)
    di_dqdd = motors.rotor_inertia * g / km
    delta = rate_step * duration
    sides = motor_current(motors, tau, qdd)
    current = 0.5 * (sides[:n] + sides[n:])
    rate = (sides[n:] - sides[:n]) / (2.0 * delta)
    emf = motors.back_emf_constant * g * 0.5 * (qd[:n] + qd[n:])
    power = current * (motors.resistance * current + motors.inductance * rate + emf)

    if shared_bus:
        value, slope = smooth_positive(power.sum(axis=1), smoothing)
        slope = np.broadcast_to(slope[:, None], power.shape)
    else:
        positive, slope = smooth_positive(power, smoothing)
        value = positive.sum(axis=1)
    # σ' ∂P/∂i and σ' ∂P/∂(di/dt) at the nodes, then ∂/∂i at t − δ and t + δ.
    d_current = slope * (2.0 * motors.resistance * current + motors.inductance * rate + emf)
    d_rate = slope * motors.inductance * current
    d_sides = np.concatenate([0.5 * d_current - d_rate / (2.0 * delta),
                              0.5 * d_current + d_rate / (2.0 * delta)])
    d_velocity = 0.5 * slope * current * motors.back_emf_constant * g
    return IntegrandValue(
        value=value,
        d_tau=d_sides * di_dtau,
        d_qd=np.concatenate([d_velocity, d_velocity]),
        d_qdd=d_sides * di_dqdd,
        d_duration=-(d_rate * rate).sum(axis=1) / duration,
    )
