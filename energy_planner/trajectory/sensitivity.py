"""How the optimal cost changes with the given duration: dC*/dT by the envelope theorem
(thesis 4.3.3, the equation after 4.3.9).

For C*(T) = min_θ C(θ) subject to g(θ) ≤ 0 and the duration condition
h(θ, T) = Σ_s T_s − T = 0, the envelope theorem gives

    dC*/dT = ∂L/∂T = −μ,        L = C + λᵀ g + νᵀ a + μ h,

with the multipliers of the optimum. SLSQP does not return them, so we recover them from
the stationarity condition ∇C + J_Aᵀ λ + A_eqᵀ ν + ∇h μ = 0 over the active rows A by
least squares (dropping rows whose λ comes out negative, i.e. that are not really
binding). Everything comes from the analytic gradients at the solution: no re-solve.
``lagrange_multipliers`` is that recovery on its own; the base placement
(``base_placement``) takes ∂L/∂θ with it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from energy_planner.trajectory.optimizer import TrajectoryOptimizer
from energy_planner.trajectory.problem import Duration, TrajectoryProblem

# A row is active when within this of its bound (the rows' scaled units).
ACTIVE_TOLERANCE = 1e-5


@dataclass(frozen=True)
class DurationSensitivity:
    """dC*/dT at a solution, and how well the optimality conditions hold there.

    Attributes:
        slope: dC*/dT [cost unit per s].
        residual: ‖∇L‖ / ‖∇C‖ at the recovered multipliers (small means the point is a
            true constrained optimum and the slope is reliable).
        active_rows: How many inequality rows were taken as binding.
    """

    slope: float
    residual: float
    active_rows: int


def duration_slope(problem: TrajectoryProblem, decision: np.ndarray) -> DurationSensitivity:
    """dC*/dT of a solved problem with a given duration.

    Args:
        problem: Solved with ``Duration.given(T)``; of a refined plan, the rung it ended
            on (``resolution.solved_problem``).
        decision: Its solution (``PlanResult.decision``).
    """
    if problem.duration.value is None:
        raise ValueError('the duration slope needs a problem with a given duration')
    if len(decision) != problem.layout.size:
        raise ValueError(f'the decision has {len(decision)} values, the problem\'s layout '
                         f'{problem.layout.size} (a refined plan: resolution.solved_problem)')
    free = problem.with_duration(Duration.free())
    layout, free_layout = problem.layout, free.layout
    x = np.empty(free_layout.size)
    first = min((i for i in free_layout.duration if i is not None), default=free_layout.size)
    x[:first] = decision[:first]             # control points and waypoint conditions
    durations = layout.durations(decision)
    for s, i in enumerate(free_layout.duration):
        if i is not None:
            x[i] = durations[s]
    # h: the sectors after the last given passing time sum to the rest of the duration.
    grad_h = np.zeros(free_layout.size)
    grad_h[[free_layout.duration[s] for s in free_layout._trailing_sectors()]] = 1.0

    multipliers = lagrange_multipliers(TrajectoryOptimizer(free), x, grad_h[None, :])
    return DurationSensitivity(slope=float(-multipliers.equality[-1]),
                               residual=multipliers.residual,
                               active_rows=len(multipliers.active))


@dataclass(frozen=True)
class Multipliers:
    """Lagrange multipliers at a solution x of an optimizer's problem.

    Attributes:
        active: Indices of the binding rows of ``evaluate(x).inequality``, shape (A,).
        inequality: λ ≥ 0 of those rows, shape (A,).
        equality: ν of the rows of ``optimizer.a_eq``, then of the extra equalities.
        residual: ‖∇L‖ / ‖∇C‖ at these multipliers.
    """

    active: np.ndarray
    inequality: np.ndarray
    equality: np.ndarray
    residual: float


def lagrange_multipliers(optimizer: TrajectoryOptimizer, x: np.ndarray,
                         extra_equalities: np.ndarray | None = None) -> Multipliers:
    """The multipliers of ∇C + J_Aᵀ λ + A_eqᵀ ν = 0 at a solution x, by least squares
    over the rows within ACTIVE_TOLERANCE of their bound, dropping rows whose λ comes out
    negative until none does.

    Args:
        optimizer: The problem x solves; its working set becomes every row.
        x: The solution.
        extra_equalities: Gradients of further equality conditions, shape (E, len(x)).
    """
    extra = np.zeros((0, len(x))) if extra_equalities is None else extra_equalities
    optimizer.set_working_set(x, np.inf)
    evaluation = optimizer.evaluate(x)
    active = np.flatnonzero(evaluation.inequality > -ACTIVE_TOLERANCE)
    gradient = evaluation.gradient
    while True:
        columns = np.vstack([evaluation.inequality_jacobian[active], optimizer.a_eq, extra]).T
        multipliers, *_ = np.linalg.lstsq(columns, -gradient, rcond=None)
        negative = multipliers[:len(active)] < 0
        if not negative.any():
            break
        active = active[~negative]
    residual = np.linalg.norm(columns @ multipliers + gradient) / \
        max(np.linalg.norm(gradient), 1e-300)
    return Multipliers(active=active, inequality=multipliers[:len(active)],
                       equality=multipliers[len(active):], residual=float(residual))
