"""Sequential quadratic programming for the B-spline trajectory problem.

    minimize f(x)   subject to   c(x) ≤ 0,   A_eq x = b_eq,   l ≤ x ≤ u

Iteration k solves the QP subproblem (``qp``) in the step d,

    minimize ½ dᵀ B_k d + ∇f(x_k)ᵀ d
    subject to c(x_k) + ∇c(x_k) d ≤ 0,  A_eq (x_k + d) = b_eq,  l ≤ x_k + d ≤ u,

with B_k = H(x_k) + Q_k: H the curvature of f's sums of squares that the caller knows
exactly (``Nlp.curvature``, the Gauss–Newton matrix of τᵀτ or of the copper loss r i²),
and Q_k a positive semidefinite quasi-Newton model of the rest of the Lagrangian's
curvature, learned by damped BFGS updates (Powell) from the secant

    y♯ = ∇L(x_{k+1}, λ_{k+1}) − ∇L(x_k, λ_{k+1}) − H(x_{k+1}) s,   s = x_{k+1} − x_k.

Because H carries most of the curvature, B_k is close to the true Hessian from the first
iteration on, and the iteration converges in tens of steps where a quasi-Newton method
that learns all of it from scratch needs hundreds.

Globalization: a backtracking (Armijo) line search on the ℓ₁ exact penalty

    φ_ν(x) = f(x) + ν (Σ_i max(c_i(x), 0) + Σ_j |a_jᵀ x − b_j|),   ν > ‖λ‖_∞,

with a second-order correction of the step when the full step is refused with a grown
violation of the rows (it avoids the Maratos effect at an active curved row; where the
violation did not grow, the objective refused the step and backtracking follows at
once, as in IPOPT). A linearization without a feasible step (far
from feasibility) is relaxed to its ℓ₁ elastic form (``qp.solve``). The penalty ν
only grows: after a subproblem that holds its linearization, to PENALTY_FACTOR ‖λ‖_∞;
after an elastic one, whose multipliers of the relaxed rows are its elastic weight
(10³ ‖g‖ and more), not estimates of λ*, to the least ν for which its step is a descent
direction of φ_ν by a margin (``_elastic_penalty``). A ν raised to the elastic weight
refuses, for the rest of the run, every step that trades a violation of 10⁻⁶ for a
decrease of f (measured: P5 refined to k = 12 crept in steps of 10⁻⁴ rad to the
iteration limit).

The iteration stops by tolerances only: the KKT conditions at (x_k, λ_k) — stationarity
‖∇f + ∇cᵀλ + A_eqᵀ μ + ν_box‖_∞, feasibility, complementarity — below ``tolerance``; or
an objective that has not changed by more than ``f_tolerance`` over several iterations,
all feasible, or, in a converged run's tail (RESTORATION_STALL_ITERATIONS), at the
feasible point of an infeasible iterate's restoration (``_restored``); or a step too
short to change x. Every quantity is a deterministic function of x_0 and the problem, so
the same inputs give the same plan however busy the machine is; the caller's
``deadline`` is only a safety net.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from energy_planner.trajectory import qp

# Armijo constant and the shortest step the line search tries.
ARMIJO = 1e-4
MIN_STEP = 1e-6
BACKTRACK = 0.5
# The penalty exceeds the largest multiplier by this factor (and PENALTY_FLOOR).
PENALTY_FACTOR = 1.5
PENALTY_FLOOR = 1e-3
# The share of an elastic step's reduction of the linearized violation that its model
# decrease of φ_ν keeps (``_elastic_penalty``).
ELASTIC_MARGIN = 0.1
# The smallest step bound the line search leaves (rad, s).
MIN_STEP_BOUND = 1e-4
# Rows further than this from their limit (as ratio − 1) stay out of the QP subproblem.
# Where a full step breaks such a row, the line search cuts the step and Δ with it (P5
# refined to k = 16: every cut of its last rung). Measured against this by
# ``bench/ab.py``, interleaved on the solvers benchmark's plans, P1–P6 refined and the
# own problems refined (least CPU time of 3): keeping the hull rows a full step broke in
# every later subproblem, P5 refined −27 %, O5 refined +43 %, all +5 %; the same with Δ
# kept after such a cut, P5 refined −30 %, P6 +39 %, all +2 %; every row within 1.0 in a
# run's first subproblem, P5 refined −20 %, P3 refined +49 %, all +11 %; refinement rungs
# started at Δ = 0.1, the refined plans +23 %. The refined effort plans gain from the
# first three, most energy-loss plans lose (their Δ is also the trust region of the
# quasi-Newton part of B).
ROW_MARGIN = 0.3
# Q₀ = this × (tr H / n) I: positive definite, small against H; Q₀ = I without H (a
# linear objective, e.g. the duration).
QUASI_START = 1e-4
# An infeasible iterate is restored (``_restored``) where the objective has stalled over
# RESTORATION_STALL_ITERATIONS iterations, twice ``Options.stall_iterations``, and the
# subproblem's step is at most RESTORATION_STEP long (|d|∞, rad or s): the tail of a
# converged run, whose steps creep along the boundary. Measured by ``bench/ab.py --cell``
# (least CPU time of 2): a stall over 2 ended O4's solve at k₀ = 5 at 5577.7, where its
# plan is 5009.6; without the step bound, runs that stall on their way, with steps of
# 0.07–0.5, ended there too: the demo cell's C(T) moved by −1.2 … +2.9 % (its Table 4.1
# 3.8 % dearer where, besides, a feasible last iterate sufficed); at 0.05, by −0.5 …
# +2.9 %, with no plan of the benchmark faster than at 0.01.
RESTORATION_STALL_ITERATIONS = 4
RESTORATION_STEP = 0.01


class Nlp(Protocol):
    """What the SQP needs of a problem. Inequality rows are in scaled units (≈ 1)."""

    size: int
    lower: np.ndarray
    upper: np.ndarray
    a_eq: np.ndarray
    b_eq: np.ndarray

    def values(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """(f, c) at x: the objective and every inequality row."""

    def derivatives(self, x: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(∇f, ∇c) at x, ∇c of the rows of the mask ``rows`` alone (those the next
        subproblem takes), in their order: shape (rows.sum(), size)."""

    def curvature(self, x: np.ndarray) -> np.ndarray:
        """A positive semidefinite part of ∇²f at x that is known exactly."""

    def margins(self, x: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Each row's distance from its limit as a ratio − 1 (optional; default c)."""


@dataclass(frozen=True)
class Options:
    """Stopping tolerances of the SQP (in the scaled units of f/|f(x₀)| and the rows), its
    iteration limit, and the largest bound on every component of a step (|d_i| ≤ Δ ≤
    max_step: rad for control points, s for durations): the linearization of the torque
    rows and of the curvature model holds over a radian or less, not over the several
    radians that a flat direction of the Gauss–Newton model would otherwise allow. Δ
    shrinks to the step the line search took where it cut one (a trust region in the
    ∞-norm, adapted by the line search), and doubles after a full step.

    ``f_tolerance`` (``_stalled``): 3·10⁻⁵ of the objective over ``stall_iterations`` = 2
    iterations. Measured on the solvers benchmark's plans, the same refined to k = 16, the
    own problems and 16 tasks of the demo cell (52 plans) against 10⁻⁶ over 5 iterations:
    19 % fewer iterations in all (P1 20 → 10, P5 52 → 36, P5 refined to k = 16 207 →
    131), every cost within +0.006 % … −0.18 % of its own: the creeping tail that the
    wider test let run takes 10⁻⁵ of the cost off per iteration. 10⁻¹⁰ let creeping
    iterations run to the iteration limit."""

    tolerance: float = 1e-6
    f_tolerance: float = 3e-5
    stall_iterations: int = 2
    feasibility_tolerance: float = 1e-7
    max_iterations: int = 200
    max_step: float = 1.0


@dataclass
class Iterate:
    """x with its function values, and (once the point is accepted) their derivatives
    and the rows of its subproblem."""

    x: np.ndarray
    f: float
    c: np.ndarray
    violation: float
    gradient: np.ndarray | None = None
    jacobian: np.ndarray | None = None  # ∇c of the rows of the subproblem, in order
    rows: np.ndarray | None = None      # the rows of the subproblem at x (a mask)


@dataclass
class Result:
    x: np.ndarray
    f: float
    violation: float
    converged: bool
    termination: str
    iterations: int
    evaluations: int
    qp_time_s: float = 0.0
    evaluation_time_s: float = 0.0
    history: list = field(default_factory=list)


class Stopped(Exception):
    """Raised by a ``callback`` to end the iteration at the present iterate."""


def violation(nlp: Nlp, x: np.ndarray, c: np.ndarray) -> float:
    """The largest violation of an inequality row, an equality or a bound."""
    worst = float(np.max(c, initial=0.0))
    if len(nlp.b_eq):
        worst = max(worst, float(np.abs(nlp.a_eq @ x - nlp.b_eq).max()))
    return max(worst, float(np.max(nlp.lower - x, initial=0.0)),
               float(np.max(x - nlp.upper, initial=0.0)))


def _infeasibility(nlp: Nlp, x: np.ndarray, c: np.ndarray) -> float:
    """Σ max(c_i, 0) + Σ |a_jᵀ x − b_j|: the ℓ₁ measure of the merit function."""
    total = float(np.maximum(c, 0.0).sum())
    if len(nlp.b_eq):
        total += float(np.abs(nlp.a_eq @ x - nlp.b_eq).sum())
    return total


def minimize(nlp: Nlp, x0: np.ndarray, options: Options = Options(), *,
             deadline: float = np.inf,
             callback: Callable[[Iterate], None] | None = None) -> Result:
    """SQP from x0 (clipped to the bounds) until the KKT conditions hold.

    ``callback`` is called at every evaluated point and may raise ``Stopped``;
    ``deadline`` (time.monotonic()) ends the iteration as a safety net.
    """
    timing = {'qp': 0.0, 'evaluation': 0.0, 'evaluations': 0}

    def evaluate(x):
        started = time.perf_counter()
        f, c = nlp.values(x)
        timing['evaluation'] += time.perf_counter() - started
        timing['evaluations'] += 1
        point = Iterate(x, f, c, violation(nlp, x, c))
        if callback is not None:
            callback(point)
        return point

    def differentiate(point):
        started = time.perf_counter()
        point.rows = _rows_in_subproblem(nlp, point, subproblem)
        point.gradient, point.jacobian = nlp.derivatives(point.x, point.rows)
        timing['evaluation'] += time.perf_counter() - started
        return point

    x = np.clip(np.asarray(x0, dtype=float), nlp.lower, nlp.upper)
    scale = 1.0
    history = []
    current = None
    subproblem = qp.Subproblem(nlp.size, nlp.lower, nlp.upper, nlp.a_eq, nlp.b_eq,
                               options.max_step)
    try:
        current = differentiate(evaluate(x))
        scale = max(abs(current.f), 1e-12)
        penalty = PENALTY_FLOOR
        curvature = nlp.curvature(x) / scale
        trace = float(np.trace(curvature)) / nlp.size
        quasi = (QUASI_START * trace if trace > 0.0 else 1.0) * np.eye(nlp.size)
        termination, converged = 'iteration limit reached', False
        for _ in range(options.max_iterations):
            if time.monotonic() >= deadline:
                termination = 'time budget reached'
                break
            hessian = curvature + quasi
            started = time.perf_counter()
            rows = current.rows
            step = subproblem.solve(hessian, current.gradient / scale, current.c,
                                    current.jacobian, current.x, rows)
            timing['qp'] += time.perf_counter() - started
            if step is None:
                termination = 'solver failure (the QP subproblem has no solution)'
                break
            d, lam, mu = step.d, step.multipliers, step.equality_multipliers
            kkt = _kkt_residual(nlp, current, scale, lam, mu, step.bound_multipliers)
            history.append((current.f, current.violation, kkt, float(np.abs(d).max())))
            feasible = current.violation <= options.feasibility_tolerance
            if kkt <= options.tolerance and feasible:
                termination, converged = 'converged', True
                break
            if _stalled(history, options, options.stall_iterations):
                if all(h[1] <= options.feasibility_tolerance
                       for h in history[-options.stall_iterations - 1:]):
                    restored = current
                elif not feasible and float(np.abs(d).max()) <= RESTORATION_STEP and \
                        _stalled(history, options, RESTORATION_STALL_ITERATIONS):
                    restored = _restored(nlp, evaluate, current, rows)
                else:
                    restored = None
                if restored is not None and \
                        restored.violation <= options.feasibility_tolerance:
                    current = restored
                    termination, converged = 'converged (objective change below tolerance)', True
                    break
            reduction = _linear_reduction(nlp, current, d, rows)
            penalty = max(penalty, _elastic_penalty(current, d, hessian, scale, reduction)
                          if step.elastic else PENALTY_FACTOR * float(np.max(np.abs(
                              np.concatenate([lam, mu])), initial=0.0)))
            trial, alpha = _line_search(nlp, evaluate, subproblem, hessian, current, d,
                                        rows, scale, penalty, reduction, timing)
            # The step bound follows the line search: a cut step shows how far the model
            # holds; full steps let it grow back.
            length = float(np.abs(d).max())
            subproblem.step_bound = min(options.max_step, 2.0 * subproblem.step_bound) \
                if alpha == 1.0 else max(alpha * length, MIN_STEP_BOUND)
            if alpha == 0.0:
                if current.violation <= options.feasibility_tolerance and \
                        float(np.abs(d).max()) <= 1e-9 * (1.0 + float(np.abs(current.x).max())):
                    termination, converged = 'converged (step below tolerance)', True
                else:
                    termination = 'line search failed'
                break
            differentiate(trial)
            new_curvature = nlp.curvature(trial.x) / scale
            quasi = _update_rest(quasi, new_curvature, trial.x - current.x,
                                 _lagrangian_gradient(trial, scale, lam, mu, nlp) -
                                 _lagrangian_gradient(current, scale, lam, mu, nlp))
            curvature, current = new_curvature, trial
    except Stopped:
        termination, converged = 'stopped', False
    if current is None:
        return Result(x, np.nan, np.inf, False, termination, 0, timing['evaluations'])
    return Result(current.x, current.f, current.violation, converged, termination,
                  len(history), timing['evaluations'], timing['qp'], timing['evaluation'],
                  history)


def _stalled(history, options: Options, iterations: int) -> bool:
    """The objective has changed by at most ``f_tolerance`` (relative) over the last
    ``iterations`` iterations: where the curvature model misses a direction (a
    negative curvature of the Lagrangian that Q ⪰ 0 cannot represent), the KKT residual
    can stay above its tolerance while the iterates creep, each moving the objective by
    less than the model's over-estimated curvature lets it."""
    if len(history) <= iterations:
        return False
    f = np.array([h[0] for h in history[-iterations - 1:]])
    return bool(np.ptp(f) <= options.f_tolerance * max(abs(f[-1]), 1e-300))


def _restored(nlp, evaluate, current: Iterate, rows) -> Iterate | None:
    """The point x + d of the shortest step onto the linearization of the subproblem's
    rows, the bounds and the equalities (``qp.least_change``),

        d = argmin ½‖d‖²  subject to  c + J d ≤ 0,  l ≤ x + d ≤ u,  A_eq (x + d) = b_eq:

    a Gauss–Newton step on the violation alone, which from a violation v leaves one of
    order v² (the rows' curvature times |d|² ∼ v²). Where the objective has settled at
    an infeasible iterate, the SQP steps themselves remove the violation only linearly:
    each moves x along the curved boundary of an active row by a step that the model
    of f still asks for, and breaks the row again by that step's curvature term
    (measured: P6 refined to k = 16, 10 of the 32 iterations of its last rung, the
    violation falling by a factor 0.57 per iteration from 2·10⁻⁶). None where the
    linearization admits no step.

    Measured by ``bench/ab.py --cell`` against the stall test at feasible iterates alone
    (least CPU time of 2): P6 refined 0.93, O5 refined 0.88, every other plan the same;
    all 0.967; the demo cell's C(T) the same to 0.011 %, its builds' CPU time 0.999."""
    eq_rhs = nlp.b_eq - nlp.a_eq @ current.x if len(nlp.b_eq) else np.zeros(0)
    d = qp.least_change(current.jacobian, -current.c[rows], nlp.lower - current.x,
                        nlp.upper - current.x, nlp.a_eq, eq_rhs)
    return None if d is None else evaluate(_clip(nlp, current.x + d))


def _rows_in_subproblem(nlp, point: Iterate, subproblem) -> np.ndarray:
    """The rows the QP subproblem takes: those within ROW_MARGIN of their limit
    (``Nlp.margins``, default c itself) and those active in the last subproblem. A row
    left out that a step violates enters the merit function at once, and the next
    subproblem."""
    margins = nlp.margins(point.x, point.c) if hasattr(nlp, 'margins') else point.c
    return (margins > -ROW_MARGIN) | subproblem.active_rows(len(point.c))


def _linear_reduction(nlp, current: Iterate, d, rows) -> float:
    """Δ = ‖c⁺‖₁ − ‖(c + J d)⁺‖₁ (with the equalities): the ℓ₁ violation that the
    linearization says d removes, the rows of the subproblem linearized (the others hold
    at x by their margin, and keep their violation in the linear model); all of it where
    d satisfies the linearization, part of it after an elastic subproblem."""
    linear = current.c.copy()
    linear[rows] += current.jacobian @ d
    return _infeasibility(nlp, current.x, current.c) - \
        _infeasibility(nlp, current.x + d, linear)


def _elastic_penalty(current: Iterate, d, hessian, scale, reduction) -> float:
    """The least ν for which an elastic step d decreases the model of φ_ν by at least
    ELASTIC_MARGIN ν times the decrease Δ = ``reduction`` of the linearized ℓ₁ violation
    it achieves (the penalty update of Nocedal and Wright, Numerical Optimization,
    eq. 18.36):

        ν ≥ (∇fᵀd + ½ dᵀBd) / ((1 − ELASTIC_MARGIN) Δ),

    zero where the step decreases the model of f as well, or no violation."""
    increase = float(current.gradient @ d) / scale + 0.5 * float(d @ hessian @ d)
    if reduction <= 0.0 or increase <= 0.0:
        return 0.0
    return increase / ((1.0 - ELASTIC_MARGIN) * reduction)


def _lagrangian_gradient(point: Iterate, scale, lam, mu, nlp) -> np.ndarray:
    """∇f/scale + ∇cᵀλ + A_eqᵀμ at a point."""
    g = point.gradient / scale + point.jacobian.T @ lam[point.rows]
    if len(mu):
        g = g + nlp.a_eq.T @ mu
    return g


def _kkt_residual(nlp, point: Iterate, scale, lam, mu, bound) -> float:
    """max(stationarity, complementarity) at (x, λ, μ, ν_box): ‖∇L‖_∞ and max |λ_i c_i|."""
    stationarity = _lagrangian_gradient(point, scale, lam, mu, nlp) + bound
    complementarity = float(np.max(np.abs(lam * np.minimum(point.c, 0.0)), initial=0.0))
    return max(float(np.abs(stationarity).max()), complementarity)


def _line_search(nlp, evaluate, subproblem, hessian, current: Iterate, d, rows, scale,
                 penalty, reduction, timing):
    """Backtracking on φ_ν along d (with one second-order correction of the full step);
    ``reduction``: ``_linear_reduction`` of d. Returns (the accepted point, the step
    length α taken), or (current, 0)."""
    def merit(point):
        return point.f / scale + penalty * _infeasibility(nlp, point.x, point.c)

    phi0 = merit(current)
    # The decrease of φ_ν that the linearization predicts along d (an upper bound of its
    # directional derivative): ∇fᵀd − ν Δ.
    slope = float(current.gradient @ d) / scale - penalty * reduction
    if slope >= 0.0:
        slope = -1e-12 * (1.0 + abs(phi0))
    alpha = 1.0
    trial = evaluate(_clip(nlp, current.x + d))
    if merit(trial) <= phi0 + ARMIJO * slope:
        return trial, 1.0
    if _infeasibility(nlp, trial.x, trial.c) > _infeasibility(nlp, current.x, current.c):
        # Second-order correction (where the rows refused the step, IPOPT's rule: their
        # violation grew): the same QP with the rows' values at x + d less their linear
        # part, so that the corrected step follows the curvature of the rows.
        started = time.perf_counter()
        beyond_linear = trial.c.copy()
        beyond_linear[rows] -= current.jacobian @ d
        correction = subproblem.correct(beyond_linear)
        if correction is None:
            correction = subproblem.solve(hessian, current.gradient / scale, beyond_linear,
                                          current.jacobian, current.x, rows)
        timing['qp'] += time.perf_counter() - started
        if correction is not None:
            corrected = evaluate(_clip(nlp, current.x + correction.d))
            if merit(corrected) <= phi0 + ARMIJO * slope:
                return corrected, 1.0
    while alpha > MIN_STEP:
        alpha *= BACKTRACK
        trial = evaluate(_clip(nlp, current.x + alpha * d))
        if merit(trial) <= phi0 + ARMIJO * alpha * slope:
            return trial, alpha
    return current, 0.0


def _clip(nlp, x):
    return np.clip(x, nlp.lower, nlp.upper)


def _update_rest(quasi: np.ndarray, curvature: np.ndarray, s: np.ndarray,
                 y: np.ndarray) -> np.ndarray:
    """Sized BFGS update of Q, the model of the curvature beyond H (the structured
    quasi-Newton method of Dennis, Gay and Welsch's NL2SOL): with the secant of the rest
    y♯ = y − H s,

        Q ← min(1, sᵀy♯ / sᵀQs) Q,     Q⁺ = Q − Q s sᵀ Q / sᵀQs + y♯ y♯ᵀ / sᵀy♯,

    where the rest curves upward along s (sᵀy♯ > 0); elsewhere Q is kept, so that
    Q ⪰ 0 never models the negative curvature of the rest (B = H + Q then over-estimates
    it, and the line search shortens the step instead). The sizing lets Q shrink where it
    has learned more than the rest curves."""
    rest = y - curvature @ s
    sy = float(s @ rest)
    if sy <= 1e-8 * float(np.linalg.norm(s) * np.linalg.norm(rest)):
        return quasi
    qs = quasi @ s
    sqs = float(s @ qs)
    if sqs > sy:
        quasi, qs, sqs = quasi * (sy / sqs), qs * (sy / sqs), sy
    if sqs <= 0.0:
        return quasi + np.outer(rest, rest) / sy
    return _semidefinite(quasi - np.outer(qs, qs) / sqs + np.outer(rest, rest) / sy)


def _semidefinite(matrix: np.ndarray) -> np.ndarray:
    """The matrix, symmetrized, with the negative eigenvalues that rounding leaves after an
    update along a direction of small curvature set to zero."""
    matrix = 0.5 * (matrix + matrix.T)
    shift = 1e-12 * (1.0 + float(np.abs(np.diag(matrix)).max()))
    try:
        np.linalg.cholesky(matrix + shift * np.eye(len(matrix)))
        return matrix
    except np.linalg.LinAlgError:
        values, vectors = np.linalg.eigh(matrix)
        return (vectors * np.maximum(values, 0.0)) @ vectors.T
