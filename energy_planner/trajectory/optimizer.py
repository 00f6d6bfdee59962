"""The energy-optimal trajectory problem assembled for NLopt (thesis 3.4, eq. 3.4.21).

    minimize    J(x) = Σ_s T_s Σ_k w_k Ẽ_s(s_k)                       (Gauss–Legendre)
    subject to  q_min ≤ D₀Z z_s ≤ q_max                                (convex hull, 3.2.9)
                |D₁Z z_s| ≤ q̇_max T_s,   |D₂Z z_s| ≤ q̈_max T_s²
                |τ_s(s_j)| ≤ τ_max at torque sample points s_j
                d_p(q_s(s_c)) ≥ m for every checked pair p at collision samples s_c
                Σ T_s = t_b − t_a for given passing times; bounds on a free duration

The velocity and acceleration hull conditions are the convex-hull bounds on the control
points of q̇ = q̃'/T and q̈ = q̃''/T², multiplied through by T_s > 0 so that they stay
exact when T_s and boundary derivatives are decision variables together (then z_s holds
the products T q̇ and T² q̈ and the rows are bilinear; their Jacobians are exact).

Every function value comes with its analytic gradient: the chain
x → y_s = (z_s, T_s) (``problem.DecisionLayout``) → q, q̇, q̈ at the evaluation points
(constant basis matrices, ``spline``) → τ and ∂τ/∂(q, q̇, q̈) (``dynamics``) → Ẽ
(``energy``). One evaluation serves the objective and all constraints at the same x.

The clearance rows (``collision``) sample each sector uniformly in normalized time, so
densely that no pair can touch between samples at the velocity limits, and bound a soft
minimum of each pair's distances over a window of consecutive samples (one row per
window); their Jacobians ∂d/∂q (witness points and frame Jacobians) enter through
q = A₀ z_s like the torque rows'.

After the solve the trajectory is checked independently on a dense uniform grid
(``evaluate``, and the clearance on a grid four times finer than the collision samples);
torque limits and clearances, imposed only at sample points, are re-imposed at the worst
violations and the problem re-solved, warm-started, until they hold.
"""
from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from typing import Callable

import nlopt
import numpy as np
import pinocchio as pin
from threadpoolctl import ThreadpoolController

from energy_planner.trajectory import curvature, energy, evaluate, qp, resolution, sqp, starts
from energy_planner.trajectory.collision import (Clearance, CollisionGeometry,
                                                 IncrementalDistances)
from energy_planner.trajectory.curvature import state_jacobian, torque_jacobian
from energy_planner.trajectory.dynamics import (gravity_jacobian, inverse_dynamics,
                                                inverse_dynamics_derivatives)
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.problem import (MAX_SECTOR_DURATION_S, MIN_SECTOR_DURATION_S,
                                               TrajectoryProblem, rest_to_rest_time)
from energy_planner.trajectory.quadrature import GaussLegendre
from energy_planner.trajectory.result import PlannedTrajectory, PlanResult, Status

log = logging.getLogger(__name__)

# Limit ratios the independent check accepts (1 + this).
LIMIT_TOLERANCE = 1e-3
# Constraint tolerance inside the solver, in the scaled units of the rows (ratios, s, s²).
CONSTRAINT_TOLERANCE = 1e-7
# Rounds of torque-point refinement after the first solve.
REFINEMENT_ROUNDS = 4
REFINEMENT_POINTS = 6
# Rows whose ratio exceeds 1 − this at the start of a solve enter the working set: torque
# and position rows near their limit, and the velocity and acceleration hull rows (the
# optimum pushes many of them to their limits, far from where the initial guess has
# them). For effort, every such row on the side of zero its control point is on
# (ratio > −1) enters; the opposite side's rows, half of them, stay out until a run
# brings them near: a new run costs effort little, because its preconditioner (the
# Gauss–Newton Hessian) is nearly the whole curvature. For energy loss, where it is only
# the resistive part and a new run must learn the rest again, every one enters (P6:
# 4.8 s with all of them, 5.5 s without the opposite sides; P5, effort: 3.9 s and 1.5 s).
WORKING_MARGIN = 0.3
WORKING_MARGIN_HULL = {Objective.EFFORT: 1.0}
# A run ends at an evaluation where a velocity or acceleration hull row outside the
# working set exceeds its limit by more than this (ratio − 1): the rows near their limit
# there join, and the next run starts from the run's last evaluation before it. SLSQP's
# first steps without the opposite sides' rows overshoot them far, and a run would
# otherwise converge out there first.
ESCAPE_RATIO = 1.0
# After a run, the rows within this of their limit join the working set.
GROWTH_MARGIN = 0.03
# A point counts as feasible when no row is violated by more than this.
FEASIBILITY_TOLERANCE = 1e-6
# A solve that sees no feasible point returns the cheapest one whose inequality rows are
# violated by at most this (and its equalities by FEASIBILITY_TOLERANCE), for the
# independent check to decide: a ratio 1 + 10⁻⁴, a clearance 10 µm inside the margin,
# a tenth of what that check accepts (LIMIT_TOLERANCE, CLEARANCE_TOLERANCE_M). SLSQP
# often approaches a clearance row's boundary from outside for its whole budget.
NEAR_FEASIBLE_TOLERANCE = 1e-4
# The SQP's KKT tolerance (scaled units: f / |f(x₀)| and the rows' ratios), and the KKT
# and feasibility tolerances of the energy-loss continuation stage on the integrand
# smoothed with ε = 1 W: that stage only brings the next one near its solution (measured
# on the solvers benchmark: 1e-3 and 1e-7 there cost P3, P4 and P6 a third more
# iterations, for the same plans or dearer ones). The plans with held durations that
# start a free-duration plan (``_held_durations_starts``) only bring it near its basin:
# HELD_START_TOLERANCE (measured on the solvers benchmark against 1e-6 and 1e-3: P2,
# P6 and pick-above-place-payload a tenth to two fifths fewer iterations, the same
# plans within 2e-4).
SQP_TOLERANCE = 1e-6
# Minimum time: the duration is linear in x, so that the SQP's whole model of the
# Lagrangian's curvature is learned from the rows, and its last iterates creep (the
# minimum-time solve of the demo cell's task from home ends at the iteration limit, 3e-3
# above SLSQP's minimum time). The SQP stops once the duration moves by less than
# DURATION_F_TOLERANCE over DURATION_STALL_ITERATIONS, and SLSQP ends the solve from
# there.
# Measured against SLSQP alone: a third of its time on the UR10 through a via point and
# on the cell's tasks from home, 0.6 of it on P5, 0.8 on the cell's tasks from place;
# the minimum times within 1e-4 of SLSQP's.
DURATION_F_TOLERANCE = 1e-3
DURATION_STALL_ITERATIONS = 5
# Stopping reasons after which a solve goes on with no further run.
_NO_FURTHER = ('canceled', 'time budget reached')
HELD_START_TOLERANCE = 1e-2
CONTINUATION_TOLERANCE = 1e-2
CONTINUATION_FEASIBILITY = 1e-4
CONTINUATION_SMOOTHING_W = 1.0
FTOL_REL = 1e-8
XTOL_REL = 1e-8
# Clearance rows c = (m − d) / COLLISION_ROW_SCALE_M ≤ 0: of order one, like the ratios.
COLLISION_ROW_SCALE_M = 0.1
# One clearance row per pair and COLLISION_WINDOW consecutive samples of it: the soft
# minimum of the window's distances, with softness σ [m] (it lies at most σ ln W below the
# true minimum: 1.4 mm). SLSQP's QP subproblem costs more than linearly in its rows.
COLLISION_WINDOW = 16
COLLISION_SOFTMIN_M = 5e-4
# A sample whose weight in its window's soft minimum is below this leaves the row's
# gradient (it is then more than 27 σ above the window's minimum).
COLLISION_WEIGHT_FLOOR = 1e-12
# A window's distances are exact within this of the margin (``IncrementalDistances``;
# beyond it, a lower bound from their last exact value): the rows within ROW_MARGIN (3 cm
# in clearance) of the margin are the ones that enter the SQP's subproblems, and beyond
# them only the sign of a row counts.
COLLISION_EXACT_BAND_M = 0.05
# Clearance rows within this distance of the margin join the working set at the start of a
# solve, and after a run. A wide start: a run that ignores a pair drives deep into it and
# rarely recovers (the cell task of bench/collision.py: no feasible point in 120 s with
# 0.05 m, a plan in 150 s with 0.3 m).
COLLISION_WORKING_BAND_M = 0.3
COLLISION_GROWTH_BAND_M = 0.005
# A run that ends with a pair this far inside the margin resumes from a point where the
# clearances held [m].
COLLISION_RESTART_M = 0.01
# The dense check accepts clearances down to margin − this [m]; its grid is this many
# times finer than the collision samples' bound (and never coarser than the referee's).
CLEARANCE_TOLERANCE_M = 1e-4
CLEARANCE_CHECK_FACTOR = 4
# Uniform collision samples per sector at most: the sampling bound at the velocity limits
# asks for 3,116 per 10 s of a UR10 sector at a 2 cm margin, and a long sector (a cost
# model's T4 of minutes) would need millions. Beyond it the rows are sparser than the
# bound; the dense check, at the trajectory's own speeds, still decides.
MAX_COLLISION_SAMPLES = 4000
# The collision rows' samples follow the sampling bound at this many times the point
# speed of the trajectory they start from (``_collision_samples``).
COLLISION_SPEED_FACTOR = 2.0
REFINEMENT_CLEARANCE_POINTS = 6


@dataclass(frozen=True)
class Progress:
    """Reported after every objective evaluation."""

    iteration: int
    cost: float                # the optimizer's objective at the current iterate
    max_violation: float       # largest constraint violation there (scaled units)
    elapsed_s: float
    x: np.ndarray | None = None     # the iterate

    @property
    def feasible(self) -> bool:
        """Every row of the optimizer holds at the iterate (FEASIBILITY_TOLERANCE)."""
        return self.max_violation <= FEASIBILITY_TOLERANCE


class _NonFinite(Exception):
    """An SLSQP iterate with a NaN or an inf: nothing follows from it."""


class _Escaped(Exception):
    """An evaluation beyond ESCAPE_RATIO on a velocity or acceleration hull row outside
    the working set."""

    def __init__(self, x: np.ndarray):
        super().__init__()
        self.x = x


class Canceled(Exception):
    """Raised inside the solver's callbacks to stop it."""


@dataclass(frozen=True)
class _Evaluation:
    cost: float
    gradient: np.ndarray
    inequality: np.ndarray
    inequality_jacobian: np.ndarray


@dataclass(frozen=True)
class RowLayout:
    """Where each kind of inequality row lies among the rows of ``evaluate`` and
    ``values``: per sector s its torque rows (sign, point, joint), its variable hull rows
    and its clearance rows, in this order; then the rows of the bounds on a free total
    duration. The one description that evaluation, working sets, the SQP's row margins
    and the reports share."""

    torque: tuple[slice, ...]
    hull: tuple[slice, ...]
    collision: tuple[slice, ...]
    duration_bounds: slice

    @classmethod
    def of(cls, counts, n_bounds: int) -> 'RowLayout':
        """From (torque, hull, clearance) row counts per sector."""
        torque, hull, collision, start = [], [], [], 0
        for n_torque, n_hull, n_collision in counts:
            for rows, n in ((torque, n_torque), (hull, n_hull), (collision, n_collision)):
                rows.append(slice(start, start + n))
                start += n
        return cls(tuple(torque), tuple(hull), tuple(collision),
                   slice(start, start + n_bounds))

    @property
    def size(self) -> int:
        return self.duration_bounds.stop


class _SectorPoints:
    """The normalized times where one sector is evaluated and the basis matrices there.

    Layout of ``s``: the integrand's points (``integrand``) — the quadrature nodes, or,
    for integrands with a current rate, the nodes − δ̃ then the nodes + δ̃
    (``energy.energy_loss``) — then the torque sample points not among them. The torque
    rows are at the nodes (at the nodes + δ̃, 10⁻⁴ of the sector away, where the nodes
    themselves are not evaluated) and at those further points.
    """

    def __init__(self, problem: TrajectoryProblem, quadrature: GaussLegendre,
                 torque_extra: np.ndarray):
        nodes = quadrature.nodes
        n = len(nodes)
        integrand = np.r_[nodes - energy.RATE_STEP, nodes + energy.RATE_STEP] \
            if energy.needs_current_rate(problem.objective) else nodes
        self.torque_extra = np.asarray(torque_extra, dtype=float)
        self.s = np.concatenate([integrand, self.torque_extra])
        self.integrand = slice(0, len(integrand))
        # The last n of the integrand's points: the nodes, or the nodes + δ̃.
        self.torque = len(integrand) - n + np.arange(n + len(torque_extra))
        spline = problem.spline
        self.basis = tuple(spline.evaluation_matrix(self.s, r) for r in range(3))


@dataclass(frozen=True)
class _HullRows:
    """Convex-hull rows g = K vec(z) + offset − [p ≥ 1] T^p ≤ 0 of one sector, p ∈ {0, 1, 2}
    per row (position, velocity, acceleration; ``TrajectoryOptimizer._hull_rows``)."""

    k: np.ndarray
    offset: np.ndarray
    power: np.ndarray

    def subset(self, rows: np.ndarray) -> '_HullRows':
        return _HullRows(self.k[rows], self.offset[rows], self.power[rows])

    def values(self, z: np.ndarray, T: float) -> np.ndarray:
        return self.k @ z.ravel() + self.offset - np.where(self.power > 0, T ** self.power,
                                                           0.0)

    def jacobian(self, T: float, rows=slice(None)) -> np.ndarray:
        """∂g/∂y_s (y_s = (vec z_s, T_s)) of the rows ``rows``."""
        power = self.power[rows]
        d_T = -power * np.where(power > 0, T ** np.maximum(power - 1, 0), 0.0)
        return np.hstack([self.k[rows], d_T[:, None]])


@dataclass(frozen=True)
class _CollisionWindows:
    """The clearance rows of one sector: member m of row ``row[m]`` is pair ``pair[m]`` at
    collision sample ``sample[m]``; members are sorted by row, row r's start at
    ``starts[r]``."""

    sample: np.ndarray
    pair: np.ndarray
    row: np.ndarray
    starts: np.ndarray

    @property
    def n_rows(self) -> int:
        return len(self.starts)

    @classmethod
    def of(cls, n_uniform: int, n_extra: int, strides: np.ndarray) -> '_CollisionWindows':
        """Pair p's uniform samples (every strides[p]-th, and the last) in windows of
        COLLISION_WINDOW; each extra sample (from refinement, after the uniform ones) a
        row of its own for every pair."""
        samples, pairs = [], []
        for p, stride in enumerate(strides):
            uniform = np.unique(np.r_[np.arange(0, n_uniform, stride), n_uniform - 1])
            for chunk in np.array_split(uniform, -(-len(uniform) // COLLISION_WINDOW)):
                samples.append(chunk)
                pairs.append(np.full(len(chunk), p))
            for k in range(n_extra):
                samples.append(np.array([n_uniform + k]))
                pairs.append(np.array([p]))
        sizes = np.array([len(c) for c in samples], dtype=int)
        return cls(np.concatenate(samples) if samples else np.zeros(0, int),
                   np.concatenate(pairs) if pairs else np.zeros(0, int),
                   np.repeat(np.arange(len(sizes)), sizes),
                   np.r_[0, np.cumsum(sizes)[:-1]].astype(int) if len(sizes) else
                   np.zeros(0, int))


class TrajectoryOptimizer:
    """Objective, constraints and their Jacobians of one problem, and the NLopt solve.

    Immutable problem data (basis matrices, quadrature, limits, hull matrices) is built
    once; ``_pin_data`` and the one-entry evaluation cache are the workspace.
    """

    def __init__(self, problem: TrajectoryProblem, torque_extra=None, collision_points=None,
                 geometry: CollisionGeometry | None = None, tolerance: float = SQP_TOLERANCE):
        """``torque_extra``: per sector the torque sample points besides the quadrature
        nodes (default the sector ends); ``collision_points``: per sector (n, extra), the
        clearance rows' samples: n uniform in normalized time (default from the sampling
        bound of ``collision`` at the initial guess's durations), where pair p has a row
        at every stride_p-th one (``CollisionGeometry.strides``), and the normalized times
        ``extra`` (from refinement) where every pair has one; ``geometry``: the problem's
        collision geometry where an earlier optimizer of it built it (refinement);
        ``tolerance``: the SQP's KKT tolerance."""
        self.problem = problem
        self.tolerance = tolerance
        self.layout = problem.layout
        self.robot = problem.robot
        self.quadrature = GaussLegendre(problem.options.quadrature_points)
        n_sectors = problem.n_sectors
        if torque_extra is None:
            # Sector ends: Gauss nodes never reach them, and torque often peaks there.
            torque_extra = [np.array([0.0, 1.0]) if s == 0 else np.array([1.0])
                            for s in range(n_sectors)]
        self.torque_extra = [np.asarray(t, dtype=float) for t in torque_extra]
        self.points = [_SectorPoints(problem, self.quadrature, t) for t in self.torque_extra]
        self.collision = (geometry or CollisionGeometry(self.robot, problem.obstacles)) \
            if problem.checks_collisions else None
        if self.collision is None:
            collision_points = [(0, np.zeros(0)) for _ in range(n_sectors)]
        elif collision_points is None:
            guess = self.layout.initial_guess()
            collision_points = []
            for s in range(n_sectors):
                z, T = self.layout.sector_curve(guess, s)
                collision_points.append((_collision_samples(
                    self.collision, T, problem, _joint_speed_bound(problem, z, T)),
                    np.zeros(0)))
        self.collision_points = [(int(n), np.asarray(extra, dtype=float))
                                 for n, extra in collision_points]
        self._collision_basis, self._collision_index = [], []
        for n, extra in self.collision_points:
            self._collision_basis.append(problem.spline.evaluation_matrix(
                np.concatenate([np.linspace(0.0, 1.0, n), extra]), 0))
            self._collision_index.append(_CollisionWindows.of(
                n, len(extra), self.collision.strides if self.collision is not None
                else np.zeros(0, int)))
        self._distances = [] if self.collision is None else [
            IncrementalDistances(self.collision, windows.sample, windows.pair,
                                 problem.options.collision_margin_m + COLLISION_EXACT_BAND_M)
            for windows in self._collision_index]
        self._pin_data = self.robot.model.createData()
        self._pin_pool = pin.ModelPool(self.robot.model, 1)
        # ε of the energy-loss integrand: the problem's, but for a continuation stage.
        self.smoothing_w = problem.smoothing_w
        self._cache_x = self._values_x = None
        self._values_states = None
        self._dynamics = None
        self._cache = None
        self._check_fixed_durations()
        self._check_waypoint_clearance()
        self.a_eq, self.b_eq, self.a_in, self.b_in = self.layout.duration_constraints()
        self._hull = self._variable_hull_rows(self._hull_rows())
        self.rows = RowLayout.of([(2 * len(p.torque) * self.robot.dof, len(self._hull[s].power),
                                   self._collision_index[s].n_rows)
                                  for s, p in enumerate(self.points)], len(self.b_in))
        # The working set: inequality rows passed to the solver (indices per sector into
        # the torque rows and into the variable hull rows). Rows far from their limit
        # stay out; SLSQP's cost grows with the number of rows.
        self._working_torque = [np.zeros(0, int) for _ in range(n_sectors)]
        self._working_hull = [np.zeros(0, int) for _ in range(n_sectors)]
        self._working_collision = [np.zeros(0, int) for _ in range(n_sectors)]

    def _collision_rows(self, s: int, z: np.ndarray, rows: np.ndarray):
        """Every clearance row of sector s and ∂/∂y_s of rows ``rows`` (sorted).

        Row r covers the samples k of one pair in one window (``_CollisionWindows``):

            c_r = (m − softmin_k d_k) / scale,
            softmin_k d_k = d_min − σ log Σ_k exp(−(d_k − d_min)/σ)  ≤  min_k d_k,

        σ = COLLISION_SOFTMIN_M, so c_r ≤ 0 keeps every sample of the window at least m
        apart, and softmin ≥ min − σ log W: a row per window instead of per sample, for
        the same sampling bound. With the weights w_k = exp(−(d_k − d_min)/σ) / Σ,

            ∂c_r/∂z[i, j] = −Σ_k w_k (∂d_k/∂q_j) A₀[k, i] / scale,   ∂c_r/∂T = 0

        (a position at a fixed normalized time does not depend on T); samples with
        w_k < COLLISION_WEIGHT_FLOOR are left out of the sum."""
        basis = self._collision_basis[s]
        q = basis @ z
        windows = self._collision_index[s]
        member_d = self._distances[s](q)
        d_min = np.minimum.reduceat(member_d, windows.starts)
        excess = np.exp(-(member_d - d_min[windows.row]) / COLLISION_SOFTMIN_M)
        total = np.add.reduceat(excess, windows.starts)
        soft = d_min - COLLISION_SOFTMIN_M * np.log(total)
        margin = self.problem.options.collision_margin_m
        value = (margin - soft) / COLLISION_ROW_SCALE_M
        if not len(rows):
            return value, np.zeros((0, z.size + 1))
        weight = excess / total[windows.row]
        take = np.flatnonzero(np.isin(windows.row, rows) &
                              (weight >= COLLISION_WEIGHT_FLOOR))
        sample, pair = windows.sample[take], windows.pair[take]
        grad = self.collision.jacobian(q, sample, pair) * \
            (-weight[take] / COLLISION_ROW_SCALE_M)[:, None]
        d_z = np.zeros((len(rows), basis.shape[1], z.shape[1]))
        np.add.at(d_z, np.searchsorted(rows, windows.row[take]),
                  np.einsum('rj,rk->rkj', grad, basis[sample]))
        return value, np.hstack([d_z.reshape(len(rows), z.size), np.zeros((len(rows), 1))])

    # --- constraints on control points (convex hull) ----------------------------------

    def _hull_rows(self) -> _HullRows:
        """The hull rows of a sector: g = K vec(z) + offset − [p ≥ 1] T^p, p ∈ {0, 1, 2}
        per row."""
        spline, limits, dof = self.problem.spline, self.robot.limits, self.robot.dof
        eye = np.eye(dof)
        half_range = (limits.position_max - limits.position_min) / 2.0
        blocks, offsets, powers = [], [], []
        refinement = self.problem.options.hull_refinement
        for r, scale, power in ((0, half_range, 0), (1, limits.velocity, 1),
                                (2, limits.acceleration, 2)):
            # q̃'' is piecewise linear: its control points are its values at the knots, so
            # its hull is exact already.
            control = spline.hull_matrix(r, refinement if r < 2 else 1)
            hull = np.kron(control, eye) / np.tile(scale, len(control))[:, None]
            n_rows = hull.shape[0]
            if r == 0:
                upper = -np.tile(limits.position_max / half_range, n_rows // dof)
                lower = np.tile(limits.position_min / half_range, n_rows // dof)
            else:
                upper = lower = np.zeros(n_rows)
            blocks += [hull, -hull]
            offsets += [upper, lower]
            powers += [np.full(n_rows, power)] * 2
        return _HullRows(np.vstack(blocks), np.concatenate(offsets), np.concatenate(powers))

    def _check_fixed_durations(self):
        """A fixed-duration sector from rest to rest cannot be faster than the bang-bang
        profile of the velocity and acceleration limits."""
        waypoints = self.problem.waypoints
        for s, fixed in enumerate(self.layout.fixed_duration):
            ends = waypoints[s], waypoints[s + 1]
            at_rest = all(wp.position is not None and wp.velocity is not None and
                          wp.acceleration is not None and not wp.velocity.any() and
                          not wp.acceleration.any() for wp in ends)
            if fixed is not None and at_rest:
                shortest = rest_to_rest_time(self.robot, ends[0].position, ends[1].position)
                if fixed < shortest:
                    raise _Infeasible(
                        f'sector {s} (waypoints {s}→{s + 1}) lasts {fixed:.4g} s; the velocity '
                        f'and acceleration limits need at least {shortest:.4g} s')

    def _check_waypoint_clearance(self):
        """A given waypoint position closer than the margin admits no plan."""
        if self.collision is None:
            return
        margin = self.problem.options.collision_margin_m
        for w, wp in enumerate(self.problem.waypoints):
            if wp.position is None:
                continue
            d = self.collision.distance_values(wp.position[None])[0]
            p = int(np.argmin(d))
            if d[p] < margin - CLEARANCE_TOLERANCE_M:
                a, b = self.collision.names[p]
                raise _Infeasible(f'waypoints[{w}].position: {a} and {b} are {d[p]:.4g} m '
                                  f'apart, closer than the collision margin {margin:g} m')

    def _variable_hull_rows(self, hull: _HullRows) -> list[_HullRows]:
        """Per sector the hull rows that depend on x. The others are constants (only given
        boundary conditions and fixed durations enter them) and must already hold.

        Row g = K vec(z) + offset − T^p depends on x where K has an entry in a column of
        y_s = (vec z_s, T_s) that ∂y_s/∂x (at a perturbed initial guess, so that no
        coupling vanishes by accident) reaches, or where p ≥ 1 and T_s is reached."""
        rng = np.random.default_rng(0)
        x0 = self.layout.initial_guess()
        probe = x0 + 0.1 * rng.standard_normal(x0.size)
        lower, upper = self.layout.bounds()
        probe = np.clip(probe, lower, upper)
        out = []
        for s in range(self.problem.n_sectors):
            _, _, jac_y = self.layout.sector_state(probe, s)
            reached = np.any(jac_y != 0.0, axis=1)
            variable = np.any(hull.k[:, reached[:-1]] != 0.0, axis=1) | \
                ((hull.power > 0) & reached[-1])
            z0, T0 = self.layout.sector_curve(x0, s)
            constant_values = hull.subset(~variable).values(z0, T0)
            if constant_values.size and constant_values.max() > CONSTRAINT_TOLERANCE:
                raise _Infeasible(
                    f'sector {s} (waypoints {s}→{s + 1}): the given boundary conditions and '
                    f'duration {T0:.4g} s violate the velocity or acceleration limits')
            out.append(hull.subset(variable))
        return out

    def within_hull(self, x: np.ndarray) -> np.ndarray:
        """x moved by the shortest step (``qp.least_change``) after which every hull row
        holds at x's durations, within the bounds and the time equalities; x itself where
        the rows already hold (to CONSTRAINT_TOLERANCE) or no such step exists.

        At given durations the hull rows g = K vec z + offset − T^p are linear in the
        other variables, so the step is one QP. A start from another spline breaks them:
        the least-squares fit of ``DecisionLayout.warm_start`` onto the next rung's knots
        (not nested in the last rung's) overshoots where the plan rides its acceleration
        limits, by 10–30 % of a limit on P5 and P6; the SQP took dozens of short steps
        to regain the rows."""
        layout = self.layout
        values, jacobians = [], []
        for s in range(self.problem.n_sectors):
            z, T, jac_y = layout.sector_state(x, s)
            values.append(self._hull[s].values(z, T))
            jacobians.append(self._hull[s].jacobian(T) @ jac_y)
        g = np.concatenate(values)
        if not g.size or g.max() <= CONSTRAINT_TOLERANCE:
            return x
        held = np.setdiff1d(np.arange(layout.size),
                            [i for i in layout.duration if i is not None])
        lower, upper = layout.bounds()
        step = qp.least_change(np.vstack(jacobians)[:, held], -g, lower[held] - x[held],
                               upper[held] - x[held], self.a_eq[:, held],
                               self.b_eq - self.a_eq @ x)
        if step is None:
            return x
        out = x.copy()
        out[held] += step
        return out

    # --- one evaluation: objective, gradient, inequalities, Jacobian ------------------

    def values(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """(objective, every inequality row) at x, without derivatives: τ by RNEA alone;
        what a line search needs. Keeps the states q, q̇, q̈ and τ of every sector's
        points, and the integrand with its partial derivatives, for ``evaluate`` at the
        same x."""
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache.cost, self._cache.inequality
        if self._values_x is not None and np.array_equal(x, self._values_x):
            return self._values
        robot, layout = self.problem.robot, self.layout
        cost, rows, states = 0.0, [], []
        for s, points in enumerate(self.points):
            z, T = layout.sector_curve(x, s)
            a0, a1, a2 = points.basis
            q, qd, qdd = a0 @ z, a1 @ z / T, a2 @ z / T ** 2
            tau = inverse_dynamics(self._pin_pool, q, qd, qdd)
            if self.problem.objective is Objective.TIME:
                integrand = None
                cost += T
            else:
                integrand = self._integrand(points, T, tau, qd, qdd)
                cost += T * self.quadrature.weights @ integrand.value
            states.append((q, qd, qdd, tau, integrand))
            ratio = (tau[points.torque] / robot.limits.torque).ravel()
            rows += [ratio - 1.0, -ratio - 1.0]
            rows.append(self._hull[s].values(z, T))
            if self.collision is not None:
                rows.append(self._collision_rows(s, z, np.zeros(0, int))[0])
        if len(self.b_in):
            rows.append(self.a_in @ x - self.b_in)
        self._values_x, self._values = x.copy(), (cost, np.concatenate(rows))
        self._values_states = states
        return self._values

    def evaluate(self, x: np.ndarray) -> _Evaluation:
        """Objective, gradient, every inequality row, and the Jacobian of the rows in the
        working set, at x: ``values`` (at a line search's accepted point, already known)
        and the derivatives from its states."""
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache
        cost, inequality = self.values(x)
        dynamics = []
        problem, robot, layout = self.problem, self.robot, self.layout
        tau_max = robot.limits.torque
        dof = robot.dof
        gradient = np.zeros(layout.size)
        jacobians = []
        for s, points in enumerate(self.points):
            z, T, jac_y = layout.sector_state(x, s)
            q, qd, qdd, tau, integrand = self._values_states[s]
            dyn = inverse_dynamics_derivatives(robot.model, self._pin_data, q, qd, qdd, tau)
            dynamics.append(dyn)
            if problem.objective is Objective.TIME:
                gradient += jac_y[-1]
            else:
                gradient += self._integral(points, T, q, qd, qdd, dyn, integrand)[0] @ jac_y

            # Torque limits at the torque sample points: ±τ/τ_max − 1 ≤ 0, rows ordered
            # (sign, point, joint).
            idx = points.torque
            working = self._working_torque[s]
            if working.size:
                point = working // dof % len(idx)
                joint = working % dof
                sign = np.where(working < len(idx) * dof, 1.0, -1.0)[:, None]
                # At the points of the working rows, on the variables y_s depends on.
                at, row_point = np.unique(idx[point], return_inverse=True)
                reached = layout.sector_columns(s)
                jac = np.zeros((len(working), layout.size))
                jac[:, reached] = torque_jacobian(dyn.at(at), state_jacobian(
                    tuple(a[at] for a in points.basis), z, T,
                    jac_y[:, reached]))[row_point, joint]
                jacobians.append(sign * jac / tau_max[joint][:, None])

            if self._working_hull[s].size:
                jacobians.append(self._hull[s].jacobian(T, self._working_hull[s]) @ jac_y)

            if self._working_collision[s].size:
                jac_clearance = self._collision_rows(s, z, self._working_collision[s])[1]
                jacobians.append(jac_clearance @ jac_y)

        if len(self.b_in):
            jacobians.append(self.a_in)
        result = _Evaluation(cost, gradient, inequality,
                             np.vstack(jacobians) if jacobians else np.zeros((0, layout.size)))
        self._cache_x, self._cache, self._dynamics = x.copy(), result, dynamics
        return result

    def _integral(self, points, T, q, qd, qdd, dyn, e: energy.IntegrandValue):
        """The derivatives of one sector's J_s = T Σ_k w_k Ẽ(s_k) (its value is
        ``values``', as is the integrand ``e`` with its partial derivatives): ∂J_s/∂y_s
        (y_s = (vec z_s, T_s)), and ∂J_s/∂τ at every evaluation point, shape (N, dof)."""
        weights = self.quadrature.weights
        a0, a1, a2 = points.basis
        integrand = points.integrand
        # Sensitivities of J_s to τ, q̇, q̈ at every evaluation point; a node's weight
        # applies to each of the integrand's points it has.
        w = np.tile(T * weights, len(e.d_tau) // len(weights))[:, None]
        d_tau = np.zeros_like(q)
        d_tau[integrand] = w * e.d_tau
        g_q, g_v, g_a = dyn.pullback(d_tau)
        if e.d_qd is not None:
            g_v[integrand] += w * e.d_qd
            g_a[integrand] += w * e.d_qdd
        d_z = a0.T @ g_q + a1.T @ g_v / T + a2.T @ g_a / T ** 2
        d_T = weights @ e.value - (np.sum(g_v * qd) + 2.0 * np.sum(g_a * qdd)) / T
        if e.d_duration is not None:
            d_T += T * weights @ e.d_duration
        return np.concatenate([d_z.ravel(), [d_T]]), d_tau

    def _integrand(self, points, T, tau, qd, qdd) -> energy.IntegrandValue:
        """Ẽ at the quadrature nodes of one sector (and its partial derivatives), from τ,
        q̇, q̈ at every evaluation point of ``points``."""
        integrand = points.integrand
        if self.problem.objective is Objective.EFFORT:
            return energy.effort(tau[integrand])
        return energy.energy_loss(
            self.robot.motors, tau[integrand], qd[integrand], qdd[integrand], T,
            shared_bus=self.problem.objective is Objective.ENERGY_LOSS_SHARED_BUS,
            smoothing=self.smoothing_w)

    def parameter_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Partial derivatives at fixed x with respect to the problem's parameters
        p = (q_0, …, q_{W−1}, g): the waypoint positions (through the boundary rows of
        the z_s they enter) and gravity in the base frame (through τ, ``gravity_jacobian``).

        Returns ∂J/∂p, shape (W·dof + 3,), and ∂c/∂p of every row c of
        ``evaluate(x).inequality``, shape (n_rows, W·dof + 3): what the envelope theorem
        needs for a change of the problem's data, ∂L/∂p = ∂J/∂p + λᵀ ∂c/∂p
        (``base_placement``).
        """
        robot, layout, dof = self.robot, self.layout, self.robot.dof
        n_p = (self.problem.n_sectors + 1) * dof + 3
        m = layout.n_reduced
        ends = np.r_[0:dof, (m - 1) * dof:m * dof]      # q_s and q_{s+1} within y_s
        cost_gradient = np.zeros(n_p)
        rows = []
        for s, points in enumerate(self.points):
            z, T = layout.sector_curve(x, s)
            a0, a1, a2 = points.basis
            q, qd, qdd = a0 @ z, a1 @ z / T, a2 @ z / T ** 2
            dyn = inverse_dynamics_derivatives(robot.model, self._pin_data, q, qd, qdd,
                                               inverse_dynamics(self._pin_pool, q, qd, qdd))
            d_tau_dg = gravity_jacobian(robot.model, self._pin_data, q)
            columns = np.r_[s * dof:(s + 2) * dof, n_p - 3:n_p]
            if self.problem.objective is not Objective.TIME:
                d_y, d_tau = self._integral(points, T, q, qd, qdd, dyn,
                                            self._integrand(points, T, dyn.tau, qd, qdd))
                cost_gradient[columns] += np.concatenate(
                    [d_y[ends], np.einsum('ni,nik->k', d_tau, d_tau_dg)])
            idx = points.torque
            point = np.repeat(np.arange(len(idx)), dof)
            joint = np.tile(np.arange(dof), len(idx))
            by_y = torque_jacobian(dyn.at(idx), state_jacobian(
                tuple(a[idx] for a in points.basis), z, T, np.eye(m * dof + 1)))
            torque = np.hstack([
                by_y[point, joint][:, ends],
                d_tau_dg[idx[point], joint]]) / robot.limits.torque[joint][:, None]
            jac_hull = self._hull[s].jacobian(T)
            hull = np.hstack([jac_hull[:, ends], np.zeros((len(jac_hull), 3))])
            blocks = [torque, -torque, hull]
            if self.collision is not None:
                # Obstacles are fixed in the base frame here: a moving base carries them
                # along (the clearance does not enter the base-placement gradient).
                _, jac_clearance = self._collision_rows(
                    s, z, np.arange(self._collision_index[s].n_rows))
                blocks.append(np.hstack([jac_clearance[:, ends],
                                         np.zeros((len(jac_clearance), 3))]))
            for block in blocks:
                full = np.zeros((len(block), n_p))
                full[:, columns] = block
                rows.append(full)
        rows.append(np.zeros((len(self.b_in), n_p)))
        return cost_gradient, np.vstack(rows)

    def _row_ratios(self, inequality: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Every inequality row as ratio − 1 (≤ 0 within the limit): the velocity and
        acceleration hull rows are divided by T and T², the others already are ratios
        (the clearance rows: scaled distances)."""
        out = inequality.copy()
        for s, rows in enumerate(self.rows.hull):
            power = self._hull[s].power
            out[rows] /= np.where(power > 0, self.layout.sector_duration(x, s) ** power, 1.0)
        return out

    def _clearance_violation(self, x: np.ndarray) -> float:
        """max(m − d) over the clearance rows at x [m] (−inf without them)."""
        inequality = self.values(x)[1]
        return max((float(inequality[rows].max()) * COLLISION_ROW_SCALE_M
                    for rows in self.rows.collision if rows.stop > rows.start),
                   default=-np.inf)

    def set_working_set(self, x: np.ndarray, margin: float,
                        hull_margin: float | None = None,
                        collision_band_m: float | None = None) -> bool:
        """Put every row whose ratio at x exceeds 1 − margin (1 − hull_margin for the hull
        rows, default the same; clearance rows closer than margin + collision_band_m,
        default margin × COLLISION_ROW_SCALE_M) into the working set; rows already in it
        stay. Returns whether the set grew."""
        hull_margin = margin if hull_margin is None else hull_margin
        band = margin * COLLISION_ROW_SCALE_M if collision_band_m is None else collision_band_m
        self._cache_x = self._values_x = None
        ratios = self._row_ratios(self.values(x)[1], x)
        grew = False
        for s in range(self.problem.n_sectors):
            torque = np.flatnonzero(ratios[self.rows.torque[s]] > -margin)
            # Position rows are rarely active and many: they take the torque rows' margin.
            hull_margins = np.where(self._hull[s].power > 0, hull_margin,
                                    margin)
            hull = np.flatnonzero(ratios[self.rows.hull[s]] > -hull_margins)
            clearance = np.flatnonzero(ratios[self.rows.collision[s]] >
                                       -band / COLLISION_ROW_SCALE_M)
            for working, new in ((self._working_torque, torque), (self._working_hull, hull),
                                 (self._working_collision, clearance)):
                union = np.union1d(working[s], new)
                grew |= len(union) > len(working[s])
                working[s] = union
        self._cache_x = None
        return grew

    def set_rows(self, rows: np.ndarray) -> np.ndarray:
        """Make the working set exactly ``rows`` (a mask over every inequality row) and the
        duration-bound rows; returns that mask."""
        rows = np.array(rows, dtype=bool)
        rows[self.rows.duration_bounds] = True
        for s in range(self.problem.n_sectors):
            self._working_torque[s] = np.flatnonzero(rows[self.rows.torque[s]])
            self._working_hull[s] = np.flatnonzero(rows[self.rows.hull[s]])
            self._working_collision[s] = np.flatnonzero(rows[self.rows.collision[s]])
        self._cache_x = None
        return rows

    def _row_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """Boolean masks over all inequality rows: (the working set, the velocity and
        acceleration hull rows)."""
        working, hulls = np.zeros(self.rows.size, bool), np.zeros(self.rows.size, bool)
        for s in range(self.problem.n_sectors):
            for rows, members in ((self.rows.torque[s], self._working_torque[s]),
                                  (self.rows.hull[s], self._working_hull[s]),
                                  (self.rows.collision[s], self._working_collision[s])):
                working[rows.start + members] = True
            hulls[self.rows.hull[s]] = self._hull[s].power > 0
        working[self.rows.duration_bounds] = True
        return working, hulls

    def max_violation(self, x: np.ndarray) -> float:
        """Largest violation over every inequality row (not only the working set) and the
        equalities, in the rows' scaled units."""
        return max(self.violations(x))

    def violations(self, x: np.ndarray, rows: np.ndarray | None = None) -> tuple[float, float]:
        """(largest violation of an inequality row, of an equality), scaled units;
        ``rows``: every inequality row at x (``values(x)[1]``) where the caller has them."""
        rows = self.values(x)[1] if rows is None else rows
        inequality = max(float(rows.max(initial=0.0)), 0.0)
        equality = float(np.abs(self.a_eq @ x - self.b_eq).max()) if len(self.b_eq) else 0.0
        return inequality, equality

    def curvature(self, x: np.ndarray, switching: bool = True) -> np.ndarray:
        """The Gauss–Newton part of ∇²J at x (``curvature.gauss_newton``; ``switching``:
        with the terms of σ at the switches of energy loss, the SQP's model; without, the
        copper loss alone, SLSQP's preconditioner)."""
        self.evaluate(x)
        return curvature.gauss_newton(self.problem, self.points, self.quadrature,
                                      self.layout, x, self.smoothing_w, self._dynamics,
                                      switching)

    # --- the solve ---------------------------------------------------------------------

    def solve(self, x0: np.ndarray, deadline: float, *, feedback=None, cancel=None,
              counter=None, cold: bool = True) -> tuple[np.ndarray | None, str]:
        """The solver of ``options.solver`` (``sqp``, or NLopt's SLSQP) from x0 until
        convergence or ``deadline`` (time.monotonic()).

        The SQP (``_solve_sqp``) sees every row; ``cold``: x0 is no solution of a
        neighbouring problem (it starts with a continuation stage). A minimum-time solve
        goes on from the SQP's point with SLSQP (``DURATION_F_TOLERANCE``).

        For SLSQP the working set starts with the rows within WORKING_MARGIN (the velocity
        and acceleration hull rows: WORKING_MARGIN_HULL) of their limit at x0. A run that
        reaches a point more than ESCAPE_RATIO beyond one of those outside the set stops
        there; the rows near their limit at that point join, and the next run starts
        from the run's last evaluation before it. Whenever a run ends with a row outside
        the set violated, those near their limit join and the solve resumes from there;
        from the best feasible point (or the run's own start, where the clearances held)
        instead when the run ended with a pair more than COLLISION_RESTART_M inside the
        collision margin.

        Returns the cheapest point seen (at any evaluation, x0 included) that satisfies
        every row; where none does, the cheapest within NEAR_FEASIBLE_TOLERANCE (None if
        neither); and the stopping reason.
        """
        lower, upper = self.layout.bounds()
        x = np.clip(x0, lower, upper)
        counter = counter if counter is not None else [0]
        # A feasible start (e.g. a time-scaled neighbouring solution) is a result in
        # itself: a solve that runs out of time in infeasible iterates returns it.
        best = _Incumbent()
        best.offer(self, x)
        if self.problem.options.solver == 'sqp':
            candidate, reason = self._solve_sqp(x, deadline, feedback, cancel, counter, best,
                                                cold)
            if candidate is not None:
                best.offer(self, candidate)
            if self.problem.objective is not Objective.TIME or best.x is None or \
                    reason in _NO_FURTHER:
                return best.x, reason
            # Minimum time: SLSQP ends it from the SQP's point (DURATION_F_TOLERANCE).
            x = best.x
        self.set_working_set(x, WORKING_MARGIN,
                             WORKING_MARGIN_HULL.get(self.problem.objective, np.inf),
                             COLLISION_WORKING_BAND_M)
        reason = 'not started'
        while True:
            start = x
            candidate, reason, escaped = self._solve_working_set(
                x, deadline, feedback, cancel, counter, best)
            if candidate is not None:
                best.offer(self, candidate)
                x = candidate
            if escaped is not None:
                # Every escape brings in the row that escaped: at most one per row.
                self.set_working_set(escaped, GROWTH_MARGIN,
                                     collision_band_m=COLLISION_GROWTH_BAND_M)
                continue
            if candidate is None or reason in _NO_FURTHER or \
                    not self.set_working_set(x, GROWTH_MARGIN,
                                             collision_band_m=COLLISION_GROWTH_BAND_M):
                return best.x, reason
            if self._clearance_violation(x) > COLLISION_RESTART_M:
                # SLSQP rarely finds its way out from deep inside another body: resume
                # from the best feasible point, or from this run's start where the
                # clearances held, with the rows that just joined.
                if best.feasible is not None:
                    x = best.feasible[1]
                elif self._clearance_violation(start) <= 0.0:
                    x = start

    def _solve_sqp(self, x0, deadline, feedback, cancel, counter, best, cold):
        """The SQP (``sqp``) from x0 on every row, every evaluated point offered to
        ``best``. Returns (x, why it stopped).

        From a cold start, for energy loss, the SQP first converges to a looser tolerance
        on the integrand smoothed with ε = CONTINUATION_SMOOTHING_W (where the problem's
        own ε is smaller), and goes on from there with the problem's ε: the power's
        switches between drawing and regenerating are then already near where they end,
        and the stiff curvature of σ at the switches does not hold back the early
        steps."""
        started = time.monotonic()

        def callback(point):
            if cancel is not None and cancel():
                raise sqp.Stopped('canceled')
            counter[0] += 1
            best.offer(self, point.x, (point.f, point.c))
            if feedback is not None:
                feedback(Progress(counter[0], point.f, self.max_violation(point.x),
                                  time.monotonic() - started, point.x.copy()))

        nlp = _Nlp(self)
        x = x0
        epsilon = self.problem.smoothing_w
        stages = [(epsilon, sqp.Options(
            tolerance=self.tolerance, f_tolerance=DURATION_F_TOLERANCE,
            stall_iterations=DURATION_STALL_ITERATIONS)
            if self.problem.objective is Objective.TIME else
            sqp.Options(tolerance=self.tolerance))]
        if cold and epsilon < CONTINUATION_SMOOTHING_W and self.problem.objective in (
                Objective.ENERGY_LOSS, Objective.ENERGY_LOSS_SHARED_BUS):
            stages.insert(0, (CONTINUATION_SMOOTHING_W, sqp.Options(
                tolerance=CONTINUATION_TOLERANCE,
                feasibility_tolerance=CONTINUATION_FEASIBILITY)))
        result = None
        try:
            for smoothing, options in stages:
                self.smoothing_w = smoothing
                self._cache_x = self._values_x = None
                with np.errstate(over='ignore', invalid='ignore'):
                    result = sqp.minimize(nlp, x, options,
                                          deadline=deadline, callback=callback)
                x = result.x
                if result.termination in ('time budget reached', 'stopped'):
                    break
        finally:
            self.smoothing_w = epsilon
            self._cache_x = self._values_x = None
        if result.termination == 'stopped':
            return x, 'canceled'
        if not np.all(np.isfinite(x)):
            return None, 'solver failure (an iterate with a NaN or an inf)'
        return x, result.termination

    def _solve_working_set(self, x0, deadline, feedback, cancel, counter, best):
        """One SLSQP run on the working set (every evaluated point offered to ``best``),
        in preconditioned variables
        x = x₀ + S y with Sᵀ H S = I for the Gauss–Newton Hessian H at x₀, so that the
        solver's initial quasi-Newton model (the identity) is already close to the
        curvature of the problem. Box bounds would not survive the change of variables;
        those of positions and derivatives are implied by the hull rows, and the
        bounds on free durations become rows of their own.

        Returns (x, why it stopped, the evaluated point beyond ESCAPE_RATIO on a
        velocity or acceleration hull row outside the set, or None); after an escape, x
        is the last evaluation before it (x₀ if there was none)."""
        layout = self.layout
        scale = max(abs(self.evaluate(x0).cost), 1e-9)
        transform = np.eye(len(x0))     # a linear objective has no curvature to match
        if self.problem.objective is not Objective.TIME:
            hessian = self.curvature(x0, switching=False) / scale
            hessian += (1e-9 * np.trace(hessian) / len(x0) + 1e-12) * np.eye(len(x0))
            try:
                factor = np.linalg.inv(np.linalg.cholesky(hessian)).T
            except np.linalg.LinAlgError:
                factor = None
            if factor is not None and np.all(np.isfinite(factor)):
                transform = factor
            else:
                # Not positive definite in floating point (far from any solution, e.g. a
                # warm start with extreme durations): solve without preconditioning.
                log.debug('Gauss-Newton Hessian not positive definite; unpreconditioned')
        mask, hull = self._row_masks()
        outside = hull & ~mask
        durations = [i for i in layout.duration if i is not None]
        bound_rows = np.vstack([-transform[durations], transform[durations]])
        bound_offsets = np.concatenate([MIN_SECTOR_DURATION_S - x0[durations],
                                        x0[durations] - MAX_SECTOR_DURATION_S])
        started = time.monotonic()
        last = {'x': None}

        def to_x(y):
            return x0 + transform @ y

        def objective(y, grad):
            if cancel is not None and cancel():
                raise Canceled()
            x = to_x(y)
            if not np.all(np.isfinite(x)):
                raise _NonFinite()
            # A step far outside the hull rows may overflow (T² q̈ of a huge T): SLSQP
            # backtracks from an inf or NaN objective, and such a point is never the
            # incumbent.
            with np.errstate(over='ignore', invalid='ignore'):
                ev = self.evaluate(x)
                counter[0] += 1
                best.offer(self, x)
                escaped = outside.any() and \
                    np.any(self._row_ratios(ev.inequality, x)[outside] > ESCAPE_RATIO)
            if feedback is not None:
                feedback(Progress(counter[0], ev.cost, self.max_violation(x),
                                  time.monotonic() - started, x.copy()))
            if escaped:
                raise _Escaped(x)
            if np.isfinite(ev.cost):
                last['x'] = x
            if grad.size:
                grad[:] = transform.T @ ev.gradient / scale
            return ev.cost / scale

        def inequalities(result, y, grad):
            with np.errstate(over='ignore', invalid='ignore'):
                ev = self.evaluate(to_x(y))
            result[:] = np.concatenate([ev.inequality[mask], bound_rows @ y + bound_offsets])
            if grad.size:
                grad[:] = np.vstack([ev.inequality_jacobian @ transform, bound_rows])

        def equalities(result, y, grad):
            result[:] = self.a_eq @ to_x(y) - self.b_eq
            if grad.size:
                grad[:] = self.a_eq @ transform

        opt = nlopt.opt(nlopt.LD_SLSQP, layout.size)
        opt.set_min_objective(objective)
        n_rows = int(mask.sum()) + len(bound_offsets)
        if n_rows:
            opt.add_inequality_mconstraint(inequalities, np.full(n_rows, CONSTRAINT_TOLERANCE))
        if len(self.b_eq):
            opt.add_equality_mconstraint(equalities, np.full(len(self.b_eq), 1e-10))
        opt.set_ftol_rel(FTOL_REL)
        opt.set_xtol_rel(XTOL_REL)
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None, 'time budget reached', None
        opt.set_maxtime(remaining)
        try:
            x = to_x(opt.optimize(np.zeros(layout.size)))
            if not np.all(np.isfinite(x)):
                raise _NonFinite()
            return x, _RESULT_NAMES.get(opt.last_optimize_result(), 'stopped'), None
        except nlopt.RoundoffLimited:
            return last['x'], 'roundoff-limited', None
        except Canceled:
            return last['x'], 'canceled', None
        except _Escaped as escape:
            return (x0 if last['x'] is None else last['x']), 'escaped the working set', escape.x
        except _NonFinite:
            return last['x'], 'solver failure (an iterate with a NaN or an inf)', None
        except Exception as error:   # NLopt's failure types do not share a base class
            return last['x'], f'solver failure ({type(error).__name__}: {error})', None


class _Nlp:
    """The optimizer's problem as ``sqp.Nlp``: every inequality row, box bounds and time
    equalities of the layout; Jacobians of the rows the SQP asks for only."""

    def __init__(self, optimizer: TrajectoryOptimizer):
        self.optimizer = optimizer
        self.size = optimizer.layout.size
        self.lower, self.upper = optimizer.layout.bounds()
        self.a_eq, self.b_eq = optimizer.a_eq, optimizer.b_eq

    def values(self, x):
        return self.optimizer.values(x)

    def derivatives(self, x, rows):
        # The working set is the rows and the duration bounds; the Jacobian is of the rows.
        working = self.optimizer.set_rows(rows)
        ev = self.optimizer.evaluate(x)
        return ev.gradient, ev.inequality_jacobian[rows[working]]

    def curvature(self, x):
        return self.optimizer.curvature(x)

    def margins(self, x, c):
        return self.optimizer._row_ratios(c, x)


_RESULT_NAMES = {
    nlopt.SUCCESS: 'converged',
    nlopt.STOPVAL_REACHED: 'objective reached the stop value',
    nlopt.FTOL_REACHED: 'converged (relative change of the objective below tolerance)',
    nlopt.XTOL_REACHED: 'converged (relative step below tolerance)',
    nlopt.MAXEVAL_REACHED: 'evaluation limit reached',
    nlopt.MAXTIME_REACHED: 'time budget reached',
}


@dataclass
class _Incumbent:
    """The cheapest points a solve has seen: (cost, x) satisfying every row
    (``feasible``), and within NEAR_FEASIBLE_TOLERANCE of them (``near``)."""

    feasible: tuple | None = None
    near: tuple | None = None

    def offer(self, optimizer: 'TrajectoryOptimizer', x: np.ndarray,
              values: tuple[float, np.ndarray] | None = None) -> None:
        """Keep x if it is cheaper than the incumbent of its tier (written so that a
        point with a NaN, e.g. an iterate after an overflow, is in no tier); ``values``:
        ``optimizer.values(x)`` where the caller has them."""
        cost, rows = optimizer.values(x) if values is None else values
        inequality, equality = optimizer.violations(x, rows)
        if not (equality <= FEASIBILITY_TOLERANCE and inequality <= NEAR_FEASIBLE_TOLERANCE
                and np.isfinite(cost) and np.all(np.isfinite(x))):
            return
        tier = 'feasible' if inequality <= FEASIBILITY_TOLERANCE else 'near'
        if getattr(self, tier) is None or cost < getattr(self, tier)[0]:
            setattr(self, tier, (cost, x.copy()))

    @property
    def x(self) -> np.ndarray | None:
        chosen = self.feasible or self.near
        return None if chosen is None else chosen[1]


class _Infeasible(Exception):
    """A problem that no trajectory can satisfy, detected before the solve."""


def plan(problem: TrajectoryProblem, *, initial=None,
         feedback: Callable[[Progress], None] | None = None,
         cancel: Callable[[], bool] | None = None, start: int | None = None) -> PlanResult:
    """Solve an energy-optimal point-to-point problem (``_plan``, whose arguments and
    result these are), refined where ``options.max_interior_control_points`` asks
    (``resolution.refined``; the refined rungs report no iterates to ``feedback``), with
    the BLAS of numpy held to one thread: the matrices of a plan
    are small (at most a few thousand rows by a hundred columns), so that threads cost
    more than they save, and on a loaded machine a thread that waits for a core stalls
    every product; each solver process of the product has a core of its own."""
    with _THREADPOOLS.limit(limits=1, user_api='blas'):
        started = time.monotonic()
        first = _plan(problem, initial=initial, feedback=feedback, cancel=cancel,
                      start=start)

        def relayed(progress: Progress) -> None:     # another layout: no iterate
            feedback(dataclasses.replace(progress, x=None))

        return resolution.refined(
            problem, first, lambda rung, x: _plan(rung, initial=x,
                                                  feedback=relayed if feedback else None,
                                                  cancel=cancel), started)


_THREADPOOLS = ThreadpoolController()


def independent_starts(problem: TrajectoryProblem, initial=None) -> int:
    """The number of starts ``plan(problem, initial=initial)`` tries where none depends on
    another's solve, so that each can be planned alone (``start``); 0 where one does: the
    held-duration starts of a problem with free durations (``starts.held_durations``) are
    solves, and the starts after them perturb the first."""
    if initial is None:
        held = starts.held_durations(problem, problem.layout.initial_guess())
        return problem.options.starts if held is None else 0
    if isinstance(initial, np.ndarray) and initial.ndim == 1:
        return problem.options.starts
    return max(problem.options.starts, len(initial))


def _plan(problem: TrajectoryProblem, *, initial=None,
          feedback: Callable[[Progress], None] | None = None,
          cancel: Callable[[], bool] | None = None, start: int | None = None) -> PlanResult:
    """Solve an energy-optimal point-to-point problem.

    Args:
        problem: The validated problem.
        initial: A decision vector to start from (e.g. ``DecisionLayout.warm_start`` of a
            neighbouring problem's solution), or a list of them, each tried while the
            budget lasts, where None stands for ``DecisionLayout.initial_guess`` solved
            as a cold start (for energy loss with the continuation stage of
            ``TrajectoryOptimizer._solve_sqp``); by default the plans of the same problem
            with the durations held of ``DecisionLayout.initial_guess`` and, up to
            ``options.starts``, of that guess stretched in one free sector after
            another, where any is free (``_held_durations_starts``), else that guess.
            Further starts up to ``options.starts`` perturb the first
            (``starts.perturbed``). A given start that breaks the hull rows is moved
            onto them first (``TrajectoryOptimizer.within_hull``). Where the solve
            from a given start finds nothing acceptable, the start itself is, if it
            passes the independent check: the optimizer's own rows may find a
            neighbouring problem's solution just outside (on this problem's collision
            samples) that keeps the margin.
        feedback: Called after every objective evaluation.
        cancel: Polled at every evaluation; returning True stops the solve.
        start: Plan from this start alone (its index among those tried without it),
            where ``independent_starts`` says none depends on another's solve; a solver
            pool so plans each on a process of its own.

    Returns:
        A result whose status is SUCCESS only when the independent check on a dense grid
        finds every limit held (ratios ≤ 1 + LIMIT_TOLERANCE) and, where collisions are
        checked, every pair at least the margin apart (− CLEARANCE_TOLERANCE_M).
    """
    started = time.monotonic()
    deadline = started + problem.options.time_budget_s
    counter = [0]

    won = ''                     # the name of the start the result comes from

    def finish(status, message, x, termination, checked=None):
        return _result(problem, status, message, x, termination, checked,
                       time.monotonic() - started, counter[0], won)

    try:
        optimizer = TrajectoryOptimizer(problem)
    except _Infeasible as error:
        return finish(Status.INFEASIBLE, str(error), None, 'not started')
    cold = initial is None
    guesses = set()
    if initial is None:
        held = _held_durations_starts(problem, deadline, feedback, cancel, counter)
        cold = not held
        names, initials = zip(*held) if held else ((starts.DEFAULT_GUESS,),
                                                   (problem.layout.initial_guess(),))
    elif isinstance(initial, np.ndarray) and initial.ndim == 1:
        names, initials = (starts.given_name(0),), (initial,)
    else:
        guesses = {i for i, x in enumerate(initial) if x is None}
        names = [starts.DEFAULT_GUESS if x is None else starts.given_name(i)
                 for i, x in enumerate(initial)]
        initials = [problem.layout.initial_guess() if x is None else
                    np.asarray(x, dtype=float) for x in initial]
    for x in initials:
        if x.shape != (problem.layout.size,):
            raise ValueError(f'an initial point has {x.size} values, the problem has '
                             f'{problem.layout.size} decision variables')

    best, last = None, None
    tried = range(max(problem.options.starts, len(initials))) if start is None else [start]
    for index in tried:
        if index and start is None and time.monotonic() >= deadline:
            break
        x_start = initials[index] if index < len(initials) else \
            starts.perturbed(problem.layout, initials[0], index)
        name = names[index] if index < len(initials) else \
            starts.perturbed_name(names[0], index)
        given = not cold and index < len(initials) and index not in guesses
        last = _solve_with_refinement(optimizer, optimizer.within_hull(x_start) if given
                                      else x_start, deadline, feedback, cancel, counter,
                                      cold=not given)
        x, checked, termination = last
        if (checked is None or not _acceptable(problem, checked)) and given:
            start_point = _checked_start(optimizer, x_start)
            if start_point is not None and _acceptable(problem, start_point[1]):
                last = (*start_point, termination)
                checked = start_point[1]
        if checked is not None and _acceptable(problem, checked) and \
                (best is None or checked[1] < best[1][1]):
            best, won = last, name
        if termination == 'canceled':
            break
    x, checked, termination = best or last
    if best is None and checked is not None:
        won = name

    if checked is None:
        if termination == 'canceled':
            return finish(Status.CANCELED, 'canceled before a feasible point was found', None,
                          termination)
        if termination == 'time budget reached' or time.monotonic() >= deadline:
            return finish(Status.TIMEOUT, f'no feasible point within the time budget of '
                                          f'{problem.options.time_budget_s:g} s', None,
                          termination)
        if termination.startswith(('roundoff', 'solver failure')):
            return finish(Status.NOT_CONVERGED, f'the solver stopped without a feasible point '
                                                f'({termination})', None, termination)
        return finish(Status.INFEASIBLE,
                      f'no trajectory satisfies every limit (solver: {termination})', None,
                      termination)
    if termination == 'canceled' and best is None:
        return finish(Status.CANCELED, 'canceled; the best feasible point so far is attached',
                      x, termination, checked=checked)
    status, message = _verdict(problem, checked, termination)
    if status is Status.SUCCESS and termination == 'canceled':
        status, message = Status.CANCELED, 'canceled; the best feasible point so far is attached'
    return finish(status, message, x, termination, checked=checked)


def _held_durations_starts(problem: TrajectoryProblem, deadline: float, feedback, cancel,
                           counter) -> list[tuple[str, np.ndarray]]:
    """The first starts of a problem with free durations (``starts``), each (its name for
    ``PlanResult.start``, x): x of the solves of
    the same problem with the durations held of the initial guess and, for the next
    ``options.starts`` − 1 (at most one per free sector), of the guess stretched in one
    sector; none where no duration is free. Each is a start only: solved to
    HELD_START_TOLERANCE on its own rows, without the dense check and its refinement
    rounds, which the plan's own solve from it has (one check less per start: 3 ms of
    P2's plan, 160 ms of a demo cell task's). A solve that ends without a point within
    its rows gives no start. Their evaluations count and are reported as this problem's
    (their iterates mapped onto this layout)."""
    layout = problem.layout
    free = [s for s, i in enumerate(layout.duration) if i is not None]
    if not free:
        return []
    guess = layout.initial_guess()
    guesses = [(starts.HELD_GUESS, guess)] + [
        (starts.stretched_name(s), starts.stretched(layout, guess, s))
        for s in free[:max(problem.options.starts - 1, 0)]]
    out = []
    for label, x in guesses:
        held = starts.held_durations(problem, x)
        if held is None or time.monotonic() >= deadline:
            break
        try:
            optimizer = TrajectoryOptimizer(held, tolerance=HELD_START_TOLERANCE)
        except _Infeasible:
            continue

        def mapped(x_held: np.ndarray, held=held) -> np.ndarray:
            return layout.warm_start(held.layout.reduced(x_held), held.layout.durations(x_held))

        def relayed(progress: Progress, mapped=mapped) -> None:
            feedback(dataclasses.replace(progress, x=None if progress.x is None
                                         else mapped(progress.x)))

        x_held, termination = optimizer.solve(
            held.layout.initial_guess(), deadline, feedback=relayed if feedback else None,
            cancel=cancel, counter=counter)
        if termination == 'canceled':
            break
        if x_held is not None:
            out.append((label, mapped(x_held)))
    return out


def _checked_start(optimizer: TrajectoryOptimizer, x0: np.ndarray):
    """(x, its independent check) of a start clipped to the bounds (as the solve clips
    it: a neighbouring solution may lie beyond one by rounding) that meets the time
    constraints; None for any other."""
    x = np.clip(x0, *optimizer.layout.bounds())
    if np.all(np.abs(optimizer.a_eq @ x - optimizer.b_eq) <= FEASIBILITY_TOLERANCE) and \
            np.all(optimizer.a_in @ x - optimizer.b_in <= FEASIBILITY_TOLERANCE):
        return x, _checked(optimizer.problem, x, optimizer.collision)
    return None


def _checked(problem: TrajectoryProblem, x: np.ndarray, geometry=None):
    """check(x) + (check_clearance,): the independent check of every plan."""
    checked = check(problem, problem.layout, x)
    return checked + (check_clearance(problem, checked[0], geometry),)


def result_at(problem: TrajectoryProblem, x: np.ndarray, termination: str,
              solve_time_s: float, iterations: int) -> PlanResult:
    """The result of a plan that ended at x without ``plan`` finishing it (a solver
    process stopped at its hard limit, ``solver_process``): x through the same
    independent checks as every plan."""
    checked = _checked(problem, x)
    status, message = _verdict(problem, checked, termination)
    return _result(problem, status, message, x, termination, checked, solve_time_s,
                   iterations)


def _verdict(problem: TrajectoryProblem, checked, termination: str) -> tuple[Status, str]:
    """SUCCESS (message: the termination) when the checked point holds every limit and
    clearance, else INFEASIBLE saying which."""
    if not checked[2].within(LIMIT_TOLERANCE):
        return Status.INFEASIBLE, (f'the best trajectory found violates a limit by the '
                                   f'independent check (worst ratio {checked[2].worst():.4f})')
    if not _acceptable(problem, checked):
        c = checked[4]
        return Status.INFEASIBLE, (
            f'the best trajectory found brings {c.pair[0]} and {c.pair[1]} within '
            f'{c.distance:.4g} m at t = {c.time:.4g} s (margin '
            f'{problem.options.collision_margin_m:g} m) by the independent check')
    return Status.SUCCESS, termination


def _result(problem, status, message, x, termination, checked, solve_time_s,
            iterations, start='') -> PlanResult:
    """A PlanResult; ``checked``: (trajectory, cost, limits, boundary error, clearance) of
    x, or None; ``start``: the name of the start x came from."""
    trajectory, cost, limits, boundary, clearance = None, float('nan'), None, float('nan'), None
    if checked is not None:
        trajectory, cost, limits, boundary, clearance = checked
    log.debug('plan: %s after %d evaluations in %.3f s (%s), cost %.6g', status.value,
              iterations, solve_time_s, termination, cost)
    return PlanResult(status=status, message=message, trajectory=trajectory, cost=cost,
                      objective=problem.objective, solve_time_s=solve_time_s,
                      iterations=iterations, termination=termination, limits=limits,
                      boundary_error=boundary, robot=problem.robot, decision=x,
                      clearance=clearance, start=start,
                      collision_margin_m=problem.options.collision_margin_m
                      if problem.checks_collisions else None)


def _acceptable(problem: TrajectoryProblem, checked) -> bool:
    """Every limit held and (where checked) every clearance at least the margin."""
    clearance = checked[4]
    return checked[2].within(LIMIT_TOLERANCE) and (
        clearance is None or
        clearance.distance >= problem.options.collision_margin_m - CLEARANCE_TOLERANCE_M)


def _solve_with_refinement(optimizer: TrajectoryOptimizer, x0, deadline, feedback, cancel,
                           counter, cold: bool = True):
    """Solve from x0; while the dense check finds a torque violation between the torque
    sample points (or a clearance below the margin between the collision samples), add
    the worst times as sample points and re-solve from there.
    Returns (x, check(x) + (clearance,) or None, termination)."""
    problem = optimizer.problem
    x_best, checked_best, termination = None, None, 'not started'
    for _ in range(REFINEMENT_ROUNDS + 1):
        x, termination = optimizer.solve(x0 if x_best is None else x_best, deadline,
                                         feedback=feedback, cancel=cancel, counter=counter,
                                         cold=cold and x_best is None)
        if x is None:
            break
        x_best, checked_best = x, _checked(problem, x, optimizer.collision)
        limits = checked_best[2]
        torque_held = limits.torque <= 1.0 + LIMIT_TOLERANCE
        clear = _acceptable(problem, checked_best) or not limits.within(LIMIT_TOLERANCE)
        if (torque_held and clear) or termination == 'canceled' or \
                time.monotonic() >= deadline:
            break
        optimizer = TrajectoryOptimizer(
            problem,
            optimizer.torque_extra if torque_held else
            _refined_torque_points(optimizer, checked_best[0]),
            optimizer.collision_points if clear else
            _refined_collision_points(optimizer, checked_best[0]), optimizer.collision,
            optimizer.tolerance)
    return x_best, checked_best, termination


def check(problem: TrajectoryProblem, layout, x: np.ndarray):
    """The trajectory of x and its independent check: (trajectory, exact cost, limit
    ratios, boundary error) on ``evaluate.REFEREE_SAMPLES`` uniform samples."""
    trajectory = PlannedTrajectory(problem.spline, layout.reduced(x), layout.durations(x))
    robot = problem.robot
    samples = trajectory.sample(evaluate.uniform_grid(trajectory.duration))
    tau = evaluate.joint_torques(robot, samples.q, samples.qd, samples.qdd)
    cost = evaluate.cost(robot, problem.objective, samples, tau=tau)
    limits = evaluate.limit_ratios(robot, samples, tau=tau)
    at_waypoints = trajectory.sample(trajectory.waypoint_times)
    errors = [0.0]
    for w, wp in enumerate(problem.waypoints):
        for given, value in ((wp.position, at_waypoints.q[w]), (wp.velocity, at_waypoints.qd[w]),
                             (wp.acceleration, at_waypoints.qdd[w])):
            if given is not None:
                errors.append(float(np.abs(value - given).max()))
    return trajectory, cost, limits, max(errors)


def _collision_samples(geometry: CollisionGeometry, duration: float,
                       problem: TrajectoryProblem, joint_speed: np.ndarray) -> int:
    """Uniform collision samples of a sector: the sampling bound
    (``CollisionGeometry.samples_per_sector``) at COLLISION_SPEED_FACTOR times the point
    speed of the joint speeds ``joint_speed`` (those of the trajectory the rows start
    from), at most at the velocity limits; at most MAX_COLLISION_SAMPLES. A slow motion
    (a cost model's long durations) needs as many samples as its path is long, not as
    its duration; a plan that speeds up beyond the factor between two samples is caught
    by the dense check, which samples at the plan's own speeds, and refined."""
    speed = min(COLLISION_SPEED_FACTOR * geometry.point_speed(joint_speed),
                geometry.max_point_speed)
    return min(geometry.samples_per_sector(duration, problem.options.collision_margin_m,
                                           speed), MAX_COLLISION_SAMPLES)


def _joint_speed_bound(problem: TrajectoryProblem, z: np.ndarray, T: float) -> np.ndarray:
    """|q̇_j| ≤ the largest velocity control point of joint j over a sector (the convex
    hull bounds q̇), shape (dof,)."""
    return np.abs(problem.spline.hull_matrix(1) @ z).max(axis=0) / T


def check_clearance(problem: TrajectoryProblem, trajectory: PlannedTrajectory,
                    geometry: CollisionGeometry | None = None) -> Clearance | None:
    """The independent clearance check of a trajectory: the minimum distance of every
    checked pair on a uniform grid CLEARANCE_CHECK_FACTOR times finer than the sampling
    bound at the trajectory's own joint speeds (v Δt ≤ 2m / factor, v the largest point
    speed at |q̇_j| ≤ the largest velocity control point of joint j over the sectors: the
    convex hull bounds q̇) and at least as fine as the referee's; None where collisions
    are not checked."""
    if not problem.checks_collisions:
        return None
    geometry = geometry or CollisionGeometry(problem.robot, problem.obstacles)
    speed = np.max([_joint_speed_bound(problem, z, T)
                    for z, T in zip(trajectory.reduced, trajectory.durations)], axis=0)
    n = max(evaluate.REFEREE_SAMPLES, CLEARANCE_CHECK_FACTOR * geometry.samples_per_sector(
        trajectory.duration, problem.options.collision_margin_m,
        geometry.point_speed(speed)))
    t = evaluate.uniform_grid(trajectory.duration, n)
    return geometry.clearance(trajectory.sample(t).q, t)


def _refined_collision_points(optimizer: TrajectoryOptimizer, trajectory: PlannedTrajectory):
    """The collision samples plus, per sector, the normalized times of the worst clearance
    violations on a grid CLEARANCE_CHECK_FACTOR times finer; the uniform samples as many
    as the sampling bound needs at the sector's present duration and speeds (if more)."""
    margin = optimizer.problem.options.collision_margin_m
    geometry = optimizer.collision
    refined = []
    for s, (n, extra) in enumerate(optimizer.collision_points):
        T = trajectory.durations[s]
        n = max(n, _collision_samples(geometry, T, optimizer.problem, _joint_speed_bound(
            optimizer.problem, trajectory.reduced[s], T)))
        grid = np.linspace(0.0, 1.0, CLEARANCE_CHECK_FACTOR * n)
        samples = trajectory.sample(trajectory.waypoint_times[s] + grid * T)
        closest = geometry.distance_values(samples.q).min(axis=1)
        worst = np.argsort(closest)[:REFINEMENT_CLEARANCE_POINTS]
        worst = grid[worst[closest[worst] < margin - CLEARANCE_TOLERANCE_M]]
        refined.append((n, np.unique(np.concatenate([extra, worst]))))
    return refined


def _refined_torque_points(optimizer: TrajectoryOptimizer, trajectory: PlannedTrajectory):
    """The torque sample points plus, per sector, the normalized times of the worst
    violations on a dense grid that holds the knots: q̈ is piecewise linear, so τ has its
    kinks, and often its peaks, there."""
    robot = optimizer.robot
    grid = np.unique(np.round(np.concatenate([np.linspace(0.0, 1.0, 401),
                                              optimizer.problem.spline.knots]), 12))
    refined = []
    for s, extra in enumerate(optimizer.torque_extra):
        T = trajectory.durations[s]
        t = trajectory.waypoint_times[s] + grid * T
        samples = trajectory.sample(t)
        tau = evaluate.joint_torques(robot, samples.q, samples.qd, samples.qdd)
        ratio = np.abs(tau / robot.limits.torque).max(axis=1)
        worst = grid[np.argsort(ratio)[::-1][:REFINEMENT_POINTS]]
        worst = worst[ratio[np.searchsorted(grid, worst)] > 1.0]
        refined.append(np.unique(np.concatenate([extra, worst])))
    return refined
