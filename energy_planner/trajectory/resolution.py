"""Resolution where it pays: refining a plan's B-splines until its cost settles.

An optimum that rides its limits and switches between them (effort plans do, and energy
plans where they accelerate from rest) costs less with every knot span: a cubic spline
spends one on every switch, so the cost falls as the spans shorten (docs/BENCHMARKS.md,
"Plan quality against the best known optima"). The ladder from k₀ =
interior_control_points to k_max = ``max_interior_control_points`` takes the fewest rungs
that grow k by at most MAX_RUNG_GROWTH each, evenly in log k,

    n = ⌈log(k_max / k₀) / log MAX_RUNG_GROWTH⌉,   k_i = ⌈k₀ (k_max / k₀)^(i/n)⌉,

(5, 9, 16 from 5 to 16), solves at k₀, then at every next rung warm-started from the last
plan by least squares on the same curve (``DecisionLayout.warm_start``), and stops where a
rung improves the cost by less than ``refinement_tolerance`` (relative), or at k_max. A
rung that finds no trajectory (a given duration that only a finer rung can keep) hands
on to the next, which starts afresh.
Every rung keeps at least 2k + 4 Gauss–Legendre points (two per knot span and more), and
the plan returned is the cheapest that held every limit.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

from energy_planner.trajectory.problem import TrajectoryProblem
from energy_planner.trajectory.result import PlanResult, Status

# The most a rung multiplies k by. Measured on the reference problems and our own refined
# from 5 to 16 (bench/optimality.py's plans), against k_{i+1} = k_i + ⌈k_i / 2⌉ (5, 8, 12,
# 16): 22 % fewer SQP iterations (538 → 420 on P1–P6), P5 1.45 → 0.83 s, P6 1.84 → 1.11
# s, O4 2.2 → 1.6 s, O5 4.2 → 2.6 s (CPU time, back to back); every cost within 0.02 % of
# its own but O2 −0.21 % and O3 +0.77 %. Doubling capped at k_max (5, 10, 16): P3
# +0.56 %.
MAX_RUNG_GROWTH = 2.0


def ladder(k: int, k_max: int) -> list[int]:
    """The rungs k₀ = k < k₁ < … < k_n = k_max of the module docstring (just [k] where
    k_max ≤ k)."""
    if k_max <= k:
        return [k]
    n = math.ceil(math.log(k_max / k) / math.log(MAX_RUNG_GROWTH) - 1e-9)
    return [k] + [min(math.ceil(k * (k_max / k) ** (i / n) - 1e-9), k_max)
                  for i in range(1, n + 1)]


def at_rung(problem: TrajectoryProblem, k: int, budget_s: float) -> TrajectoryProblem:
    """``problem`` with k interior control points, at least 2k + 4 quadrature points and
    the wall-clock budget that is left."""
    options = problem.options
    return dataclasses.replace(problem, options=dataclasses.replace(
        options, interior_control_points=k, time_budget_s=budget_s,
        quadrature_points=max(options.quadrature_points, 2 * k + 4)))


def unrefined(problem: TrajectoryProblem) -> TrajectoryProblem:
    """``problem`` without the ladder: one plan at its own resolution.

    So is planned the time-optimal motion that refined plans start from: a cost model's
    T_min (``scheduling.build``) and a cell task's first start (``scheduling.realize``).
    A finer rung reaches a shorter time (the demo cell's task from home: 2.699 s at
    k = 2, 2.614 s refined to k = 4), but every refined plan begins at the first rung,
    which finds no trajectory below its own minimum time and spends its iterations before
    the next rung takes over (``refined``). The first rung's time-optimal motion,
    stretched, is a feasible start of every plan at T ≥ T_min on the first rung's own
    splines.
    """
    return dataclasses.replace(problem, options=dataclasses.replace(
        problem.options, max_interior_control_points=0))


def solved_problem(problem: TrajectoryProblem, result: PlanResult) -> TrajectoryProblem:
    """The problem whose decision vector ``result.decision`` is, of a successful plan of
    ``problem``: ``problem`` itself, or the rung its refinement ended on (``at_rung``).
    What works on a plan's solution in its own layout takes it: the multipliers of
    ``sensitivity``, the start of a neighbouring plan (``start_from``)."""
    k = result.trajectory.spline.n_interior
    if k == problem.options.interior_control_points:
        return problem
    return at_rung(problem, k, problem.options.time_budget_s)


def start_from(problem: TrajectoryProblem, result: PlanResult):
    """A start of ``problem`` at a successful plan ``result`` of a neighbouring problem
    with the same layout (another base placement, the same options): its decision vector,
    or, where the plan was refined beyond ``problem``'s resolution, its trajectory on
    ``problem``'s splines by least squares (``DecisionLayout.warm_start``)."""
    if result.trajectory.spline.n_interior == problem.options.interior_control_points:
        return result.decision
    return problem.layout.warm_start(result.trajectory.reduced, result.trajectory.durations)


def refined(problem: TrajectoryProblem, first: PlanResult,
            plan_at: Callable[[TrajectoryProblem, object], PlanResult],
            started: float) -> PlanResult:
    """The plan of ``problem`` refined from its first plan ``first`` along the ladder.

    Where a rung finds no trajectory within the limits (INFEASIBLE: a given duration
    below the rung's minimum time, which a finer rung reaches), the next rung is planned
    from its own starts, as the problem posed at that resolution would be.

    Args:
        plan_at: Plans a problem from an initial decision vector (None: its own starts).
        started: ``time.monotonic()`` when the first plan began: every rung shares the
            problem's time budget.

    Returns:
        The cheapest successful plan of the rungs solved (``first`` where the ladder has
        one rung; the last rung's result where none succeeded), with the evaluations and
        solve time of all and the start of ``first``.
    """
    options = problem.options
    best, iterations = first, first.iterations
    for k in ladder(options.interior_control_points, options.max_interior_control_points)[1:]:
        left = options.time_budget_s - (time.monotonic() - started)
        if left <= 0 or not (best.success or best.status is Status.INFEASIBLE):
            break
        rung = at_rung(problem, k, left)
        if not best.success:
            # No trajectory at the coarser rung (a given duration below its minimum
            # time, which a finer rung reaches): this rung from its own starts.
            best = plan_at(rung, None)
            iterations += best.iterations
            continue
        trajectory = best.trajectory
        result = plan_at(rung, rung.layout.warm_start(trajectory.reduced,
                                                      trajectory.durations))
        iterations += result.iterations
        if not result.success:
            break
        improvement = (best.cost - result.cost) / abs(best.cost)
        if result.cost < best.cost:
            best = result
        if improvement < options.refinement_tolerance:
            break
    return dataclasses.replace(best, iterations=iterations, start=first.start,
                               solve_time_s=time.monotonic() - started)
