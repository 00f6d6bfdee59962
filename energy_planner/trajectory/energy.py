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
derivatives of the dynamics we take a central difference in time,

    di/dt(t) ≈ (i(t + δ) − i(t − δ)) / (2δ),   δ = δ̃ T,

with τ at t ± δ from the same recursive inverse dynamics. The error is O(δ²) and the
gradient of this integrand is exact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from energy_planner.robot import MotorParameters
from energy_planner.trajectory.objective import Objective

# Power [W] below which σ departs visibly from max(·, 0).
DEFAULT_SMOOTHING_W = 0.05
# δ̃: half-width of the current-rate difference in normalized time.
RATE_STEP = 1e-4


def smooth_positive(x: np.ndarray, epsilon: float) -> tuple[np.ndarray, np.ndarray]:
    """σ(x) = (x + √(x² + ε²)) / 2 and σ'(x)."""
    root = np.sqrt(x * x + epsilon * epsilon)
    return 0.5 * (x + root), 0.5 * (1.0 + x / root)


@dataclass(frozen=True)
class IntegrandValue:
    """E at N points and its partial derivatives, each (N, dof) unless noted.

    ``d_tau_minus`` … ``d_qdd_plus`` refer to the points t ∓ δ of the current rate and are
    None for integrands that do not need it; ``d_duration`` (N,) is the explicit
    derivative with respect to the sector duration T (through δ = δ̃ T).
    """

    value: np.ndarray
    d_tau: np.ndarray
    d_qd: np.ndarray | None = None
    d_qdd: np.ndarray | None = None
    d_tau_minus: np.ndarray | None = None
    d_qdd_minus: np.ndarray | None = None
    d_tau_plus: np.ndarray | None = None
    d_qdd_plus: np.ndarray | None = None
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


def energy_loss(motors: MotorParameters, tau, qd, qdd, tau_minus, qdd_minus, tau_plus,
                qdd_plus, duration: float, *, shared_bus: bool,
                smoothing: float = DEFAULT_SMOOTHING_W,
                rate_step: float = RATE_STEP) -> IntegrandValue:
    """The (smoothed) electrical power drawn by the motors at N points.

    Args:
        tau, qd, qdd: At the points t, shape (N, dof).
        tau_minus, qdd_minus, tau_plus, qdd_plus: At t − δ and t + δ.
        duration: T of the sector, so that δ = rate_step · T.
        shared_bus: Apply σ to the sum over joints instead of to every joint.
    """
    g, km = motors.gear_ratio, motors.torque_constant
    di_dtau = 1.0 / (g * km)
    di_dqdd = motors.rotor_inertia * g / km
    delta = rate_step * duration
    current = motor_current(motors, tau, qdd)
    rate = (motor_current(motors, tau_plus, qdd_plus) -
            motor_current(motors, tau_minus, qdd_minus)) / (2.0 * delta)
    emf = motors.back_emf_constant * g * qd
    power = current * (motors.resistance * current + motors.inductance * rate + emf)

    if shared_bus:
        value, slope = smooth_positive(power.sum(axis=1), smoothing)
        slope = np.broadcast_to(slope[:, None], power.shape)
    else:
        positive, slope = smooth_positive(power, smoothing)
        value = positive.sum(axis=1)
    # ∂P/∂i, ∂P/∂(di/dt), ∂P/∂q̇, scaled by σ'.
    d_current = slope * (2.0 * motors.resistance * current + motors.inductance * rate + emf)
    d_rate = slope * motors.inductance * current
    d_rate_side = d_rate / (2.0 * delta)        # ∂/∂i(t+δ); the negative for i(t−δ)
    return IntegrandValue(
        value=value,
        d_tau=d_current * di_dtau,
        d_qd=slope * current * motors.back_emf_constant * g,
        d_qdd=d_current * di_dqdd,
        d_tau_minus=-d_rate_side * di_dtau,
        d_qdd_minus=-d_rate_side * di_dqdd,
        d_tau_plus=d_rate_side * di_dtau,
        d_qdd_plus=d_rate_side * di_dqdd,
        d_duration=-(d_rate * rate).sum(axis=1) / duration,
    )
