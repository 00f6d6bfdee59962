"""A scheduled cell task optimized at its execution time, with the pick point on the object.

The pick point follows the object: the motion is planned to the object's position at the
predicted pick time, and re-planned to its position at the planned pick time until the
two agree within the cell's ``pick_tolerance_m`` (at most ``PICK_ITERATIONS`` solves,
the first from the time-optimal motion to its pick point, each further one from the
previous one's motion). The pick's place in the motion, as a fraction of its duration,
is learned per robot and kind of task (from home or from the place pose), so that the
first guess is usually close.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np

from energy_planner.cell import Cell, ObjectArrival
from energy_planner.scheduling.cell_plan import TaskPlan
from energy_planner.scheduling.planning import Motion, Planner, PlanningFailed, TooShort
from energy_planner.trajectory import resolution
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.problem import Duration, TrajectoryProblem

log = logging.getLogger(__name__)

PICK_ITERATIONS = 3
# First guess of the pick's passing time as a fraction of the task's duration, until a
# robot's first planned task gives its own.
DEFAULT_PICK_FRACTION = 0.35


class TaskRealizer:
    """Optimizes the tasks of one cell and objective through ``planner``, and remembers
    every task it realized (a request repeated within a re-plan is answered from
    memory) and every robot's learned pick fraction."""

    def __init__(self, cell: Cell, objective: Objective, planner: Planner):
        self.cell = cell
        self.objective = objective
        self.planner = planner
        self._pick_fraction: dict[tuple, float] = {}      # (robot, from_home) → t_pick / T
        self._realized: dict[tuple, TaskPlan] = {}

    def pick_fraction(self, robot: int, from_home: bool) -> float:
        """The pick's passing time as a fraction of the duration, learned from the last
        task of this robot and kind (``DEFAULT_PICK_FRACTION`` before the first)."""
        return self._pick_fraction.get((robot, from_home), DEFAULT_PICK_FRACTION)

    def realize(self, arrival: ObjectArrival, robot: int, from_home: bool, start: float,
                duration: float, predicted: float) -> TaskPlan:
        """The task optimized at ``duration``, with the pick point on the object.

        Each further solve moves the pick point to where the object is at the planned
        pick, and starts from the previous solve's motion: the pick moved by the belt's
        travel in the change of the pick time, a few centimetres, so that motion is
        nearly feasible and nearly optimal (continuation). The first solve starts, in the
        same way, from the task realized at another start (a retime), else from the
        time-optimal motion (``_start``). A solve that fails from a motion of its own
        task is started again as the first one would be; a further solve that fails
        altogether keeps the previous motion, with its pick offset reported.

        Raises:
            TooShort: ``duration`` is below the time-optimal motion to the pick point.
            PlanningFailed, EnergyPlannerError: it could not be planned.
        """
        key = (robot, arrival.sequence, from_home, round(start, 6), round(duration, 6))
        if key in self._realized:
            return self._realized[key]
        cell = self.cell
        pick_time = start + self.pick_fraction(robot, from_home) * duration
        retimed = [t for k, t in self._realized.items() if k[:3] == key[:3] and k[4] == key[4]]
        kept = None
        for _ in range(PICK_ITERATIONS):
            pick = cell.object_position(arrival, pick_time)
            problem = cell.task_problem(robot, self.objective, from_home=from_home,
                                        arrival=arrival, pick=pick,
                                        duration=Duration.given(duration))
            warm = kept[0] if kept is not None else min(
                retimed, key=lambda t: abs(t.start_s - start)).motion if retimed else None
            try:
                motion = self._plan_from(problem, warm)
            except PlanningFailed:
                if kept is None:
                    raise
                log.info('%s, object %s: a further pick iteration failed; keeping the pick '
                         '%.1f mm from the object', cell.robots[robot].name, arrival.object_id,
                         1e3 * kept[3])
                break
            planned = start + float(motion.waypoint_times[cell.pick_waypoint])
            kept = (motion, problem, planned, cell.conveyor_in.speed * abs(planned - pick_time))
            pick_time = planned
            if kept[3] <= cell.pick_tolerance_m:
                break
        motion, problem, pick_time, offset = kept
        self._pick_fraction[(robot, from_home)] = (pick_time - start) / duration
        task = TaskPlan(arrival, robot, from_home, start, duration, pick_time,
                        cell.belt_coordinate(arrival, pick_time), offset, float(predicted),
                        motion, np.array([w.position for w in problem.waypoints]))
        self._realized[key] = task
        return task

    def _plan_from(self, problem: TrajectoryProblem, warm: Motion | None) -> Motion:
        """The solve of ``problem`` from ``warm`` (a motion of the same task); from
        ``_start`` where there is none, or the solve from it fails."""
        if warm is not None:
            try:
                return self.planner.plan(problem, warm)
            except PlanningFailed as error:
                log.info('a solve from a neighbouring motion failed (%s); starting again '
                         'from the time-optimal motion', error)
        return self.planner.plan(problem, self._start(problem))

    def _start(self, problem: TrajectoryProblem) -> Motion:
        """The motion a task's solve starts from where it has none of its own: the
        time-optimal one (of the first rung where the task's plans refine:
        ``resolution.unrefined``), time-scaled (feasible, where the default initial guess
        of a four-sector motion often is not); for the shared DC bus, the energy-loss optimum
        started from it. A motion's shared-bus loss never exceeds its energy loss
        (max(Σ_j p_j, 0) ≤ Σ_j max(p_j, 0)), so that start is already as good as the
        energy-loss schedule's motion, where a four-sector shared-bus solve from the
        time-scaled start often ends at its iteration budget near that start.

        Raises:
            TooShort: the problem's given duration is below the time-optimal one.
        """
        start = self.planner.plan(dataclasses.replace(
            resolution.unrefined(problem), objective=Objective.TIME,
            duration=Duration.free()), None)
        fastest = float(start.waypoint_times[-1])
        if problem.duration.value < fastest:
            raise TooShort(problem.duration.value, fastest)
        if self.objective is Objective.ENERGY_LOSS_SHARED_BUS:
            start = self.planner.plan(dataclasses.replace(problem,
                                                          objective=Objective.ENERGY_LOSS),
                                      start)
        return start
