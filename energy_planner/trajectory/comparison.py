"""A plan against the time-optimal baseline through the same waypoints (thesis 3.5,
Tables 3.2–3.11, with Ruckig in place of Reflexxes).

Both trajectories are judged by the same exact formulas (``evaluate.cost``) on the same
uniform grid density, once with Ruckig as fast as possible and once stretched to the
plan's duration (the comparison at equal time).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from energy_planner.errors import EnergyPlannerError
from energy_planner.trajectory import baseline, evaluate
from energy_planner.trajectory.problem import TrajectoryProblem
from energy_planner.trajectory.result import PlanResult


@dataclass(frozen=True)
class BaselineComparison:
    """Figures of the time-optimal baseline; NaN where a figure is not available.

    Attributes:
        available: Whether the time-optimal baseline could be computed at all.
        message: How it was made (e.g. that it stops at interior waypoints) or why not.
        time_optimal_duration_s, time_optimal_cost: Ruckig as fast as possible.
        equal_duration_cost: Ruckig stretched to the plan's duration.
        time_optimal_torque_ratio: Largest |τ|/τ_max of the time-optimal motion, which
            Ruckig does not limit.
    """

    available: bool
    message: str
    time_optimal_duration_s: float = math.nan
    time_optimal_cost: float = math.nan
    equal_duration_cost: float = math.nan
    time_optimal_torque_ratio: float = math.nan


def compare(problem: TrajectoryProblem, result: PlanResult) -> BaselineComparison:
    """Ruckig through the plan's waypoints (free positions and boundary derivatives as
    the plan chose them) with the same velocity and acceleration limits."""
    if result.trajectory is None:
        return BaselineComparison(False, 'no plan to compare with')
    robot = problem.robot
    trajectory = result.trajectory
    at = trajectory.sample(trajectory.waypoint_times)
    kwargs = dict(start_velocity=at.qd[0], start_acceleration=at.qdd[0],
                  goal_velocity=at.qd[-1], goal_acceleration=at.qdd[-1])
    try:
        fastest = baseline.time_optimal(robot, at.q, **kwargs)
    except EnergyPlannerError as error:
        return BaselineComparison(False, f'time-optimal baseline unavailable: {error}')
    samples = fastest.sample(evaluate.uniform_grid(fastest.duration))
    tau = evaluate.joint_torques(robot, samples.q, samples.qd, samples.qdd)
    figures = dict(
        time_optimal_duration_s=fastest.duration,
        time_optimal_cost=evaluate.cost(robot, problem.objective, samples, tau=tau),
        time_optimal_torque_ratio=float(np.abs(tau / robot.limits.torque).max()))
    message = fastest.message
    try:
        stretched = baseline.time_optimal(robot, at.q, duration=trajectory.duration, **kwargs)
        samples = stretched.sample(evaluate.uniform_grid(stretched.duration))
        figures['equal_duration_cost'] = evaluate.cost(robot, problem.objective, samples)
    except EnergyPlannerError as error:
        message += f'; no equal-duration comparison: {error}'
    return BaselineComparison(True, message, **figures)
