"""Building a task's cost model C*(T) from its optimizations at four execution times
(thesis 4.3.3).

    T₁  just above the minimum feasible time T_min: the time-optimal solve with the same
        B-spline parameterization (without refinement: ``resolution.unrefined``) and
        every limit, torque included (objective TIME), gives T_min, and
        T₁ = (1 + T1_MARGIN) T_min.
        At T_min itself only the time-optimal motion is feasible: C* has a vertical
        tangent there (on P3 it drops by 29% within 0.2% of T_min) and no multipliers
        exist for the envelope theorem.
    T₂  argmin C*(T): the free-time solve
    T₄  a long time: ``t_max_s``, or ``long_time_factor`` · T₂
    T₃  (T₂ + T₄) / 2

At each Tᵢ the cost C*(Tᵢ) comes from the energy-optimal solve at that given duration and
its slope dC*/dT from the envelope theorem (``trajectory.sensitivity``); at an interior
free-time optimum the slope is zero. Solves continue from each other (T₁ from the
time-optimal motion, T₂ from T₁, T₃ from T₂, T₄ from T₃; each also tries the default
initial guess, solved as a cold start, and keeps the better), so that the samples lie on
one smooth branch of C*(T) rather than on whichever local minimum a cold start finds (the
jagged curve of thesis Fig. 4.4). If T₃ or T₄ turns out cheaper than T₂, the free-time
solve had stopped in a local minimum: it is continued from the cheaper sample and T₃, T₄
are placed anew. On the shared DC bus, a T₁ dearer than the per-joint energy-loss optimum
at T₁ (an upper bound of its cost) is solved again from that optimum.

Then one more solve at the midpoint of every gap between neighbouring samples wider than
INTERMEDIATE_GAP (the widest ``intermediate_samples``, default all three), continued from
the earlier of the two. The model interpolates the form's residuals between its samples
(``cost_model``), and over the gaps the four leave (T₂ to T₃ is half of [T₂, T₄]) C*(T)
changes shape where θ*(T) changes: on P1 of the shared benchmark a direct sweep rises 7%
above C*(T₂) between T₂ and T₃ and falls back. An intermediate solve that fails is left
out, and the model spans the wider gap.

Last, every sample that costs more than both of its neighbours in time is solved again,
continued from the later neighbour (each sample was continued from an earlier one), and
the cheaper of the two solves stays: a sample stuck in a local minimum stands out so, and
the model, which meets every sample, would carry it. A true bump of C*(T) costs one solve
and stays (P1).

The solves themselves come from a ``TaskSolver``: in process (``LocalSolver``) or over ROS
(the cost_model node asks trajectory_service).
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from energy_planner.errors import InfeasibleError
from energy_planner.scheduling.cost_model import (DEFAULT_VALUE_WEIGHT, CostModel,
                                                  CostSample, ModelForm, fit)
from energy_planner.trajectory import resolution
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import plan
from energy_planner.trajectory.problem import Duration, TrajectoryProblem
from energy_planner.trajectory.sensitivity import duration_slope

DEFAULT_LONG_TIME_FACTOR = 3.0
T1_MARGIN = 0.01
# T₂ closer than this (relative) to T₁ means the free-time optimum sits at the minimum
# time: its slope is not zero and must be computed.
BOUNDARY_OPTIMUM = 0.01
# Neighbouring samples further apart than this, relative to the earlier time, get an
# intermediate sample at their midpoint (T₁ and a T₂ at the minimum time do not).
INTERMEDIATE_GAP = 0.05
# The four samples leave at most three gaps.
MAX_INTERMEDIATE = 3
DEFAULT_INTERMEDIATE_SAMPLES = MAX_INTERMEDIATE

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Solve:
    """One optimization as the builder sees it.

    Attributes:
        duration_s: The execution time.
        cost: C*(duration) by the exact formulas.
        slope: dC*/dT there (NaN when not computed).
        sector_durations_s: How the time was split between sectors (thesis's T' = γT).
        warm_start: Whatever the solver needs to start a neighbouring solve from this one.
    """

    duration_s: float
    cost: float
    slope: float
    sector_durations_s: tuple
    warm_start: object = None


class SolveFailed(Exception):
    """A solve of the build did not succeed; the message says which and why."""


class TaskSolver(Protocol):
    def minimum_time(self, problem: TrajectoryProblem) -> Solve: ...

    def free_time(self, problem: TrajectoryProblem, warm: Solve | None = None) -> Solve: ...

    def at_duration(self, problem: TrajectoryProblem, duration_s: float,
                    warm: Solve | None) -> Solve: ...


@dataclass(frozen=True)
class BuildProgress:
    stage: int              # 1 … 4: Tᵢ just solved; INTERMEDIATE_STAGE: a sample between
    execution_time_s: float
    cost: float
    fraction: float         # of the build's solves done, 0 … 1


INTERMEDIATE_STAGE = 5


def build_cost_model(problem: TrajectoryProblem, solver: TaskSolver, *,
                     t_max_s: float | None = None,
                     long_time_factor: float = DEFAULT_LONG_TIME_FACTOR,
                     value_weight: float = DEFAULT_VALUE_WEIGHT,
                     intermediate_samples: int = DEFAULT_INTERMEDIATE_SAMPLES,
                     progress: Callable[[BuildProgress], None] | None = None) -> CostModel:
    """C*(T) of the task ``problem`` defines (its duration is ignored), from T₁ … T₄ and
    up to ``intermediate_samples`` (0 … MAX_INTERMEDIATE; 0: the thesis's four) between.

    Raises:
        SolveFailed: a solve failed (which one, and why).
        InfeasibleError: ``t_max_s`` does not exceed the free-time optimum.
    """
    form = ModelForm.for_objective(problem.objective)
    if not 0 <= intermediate_samples <= MAX_INTERMEDIATE:
        raise ValueError(f'intermediate_samples must be in 0..{MAX_INTERMEDIATE}')
    planned = 4 + intermediate_samples

    def report(stage, solve, done=None):
        if progress is not None:
            progress(BuildProgress(stage, solve.duration_s, solve.cost,
                                   (stage if done is None else done) / planned))

    fastest = solver.minimum_time(problem)
    t1_s = (1.0 + T1_MARGIN) * fastest.duration_s
    if t_max_s is not None and t_max_s <= t1_s:
        # Known before the other solves: they would only confirm it.
        raise InfeasibleError('t_max_s', f'{t_max_s:.4g} s does not exceed T1 = {t1_s:.4g} s, '
                                         f'just above the minimum execution time')
    t1 = solver.at_duration(problem, t1_s, fastest)
    if problem.objective is Objective.ENERGY_LOSS_SHARED_BUS:
        t1 = _within_the_per_joint_bound(problem, solver, t1, fastest)
    report(1, t1)
    t2 = _least_energy(problem, solver, t1, solver.free_time(problem, t1))
    report(2, t2)
    t3, t4 = _long_times(problem, solver, t2, t_max_s, long_time_factor)
    cheaper = min((t3, t4), key=lambda s: s.cost)
    if cheaper.cost < t2.cost:
        # The free-time solve stopped in a local minimum: continue it from the cheaper
        # sample, and place T3, T4 from the better T2.
        t2 = _least_energy(problem, solver, t1, solver.free_time(problem, cheaper))
        report(2, t2)
        t3, t4 = _long_times(problem, solver, t2, t_max_s, long_time_factor)
    report(3, t3)
    gaps = _gaps((t1, t2, t3, t4), intermediate_samples)
    planned = 4 + len(gaps)
    report(4, t4)
    between = []
    for done, (earlier, later) in enumerate(gaps, start=5):
        midpoint = 0.5 * (earlier.duration_s + later.duration_s)
        try:
            between.append(solver.at_duration(problem, midpoint, earlier))
        except SolveFailed as error:
            log.warning('cost model: the intermediate sample is left out: %s', error)
            continue
        report(INTERMEDIATE_STAGE, between[-1], done)
    solves = _without_spikes(problem, solver, [t1, t2, t3, t4, *between])
    samples = [CostSample(s.duration_s, s.cost, s.slope) for s in solves]
    return fit(form, samples, value_weight=value_weight)


def _within_the_per_joint_bound(problem, solver, t1: Solve, fastest: Solve) -> Solve:
    """The shared-DC-bus T₁ sample held to its upper bound, the per-joint energy-loss
    optimum at T₁ (continued from the time-optimal solve like T₁ itself).

    max(Σ_j P_j, 0) ≤ Σ_j max(P_j, 0): on the shared bus every trajectory costs at most
    its per-joint energy loss, so a T₁ dearer than the per-joint optimum lies on a
    dearer branch, and so would every sample continued from it. It is solved again from
    the per-joint solve, and the cheaper of the two stays. (A solve that ends at its time
    budget, as on a loaded machine, can stop on such a branch.) Where the per-joint solve
    fails, T₁ stays as it is."""
    per_joint = dataclasses.replace(problem, objective=Objective.ENERGY_LOSS)
    try:
        bound = solver.at_duration(per_joint, t1.duration_s, fastest)
        if t1.cost <= bound.cost:
            return t1
        log.info('cost model: T1 = %.4g s costs %.6g on the shared bus, more than the '
                 'per-joint optimum %.6g there: solved again from it', t1.duration_s,
                 t1.cost, bound.cost)
        again = solver.at_duration(problem, t1.duration_s, bound)
    except SolveFailed as error:
        log.warning('cost model: T1 stays unchecked against the per-joint bound: %s', error)
        return t1
    return again if again.cost < t1.cost else t1


def _without_spikes(problem, solver, solves: list[Solve]) -> list[Solve]:
    """``solves`` with each one dearer than both neighbours in time solved again from the
    later neighbour, where that is cheaper (same order; a failed re-solve keeps the
    first). Passes repeat while one changes a sample, since a repaired sample can leave
    its neighbour a spike; each sample is solved again at most once."""
    out = list(solves)
    order = sorted(range(len(out)), key=lambda i: out[i].duration_s)
    tried, changed = set(), True
    while changed:
        changed = False
        for before, i, after in zip(order, order[1:], order[2:]):
            if i in tried or out[i].cost <= max(out[before].cost, out[after].cost):
                continue
            tried.add(i)
            try:
                again = solver.at_duration(problem, out[i].duration_s, out[after])
            except SolveFailed as error:
                log.warning('cost model: the sample stays as it was: %s', error)
                continue
            if again.cost < out[i].cost:
                out[i], changed = again, True
    return out


def _gaps(solves, most: int) -> list[tuple[Solve, Solve]]:
    """The ``most`` widest pairs of neighbouring solves in time further apart than
    INTERMEDIATE_GAP (relative), in time order."""
    ordered = sorted(solves, key=lambda s: s.duration_s)
    gaps = [(a, b) for a, b in zip(ordered, ordered[1:])
            if b.duration_s - a.duration_s > INTERMEDIATE_GAP * a.duration_s]
    widest = sorted(gaps, key=lambda g: g[0].duration_s - g[1].duration_s)[:most]
    return sorted(widest, key=lambda g: g[0].duration_s)


def _least_energy(problem, solver, t1: Solve, free: Solve) -> Solve:
    """The T2 sample: the free-time optimum with its slope (zero inside the range; at the
    minimum time, the envelope slope of the given-duration problem there)."""
    if free.duration_s < t1.duration_s * (1.0 + BOUNDARY_OPTIMUM):
        return solver.at_duration(problem, free.duration_s, free)
    return dataclasses.replace(free, slope=0.0)


def _long_times(problem, solver, t2: Solve, t_max_s, long_time_factor) -> tuple[Solve, Solve]:
    """The T3 and T4 samples, continued from T2."""
    t_long = t_max_s if t_max_s is not None else long_time_factor * t2.duration_s
    if t_long <= t2.duration_s:
        raise InfeasibleError('t_max_s', f'{t_long:.4g} s does not exceed the least-energy '
                                         f'execution time {t2.duration_s:.4g} s')
    t3 = solver.at_duration(problem, 0.5 * (t2.duration_s + t_long), t2)
    return t3, solver.at_duration(problem, t_long, t3)


class LocalSolver:
    """Solves with ``optimizer.plan``: in this process, or on the processes of ``pool``
    (a ``trajectory.solver_process.SolverPool``), which solves a sample's two starts at
    once and gives the same samples."""

    def __init__(self, time_budget_s: float | None = None, pool=None):
        self.time_budget_s = time_budget_s
        self.pool = pool

    def _options(self, problem):
        if self.time_budget_s is None:
            return problem
        options = dataclasses.replace(problem.options, time_budget_s=self.time_budget_s)
        return dataclasses.replace(problem, options=options)

    def _solve(self, problem, what, initial=None) -> Solve:
        problem = self._options(problem)
        result = (plan if self.pool is None else self.pool.plan)(problem, initial=initial)
        if not result.success:
            raise SolveFailed(f'{what}: {result.status.value}: {result.message}')
        slope = float('nan')
        if problem.duration.value is not None and problem.objective is not Objective.TIME:
            slope = duration_slope(resolution.solved_problem(problem, result),
                                   result.decision).slope
        trajectory = result.trajectory
        return Solve(trajectory.duration, result.cost, slope, tuple(trajectory.durations),
                     (trajectory.reduced, trajectory.durations))

    def minimum_time(self, problem):
        timed = dataclasses.replace(resolution.unrefined(problem), objective=Objective.TIME,
                                    duration=Duration.free())
        return self._solve(timed, 'minimum time (T1)')

    def free_time(self, problem, warm=None):
        free = problem.with_duration(Duration.free())
        return self._solve(free, 'free time (T2)', self._initial(free, warm))

    def at_duration(self, problem, duration_s, warm):
        fixed = problem.with_duration(Duration.given(duration_s))
        return self._solve(fixed, f'duration {duration_s:.4g} s', self._initial(fixed, warm))

    @staticmethod
    def _initial(problem, warm):
        """[warm start, the default guess (cold)], or None (the default start) without a
        warm start."""
        if warm is None or warm.warm_start is None:
            return None
        reduced, durations = warm.warm_start
        return [problem.layout.warm_start(reduced, np.asarray(durations)), None]
