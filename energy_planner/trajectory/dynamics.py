"""Inverse dynamics and its derivatives at a batch of trajectory points (thesis 2.3.3).

    τ = M(q) q̈ + C(q, q̇) q̇ + g(q)                                   (3.1.1)

evaluated by Pinocchio's recursive Newton–Euler algorithm, and its partial derivatives
∂τ/∂q, ∂τ/∂q̇ and ∂τ/∂q̈ = M(q) by ``computeRNEADerivatives`` (the recursive differential
inverse dynamics of thesis Algorithm 3). Gravity, payload and base orientation live in
the Pinocchio model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class DynamicsDerivatives:
    """τ and its partial derivatives at N points.

    Attributes:
        tau: Shape (N, dof).
        dtau_dq, dtau_dqd, mass: Shape (N, dof, dof); ``[n, i, j] = ∂τ_i/∂x_j`` at point n,
            with ∂τ/∂q̈ = M(q) symmetric.
    """

    tau: np.ndarray
    dtau_dq: np.ndarray
    dtau_dqd: np.ndarray
    mass: np.ndarray

    def at(self, points) -> 'DynamicsDerivatives':
        """The same quantities at the points ``points`` (an index or a slice) alone."""
        return DynamicsDerivatives(self.tau[points], self.dtau_dq[points],
                                   self.dtau_dqd[points], self.mass[points])

    def pullback(self, d_tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Chain rule for a function of τ: given ∂f/∂τ (N, dof), return ∂f/∂q, ∂f/∂q̇ and
        ∂f/∂q̈ through τ, each (N, dof)."""
        return (np.einsum('ni,nij->nj', d_tau, self.dtau_dq),
                np.einsum('ni,nij->nj', d_tau, self.dtau_dqd),
                np.einsum('ni,nij->nj', d_tau, self.mass))


def inverse_dynamics(pool: pin.ModelPool, q: np.ndarray, qd: np.ndarray,
                     qdd: np.ndarray) -> np.ndarray:
    """τ at N points, shape (N, dof), from q, q̇, q̈ of shape (N, dof): Pinocchio's RNEA
    over the batch in one call (``rneaInParallel`` on one thread, ``pool`` of one model
    and data), twice as fast as a Python loop over ``rnea`` at the optimizer's sizes and
    equal to it bit for bit. (A single joint's torques come back as a vector.)"""
    return pin.rneaInParallel(1, pool, q.T, qd.T, qdd.T).reshape(q.shape[1], len(q)).T


def inverse_dynamics_derivatives(model: pin.Model, data: pin.Data, pool: pin.ModelPool,
                                 q: np.ndarray, qd: np.ndarray,
                                 qdd: np.ndarray) -> DynamicsDerivatives:
    """τ and ∂τ/∂(q, q̇, q̈) at N points, from q, q̇, q̈ of shape (N, dof): τ by
    ``inverse_dynamics`` (``pool``), the derivatives point by point into preallocated
    arrays from the matrices ``computeRNEADerivatives`` returns."""
    n_points, dof = q.shape
    dtau_dq = np.empty((n_points, dof, dof))
    dtau_dqd = np.empty((n_points, dof, dof))
    mass = np.empty((n_points, dof, dof))
    for q_n, qd_n, qdd_n, dq_n, dqd_n, mass_n in zip(q, qd, qdd, dtau_dq, dtau_dqd, mass):
        dq_n[...], dqd_n[...], mass_n[...] = pin.computeRNEADerivatives(model, data, q_n,
                                                                        qd_n, qdd_n)
    return DynamicsDerivatives(inverse_dynamics(pool, q, qd, qdd), dtau_dq, dtau_dqd, mass)


def gravity_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """∂τ/∂g at N points, shape (N, dof, 3), from q of shape (N, dof).

    τ is affine in the gravity vector g (base frame): its gravity term is
    τ_g = −Σ_i m_i J_{c,i}(q)ᵀ g = −m J_c(q)ᵀ g, with J_c the Jacobian of the centre of
    mass of the moving bodies (payload included) and m their mass (``data.mass[0]``
    after ``jacobianCenterOfMass``).
    """
    out = np.empty((len(q), model.nv, 3))
    for n in range(len(q)):
        jacobian = pin.jacobianCenterOfMass(model, data, q[n])
        out[n] = -data.mass[0] * jacobian.T
    return out
