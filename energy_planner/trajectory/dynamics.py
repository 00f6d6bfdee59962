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
        stacked: Shape (N, dof, 3·dof): [∂τ/∂q | ∂τ/∂q̇ | ∂τ/∂q̈ = M(q)] side by side
            (``[n, i, j] = ∂τ_i/∂q_j`` at point n in the first block), the derivatives
            with respect to the stacked state (q, q̇, q̈) of a point, so that one batched
            product with ∂(q, q̇, q̈)/∂x gives ∂τ/∂x (``curvature.state_jacobian``).
    """

    tau: np.ndarray
    stacked: np.ndarray

    def at(self, points) -> 'DynamicsDerivatives':
        """The same quantities at the points ``points`` (an index or a slice) alone."""
        return DynamicsDerivatives(self.tau[points], self.stacked[points])

    def pullback(self, d_tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Chain rule for a function of τ: given ∂f/∂τ (N, dof), return ∂f/∂q, ∂f/∂q̇ and
        ∂f/∂q̈ through τ, each (N, dof)."""
        dof = d_tau.shape[1]
        by_state = np.einsum('ni,nij->nj', d_tau, self.stacked)
        return by_state[:, :dof], by_state[:, dof:2 * dof], by_state[:, 2 * dof:]


def inverse_dynamics(pool: pin.ModelPool, q: np.ndarray, qd: np.ndarray,
                     qdd: np.ndarray) -> np.ndarray:
    """τ at N points, shape (N, dof), from q, q̇, q̈ of shape (N, dof): Pinocchio's RNEA
    over the batch in one call (``rneaInParallel`` on one thread, ``pool`` of one model
    and data), twice as fast as a Python loop over ``rnea`` at the optimizer's sizes and
    equal to it bit for bit. (A single joint's torques come back as a vector.)"""
    return pin.rneaInParallel(1, pool, q.T, qd.T, qdd.T).reshape(q.shape[1], len(q)).T


def inverse_dynamics_derivatives(model: pin.Model, data: pin.Data, q: np.ndarray,
                                 qd: np.ndarray, qdd: np.ndarray,
                                 tau: np.ndarray) -> DynamicsDerivatives:
    """∂τ/∂(q, q̇, q̈) at N points, from q, q̇, q̈ of shape (N, dof) and τ there
    (``inverse_dynamics``, which the caller has: a line search evaluated it), point by
    point from the matrices ``computeRNEADerivatives`` returns
    (``DynamicsDerivatives.stacked``)."""
    n_points, dof = q.shape
    # One copy of the three matrices per point (they are views into ``data``), then
    # side by side.
    by_point = np.empty((n_points, 3, dof, dof))
    for q_n, qd_n, qdd_n, out in zip(q, qd, qdd, by_point):
        out[...] = pin.computeRNEADerivatives(model, data, q_n, qd_n, qdd_n)
    return DynamicsDerivatives(tau, by_point.transpose(0, 2, 1, 3).reshape(n_points, dof,
                                                                          3 * dof))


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
