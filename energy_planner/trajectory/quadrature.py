"""Gauss–Legendre quadrature on the normalized sector time [0, 1] (thesis 3.3).

    ∫₀ᵀ Ẽ(t/T) dt = T ∫₀¹ Ẽ(s) ds ≈ T Σ_k w_k Ẽ(s_k),

with s_k = (x_k + 1)/2 and w_k = ω_k / 2 from the n-point rule (x_k, ω_k) on [−1, 1]. The
rule is exact for polynomials of degree 2n − 1; the thesis found n = 25 … 35 adequate.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

DEFAULT_POINTS = 30


@dataclass(frozen=True)
class GaussLegendre:
    """The n-point Gauss–Legendre rule mapped to [0, 1]."""

    n_points: int = DEFAULT_POINTS

    def __post_init__(self):
        if self.n_points < 1:
            raise ValueError('quadrature needs at least one point')

    @property
    def nodes(self) -> np.ndarray:
        """s_k ∈ (0, 1), shape (n,), read-only."""
        return _rule(self.n_points)[0]

    @property
    def weights(self) -> np.ndarray:
        """w_k, shape (n,), read-only; they sum to 1."""
        return _rule(self.n_points)[1]


@lru_cache(maxsize=None)
def _rule(n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(s_k, w_k) of the n-point rule, computed once per n for every plan."""
    x, w = np.polynomial.legendre.leggauss(n_points)
    nodes, weights = (x + 1.0) / 2.0, w / 2.0
    nodes.setflags(write=False)
    weights.setflags(write=False)
    return nodes, weights
