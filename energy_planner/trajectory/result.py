"""What a plan returns: the piecewise B-spline trajectory and a result with a status.

Bad input raises (``errors``); a well-posed problem that cannot be solved is a result
whose status says why (as Ruckig's ``Result`` and toppra's return codes do).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from energy_planner.robot import Robot
from energy_planner.trajectory.collision import Clearance
from energy_planner.trajectory.evaluate import LimitRatios, SampledTrajectory
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.spline import SectorSpline


class Status(enum.Enum):
    SUCCESS = 'success'
    INFEASIBLE = 'infeasible'          # no point satisfies every limit
    TIMEOUT = 'timeout'                # the budget ran out before a feasible point
    NOT_CONVERGED = 'not_converged'    # the solver stopped without a feasible point
    CANCELED = 'canceled'


@dataclass(frozen=True)
class PlannedTrajectory:
    """A joint trajectory made of one B-spline per sector.

    Attributes:
        spline: The sectors' common B-spline basis.
        reduced: Per sector its reduced coordinates z_s, shape (m, dof) (``spline``).
        durations: T_s, shape (S,).
    """

    spline: SectorSpline
    reduced: tuple[np.ndarray, ...]
    durations: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.durations.sum())

    @property
    def waypoint_times(self) -> np.ndarray:
        """Passing time of each waypoint, shape (S + 1,)."""
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    def sample(self, t: np.ndarray) -> SampledTrajectory:
        """q, q̇, q̈ at times ``t`` (clamped to [0, duration]); shape (N,) → (N, dof)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        starts = self.waypoint_times
        sector = np.clip(np.searchsorted(starts, t, side='right') - 1, 0, len(self.durations) - 1)
        dof = self.reduced[0].shape[1]
        out = [np.empty((len(t), dof)) for _ in range(3)]
        for s, (z, T) in enumerate(zip(self.reduced, self.durations)):
            mask = sector == s
            if not mask.any():
                continue
            local = np.clip((t[mask] - starts[s]) / T, 0.0, 1.0)
            for r in range(3):
                out[r][mask] = self.spline.evaluation_matrix(local, r) @ z / T ** r
        return SampledTrajectory(t, *out)


@dataclass(frozen=True)
class PlanResult:
    """The outcome of ``optimizer.plan``.

    Attributes:
        status: SUCCESS only if every limit holds by the independent check.
        message: Why it stopped, in words.
        trajectory: The best feasible trajectory found (None if there is none).
        cost: The objective of ``trajectory`` by the exact formulas on a uniform grid of
            ``evaluate.REFEREE_SAMPLES`` points (not the optimizer's smoothed quadrature).
        objective: What was minimized.
        solve_time_s: Wall-clock time of the plan.
        iterations: Objective evaluations.
        termination: The solver's stopping reason.
        limits: Largest |value|/limit of ``trajectory`` by the independent check.
        boundary_error: Largest deviation from the given waypoint conditions.
        robot: The robot (with payload) the plan is for.
        decision: The decision vector of ``trajectory`` (``problem.DecisionLayout``), to
            warm-start a neighbouring problem.
        clearance: The smallest distance of a checked pair by the independent clearance
            check (``optimizer.check_clearance``), where collisions are checked, else None.
        collision_margin_m: The margin the plan keeps, or None (collisions not checked).
        start: The start the plan came from (``trajectory.starts``' names: the default
            guess, with its durations held or one sector stretched; ``initial[i]``, the
            i-th start given; a perturbed copy of the first), the basin a refined plan
            was found in; '' where there is no trajectory or it is not known.
    """

    status: Status
    message: str
    trajectory: PlannedTrajectory | None
    cost: float
    objective: Objective
    solve_time_s: float
    iterations: int
    termination: str
    limits: LimitRatios | None
    boundary_error: float
    robot: Robot
    decision: np.ndarray | None = None
    clearance: Clearance | None = None
    collision_margin_m: float | None = None
    start: str = ''

    @property
    def success(self) -> bool:
        return self.status is Status.SUCCESS

    @property
    def duration(self) -> float:
        return self.trajectory.duration if self.trajectory is not None else float('nan')
