"""Clamped B-splines of order 4 on the normalized time domain s = t/T ∈ [0, 1] (thesis 3.2).

One sector of a trajectory (between two waypoints) is, per joint,

    q(t) = q̃(t/T),   q̃(s) = Σ_i c_i B̃_i,p(s),   p = 4 (cubic, C² continuous),     (3.2.15)

on a clamped knot vector (eq. 3.2.10, with its interior knots at the Chebyshev–Lobatto
points: ``clamped_knots``). By eq. 3.2.17 the time derivatives are

    q̇(t) = q̃'(s) / T,   q̈(t) = q̃''(s) / T²,   q⃛(t) = q̃'''(s) / T³.

The first and last three control points follow from the boundary conditions (eq. 3.2.12);
in normalized time they are fixed by (q(0), T q̇(0), T² q̈(0)) and (q(1), T q̇(1), T² q̈(1)).
We therefore describe a sector by its *reduced coordinates* (per joint, m rows)

    z = [q₀, T q̇₀, T² q̈₀, p₁ … p_k, T² q̈₁, T q̇₁, q₁],

where p₁ … p_k are the free interior control points (c₄ … c_{m−3}), and c = Z z with a
constant m × m matrix Z (the boundary blocks of eq. 3.2.12, solved exactly rather than
from the closed form, so any knot vector works). Everything the optimizer needs is then
linear in z with constant, precomputed matrices (thesis 3.2.2: "we do not need to
calculate partial derivatives with respect to control points every optimization step"):

    q̃^(r)(s_k) = (N_r(s_k) D_r Z) z,     r = 0 … 3,

where N_r are the basis functions of order p − r and D_r the derivative control-point
maps of eqs. 3.2.8 and 3.2.11. D_r Z z are the control points of q̃^(r), which bound it by
the convex-hull property (eq. 3.2.9).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

ORDER = 4            # p: cubic B-splines, so that q̈ is continuous (thesis 3.5)
KNOT_PLACEMENTS = ('chebyshev-lobatto', 'uniform')    # interior knots, ``clamped_knots``
DEFAULT_KNOT_PLACEMENT = 'chebyshev-lobatto'
BOUNDARY_ROWS = 3    # reduced coordinates fixed by each end's (q, q̇, q̈)
# Evaluation matrices kept over all splines (``SectorSpline.evaluation_matrix``): the
# largest, of a plan's collision samples (at most 4,000 rows of k + 6 columns), take 0.7 MB
# at k = 16, so that the cache stays below 25 MB.
EVALUATION_CACHE_SIZE = 32


def clamped_knots(n_control: int, order: int = ORDER,
                  placement: str = DEFAULT_KNOT_PLACEMENT) -> np.ndarray:
    """Clamped knots on [0, 1], shape (n_control + order,): the p-fold ends of eq. 3.2.10
    and, between them, the breakpoints u_0 = 0 < u_1 < … < u_n = 1 of its n = m − p + 1
    knot spans, either uniform (u_i = i/n, the thesis's eq. 3.2.10) or at the
    Chebyshev–Lobatto points

        u_i = (1 − cos(π i / n)) / 2,

    dense at the sector's ends and sparse in its middle (the default). An energy-optimal
    motion leaves a waypoint at rest by jumping to its acceleration (or torque) limit and
    arrives the same way, while q̈ of a cubic spline is continuous and piecewise linear:
    it needs a knot span to ramp from the boundary's q̈ to the limit, and every such ramp
    costs. Short spans at the ends make the ramps short with the same number of control
    points (docs/BENCHMARKS.md, "Knot placement").
    """
    if n_control < order:
        raise ValueError(f'a clamped B-spline of order {order} needs >= {order} control points')
    if placement not in KNOT_PLACEMENTS:
        raise ValueError(f'placement must be one of {", ".join(KNOT_PLACEMENTS)}')
    i = np.arange(1, n_control - order + 1) / (n_control - order + 1)
    interior = i if placement == 'uniform' else (1.0 - np.cos(np.pi * i)) / 2.0
    return np.concatenate([np.zeros(order), interior, np.ones(order)])


def basis_matrix(knots: np.ndarray, order: int, s: np.ndarray) -> np.ndarray:
    """Values B_i,order(s) of all basis functions, shape (len(s), len(knots) − order).

    Cox–de Boor recursion (eq. 3.2.6). The last knot span is closed, so s = 1 is inside.
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    n_basis = len(knots) - order
    last = np.flatnonzero(knots < knots[-1])[-1]       # the last non-empty span
    # Order 1: indicator of the knot span [u_i, u_{i+1}).
    values = np.zeros((len(s), len(knots) - 1))
    span = np.clip(np.searchsorted(knots, s, side='right') - 1, 0, last)
    values[np.arange(len(s)), span] = 1.0
    for p in range(2, order + 1):
        nxt = np.zeros((len(s), len(knots) - p))
        for i in range(len(knots) - p):
            left = knots[i + p - 1] - knots[i]
            right = knots[i + p] - knots[i + 1]
            if left > 0:
                nxt[:, i] += (s - knots[i]) / left * values[:, i]
            if right > 0:
                nxt[:, i] += (knots[i + p] - s) / right * values[:, i + 1]
        values = nxt
    return values[:, :n_basis]


def derivative_matrix(knots: np.ndarray, order: int) -> np.ndarray:
    """Map from control points of a spline of ``order`` to those of its derivative
    (eq. 3.2.11), shape (m − 1, m), on the knots ``knots[1:-1]``."""
    m = len(knots) - order
    d = np.zeros((m - 1, m))
    for j in range(m - 1):
        scale = (order - 1) / (knots[j + order] - knots[j + 1])
        d[j, j], d[j, j + 1] = -scale, scale
    return d


def refine_knots(knots: np.ndarray, refinement: int) -> np.ndarray:
    """``knots`` with ``refinement`` − 1 knots inserted evenly into every non-empty span."""
    if refinement < 1:
        raise ValueError('refinement must be >= 1')
    spans = [np.linspace(a, b, refinement + 1)[1:-1]
             for a, b in zip(knots[:-1], knots[1:]) if b > a]
    return np.sort(np.concatenate([knots, *spans]))


def knot_insertion_matrix(knots: np.ndarray, refined: np.ndarray, order: int) -> np.ndarray:
    """R with c' = R c: control points on ``refined`` knots (a superset of ``knots``) of the
    same spline. Both bases span the curve, so collocation at the refined basis's Greville
    abscissae determines R exactly. Shape (len(refined) − order, len(knots) − order)."""
    n = len(refined) - order
    if order > 1:
        greville = np.array([refined[i + 1:i + order].mean() for i in range(n)])
    else:
        greville = (refined[:n] + refined[1:n + 1]) / 2.0
    return np.linalg.solve(basis_matrix(refined, order, greville),
                           basis_matrix(knots, order, greville))


@dataclass(frozen=True)
class SectorSpline:
    """The B-spline of one sector with ``n_interior`` free control points per joint.

    Attributes:
        n_interior: k, the number of free control points; m = k + 6 control points.
        placement: Of the interior knots (``clamped_knots``).
    """

    n_interior: int
    placement: str = DEFAULT_KNOT_PLACEMENT

    def __post_init__(self):
        if self.n_interior < 0:
            raise ValueError('n_interior must be >= 0')
        if self.placement not in KNOT_PLACEMENTS:
            raise ValueError(f'placement must be one of {", ".join(KNOT_PLACEMENTS)}')

    @property
    def n_control(self) -> int:
        """m, the number of control points (= the number of reduced coordinates)."""
        return self.n_interior + 2 * BOUNDARY_ROWS

    @cached_property
    def knots(self) -> np.ndarray:
        return clamped_knots(self.n_control, placement=self.placement)

    @cached_property
    def derivative_maps(self) -> tuple[np.ndarray, ...]:
        """D_r for r = 0 … 3: control points → control points of the r-th derivative,
        shapes (m − r, m)."""
        maps = [np.eye(self.n_control)]
        knots = self.knots
        for r in range(1, ORDER):
            maps.append(derivative_matrix(knots, ORDER - r + 1) @ maps[-1])
            knots = knots[1:-1]
        return tuple(maps)

    @cached_property
    def reduced_to_control(self) -> np.ndarray:
        """Z, shape (m, m): control points c = Z z from the reduced coordinates z."""
        m, b = self.n_control, BOUNDARY_ROWS
        # Rows of the boundary system: q̃(0), q̃'(0), q̃''(0) in terms of c_1..c_3, and the
        # same at s = 1 in terms of c_{m-2}..c_m (the other basis functions vanish there).
        start = np.array([self._derivative_at(r, 0.0)[:b] for r in range(b)])
        end = np.array([self._derivative_at(r, 1.0)[m - b:] for r in range(b)])
        z_map = np.zeros((m, m))
        z_map[:b, :b] = np.linalg.inv(start)
        # z's last rows are ordered [T² q̈₁, T q̇₁, q₁]: reverse the end system's columns.
        z_map[m - b:, m - b:] = np.linalg.inv(end)[:, ::-1]
        z_map[b:m - b, b:m - b] = np.eye(self.n_interior)
        return z_map

    def _derivative_at(self, r: int, s: float) -> np.ndarray:
        knots = self.knots[r:len(self.knots) - r] if r else self.knots
        return (basis_matrix(knots, ORDER - r, np.array([s])) @ self.derivative_maps[r])[0]

    def evaluation_matrix(self, s: np.ndarray, r: int) -> np.ndarray:
        """A_r = N_r(s) D_r Z, shape (len(s), m): q̃^(r)(s) = A_r z.

        Read-only, and kept for the EVALUATION_CACHE_SIZE points s last asked for of
        equal splines: the quadrature nodes, the referee's grid of a one-sector plan and
        the initial guesses' samples are the same in every plan of a k."""
        s = np.ascontiguousarray(np.atleast_1d(s), dtype=float)
        return self._evaluation_matrix(s.tobytes(), r)

    @lru_cache(maxsize=EVALUATION_CACHE_SIZE)
    def _evaluation_matrix(self, s: bytes, r: int) -> np.ndarray:
        knots = self.knots[r:len(self.knots) - r] if r else self.knots
        matrix = basis_matrix(knots, ORDER - r, np.frombuffer(s)) @ \
            self.derivative_maps[r] @ self.reduced_to_control
        matrix.setflags(write=False)
        return matrix

    @lru_cache(maxsize=None)
    def hull_matrix(self, r: int, refinement: int = 1) -> np.ndarray:
        """Control points of q̃^(r) as a map from z, which bound q̃^(r) (3.2.9).

        With ``refinement`` = 1 this is D_r Z, shape (m − r, m). A larger value first
        inserts ``refinement`` − 1 knots evenly into every knot span: the same curve gets
        more control points, which lie closer to it (the distance shrinks with the square
        of the span), so the convex-hull bound tightens towards the exact limit while
        staying sufficient, without adding decision variables.

        Computed once per (k, r, refinement) for all problems (equal splines share the
        cache: the knot insertion is most of a problem's set-up) and read-only.
        """
        control = self.derivative_maps[r] @ self.reduced_to_control
        if refinement > 1:
            knots = self.knots[r:len(self.knots) - r] if r else self.knots
            refined = refine_knots(knots, refinement)
            control = knot_insertion_matrix(knots, refined, ORDER - r) @ control
        control.setflags(write=False)
        return control

    def initial_interior(self, z_start: np.ndarray, z_end: np.ndarray) -> np.ndarray:
        """Interior control points of the guess that follows the quintic meeting the six
        boundary rows (q, T q̇, T² q̈ at both ends; from rest to rest it is the
        minimum-jerk motion q₀ + (q₁ − q₀)(10s³ − 15s⁴ + 6s⁵)), by ``fit_interior``.
        Shapes (3, dof) each → (k, dof)."""
        b = BOUNDARY_ROWS
        powers = np.arange(2 * b)
        # Row r of each end: the r-th derivative of s^j at that end.
        conditions = np.array([[math.perm(j, r) * float(end) ** max(j - r, 0)
                                for j in powers] for end in (0, 1) for r in range(b)])
        values = np.concatenate([z_start, z_end[::-1]])      # z's end rows are reversed
        coefficients = np.linalg.solve(conditions, values)
        s = np.linspace(0.0, 1.0, 4 * self.n_control)
        return self.fit_interior(s, (s[:, None] ** powers) @ coefficients, z_start, z_end)

    def fit_interior(self, s: np.ndarray, q: np.ndarray, z_start: np.ndarray,
                     z_end: np.ndarray) -> np.ndarray:
        """The interior control points whose spline, with the boundary rows z_start and
        z_end, is nearest to the values q at s (least squares); shapes (N,), (N, dof),
        (3, dof) each → (k, dof)."""
        b = BOUNDARY_ROWS
        basis = self.evaluation_matrix(s, 0)
        ends = np.zeros((self.n_control, q.shape[1]))
        ends[:b], ends[-b:] = z_start, z_end
        return np.linalg.lstsq(basis[:, b:-b], q - basis @ ends, rcond=None)[0]
