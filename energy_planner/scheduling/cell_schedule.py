"""Online energy-optimal scheduling of a pick-and-place cell (thesis 4.4, and the on-line
scheduling the thesis names as future work).

Objects arrive on conveyor 1 (``cell.ObjectArrival``). On every re-plan, at cell time
``now``:

1. Tasks that start before ``now + commit_lead_s`` are committed: they keep their robot,
   times and trajectory, and their robot is busy until they finish, at its place pose.
2. Every other object becomes a task of the dynamic program (``scheduler.schedule``):
   robot i may take object j if j is in its picking area while i is free (the start
   window, ``Cell.start_window``, cut to the robot's free time and to ``now +
   commit_lead_s``); its cost is the cost model C*(T) of the robot's task — from its
   home for a robot that has not moved yet (the thesis's extra state), from its place
   pose otherwise. Idle time costs the holding power of the place pose. Objects that no
   robot can take in time are reported, with the reason; nothing else is dropped.
3. Each scheduled task is optimized at its chosen execution time T (the energy of the
   schedule is that of these trajectories, not of the models). The pick point follows
   the object: the motion is planned to the object's position at the predicted pick
   time, and re-planned to its position at the planned pick time until the two agree
   within the cell's ``pick_tolerance_m`` (at most ``PICK_ITERATIONS`` solves, the
   first from the time-optimal motion to its pick point, each further one from the
   previous one's motion; the pick's place in the motion is learned per robot and kind
   of task, so that the first guess is usually close). Cost models are built for the
   nominal pick point, so the dynamic program's least duration of each pair depends on
   the start: the model's T_min scaled to the object's pick point at that start
   (``pick_time``). Where that estimate errs, a T below the time-optimal motion to the
   object's own pick point becomes (1 + ``SLOWER_MARGIN``) times that minimum where the
   robot's next task leaves the time; where it does not, the dynamic program is solved
   again with that least duration for the pair (at most ``DURATION_ROUNDS`` times).
4. Timelines: each robot holds its home pose until its first task, then runs its tasks
   and holds its place pose between them; idle energy is the holding energy
   (``evaluate.idle_energy``) of every interval without motion over the schedule's
   horizon.
5. The robots share space: during every tentative task's motion, its robot's
   timeline is checked against every other robot's (``collision.min_distance_between``
   at the instants k·Δt of the cell clock, Δt the cell's sample period, both timelines
   interpolated linearly). A distance d below the collision margin m plus
   ``CLEARANCE_SLACK_M`` at time t between robots a and b is a conflict of the
   tentative tasks moving at t, taken later-starting first (committed ones are already
   executing and stay as they are). It is resolved by, in this order:
   (a) retiming: delaying the task to the earliest start s' that clears — candidates the
       end of the other robot's conflicting motion, every ``RETIME_STEP_S`` after its
       start and the latest start — with s' in its start window (``Cell.start_window``
       cut to the robot's free time and the commit lead) and s' + T before its robot's
       next task; each candidate is screened with the motion shifted in time (its
       robot holding its rest pose until s'), then the task is optimized again at s'
       (the pick point follows the object), so the next round checks the real motion;
   (b) reassigning: the object to another robot, at the earliest start in that robot's
       window where the task fits between its tasks (T clipped to its cost models'
       range), once per object;
   (c) dropping the task: reported in ``CellSchedule.unscheduled`` with the robot, the
       other robot, t and d.
   A robot's first tentative task starts from home if it has not moved yet, every other
   one from its place pose: a task that gains or loses that place through (b) or (c) is
   optimized again from its new rest pose. After ``RESOLVE_ROUNDS`` rounds, each
   remaining conflict drops its task, so no tentative motion comes closer than the
   margin to another robot at those instants. Every pair of robots is then checked at
   the same instants over the whole horizon (``CellSchedule.robot_clearance``); what
   remains below the margin (between committed tasks, or robots holding still) is
   reported in ``CellSchedule.conflicts``.

The baseline (thesis Table 4.1, "Reflexxes"): every task through the same joint
waypoints by the time-optimal jerk-limited trajectory (Ruckig), timed so that it picks
at the same moment as ours, with the idle energy of the same horizon counted (the
thesis left it out as α).

With a ``cell_journal.CellJournal`` every accepted arrival and every commit is written
durably before it takes effect, and a new scheduler on the same journal resumes where
the old one stopped.

The core is pure Python; the scheduler node supplies ROS-backed ``ModelSource`` and
``Planner``.
"""
from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from energy_planner.cell import Cell, ObjectArrival
from energy_planner.errors import EnergyPlannerError
from energy_planner.scheduling.build import LocalSolver, SolveFailed, build_cost_model
from energy_planner.scheduling.cell_journal import CellJournal, motion_arrays
from energy_planner.scheduling.cost_model import CostModel
from energy_planner.scheduling.pick_time import ESTIMATE_STARTS, PickTimes
from energy_planner.scheduling.scheduler import (AssumptionError, RobotTask,
                                                 SchedulingProblem, schedule)
from energy_planner.trajectory import evaluate
from energy_planner.trajectory.baseline import time_optimal
from energy_planner.trajectory.collision import min_distance_between
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import plan
from energy_planner.trajectory.problem import Duration, TrajectoryProblem

log = logging.getLogger(__name__)

PICK_ITERATIONS = 3
# First guess of the pick's passing time as a fraction of the task's duration, until a
# robot's first planned task gives its own.
DEFAULT_PICK_FRACTION = 0.35
# A task the dynamic program gave less time than the time-optimal motion to its pick
# point takes (cost models are built for the nominal pick point) is planned at this much
# more than that minimum, where its robot has the time: the longer duration moves the
# pick point, and its minimum time with it.
SLOWER_MARGIN = 0.05
# Where the robot has not the time, the dynamic program is solved again with those
# objects' least durations: at most this many times in all.
DURATION_ROUNDS = 3
# Conflict resolution between robots (module docstring, point 5). Each round resolves
# one conflict with one change and costs a clearance check of every tentative motion
# plus up to PICK_ITERATIONS solves: twelve let about four conflicts each take a retime,
# a second retime after the re-planned pick moved, and a reassignment; conflicts left
# after them drop their tasks.
RESOLVE_ROUNDS = 12
# The grid of retime candidates [s]: each costs a clearance check of the shifted
# motion (about 1 ms per sample and robot pair); at the belt's 0.1 m/s a quarter second
# moves the pick 2.5 cm.
RETIME_STEP_S = 0.25
# Tentative motions keep this much more than the collision margin on the sample grid
# [m]: between grid points the interpolated timelines come closer than at them, by
# about ½ d̈ (Δt/2)² near a closest approach (a fraction of a millimetre at the tests'
# Δt = 0.05 s, d̈ the second derivative of the distance).
CLEARANCE_SLACK_M = 0.002
# A retime candidate is first checked on every SCREEN_STRIDE-th point of the cell's
# sample grid: most candidates collide over several of them (robots overlap by
# centimetres for tenths of a second), so they are rejected at a quarter of the cost;
# the rest are checked on the full grid.
SCREEN_STRIDE = 4


# --- what the scheduler is given --------------------------------------------------------------

@dataclass(frozen=True)
class Motion:
    """An optimized motion.

    Attributes:
        samples: q, q̇, q̈ from t = 0 to its duration.
        torques: The planned joint torques at the samples, shape (N, dof).
        cost: Its energy by the exact formulas.
        waypoint_times: When it passes each waypoint [s from its start].
        warm_start: Whatever the planner needs to continue from it.
    """

    samples: evaluate.SampledTrajectory
    torques: np.ndarray
    cost: float
    waypoint_times: np.ndarray
    warm_start: object = None


class PlanningFailed(Exception):
    """A task's optimization failed; the message says why."""


class TooShort(PlanningFailed):
    """A task's given duration is below the minimum time of its motion to the pick point
    it has (the cost model's T_min is that of the nominal pick point)."""

    def __init__(self, duration_s: float, minimum_s: float):
        super().__init__(f'infeasible: {duration_s:.4g} s is shorter than the time-optimal '
                         f'motion to this pick point, {minimum_s:.4g} s')
        self.minimum_s = minimum_s


class ModelSource(Protocol):
    def model(self, problem: TrajectoryProblem, task_id: str) -> CostModel: ...


class Planner(Protocol):
    def plan(self, problem: TrajectoryProblem, warm: Motion | None) -> Motion: ...


class LocalModels:
    """Cost models built in this process (``build.build_cost_model``), kept per task."""

    def __init__(self, long_time_factor: float):
        self.long_time_factor = long_time_factor
        self._models: dict[str, CostModel] = {}

    def model(self, problem, task_id):
        if task_id not in self._models:
            try:
                self._models[task_id] = build_cost_model(
                    problem, LocalSolver(), long_time_factor=self.long_time_factor)
            except SolveFailed as error:
                raise PlanningFailed(f'cost model {task_id!r}: {error}') from None
        return self._models[task_id]


class LocalPlanner:
    """Motions from ``optimizer.plan`` in this process."""

    def __init__(self, sample_period_s: float):
        self.sample_period_s = sample_period_s

    def plan(self, problem, warm):
        initial = None
        if warm is not None and warm.warm_start is not None:
            reduced, durations = warm.warm_start
            initial = [problem.layout.warm_start(reduced, durations),
                       problem.layout.initial_guess()]
        result = plan(problem, initial=initial)
        if not result.success:
            raise PlanningFailed(f'{result.status.value}: {result.message}')
        trajectory = result.trajectory
        samples = trajectory.sample(evaluate.periodic_grid(trajectory.duration,
                                                           self.sample_period_s))
        torques = evaluate.joint_torques(result.robot, samples.q, samples.qd, samples.qdd)
        return Motion(samples, torques, result.cost, trajectory.waypoint_times,
                      (trajectory.reduced, trajectory.durations))


# --- what it produces -------------------------------------------------------------------------

@dataclass(frozen=True)
class TaskPlan:
    """One object's task as planned.

    Attributes:
        arrival: The object.
        robot: Index of the robot in ``cell.robots``.
        from_home: The robot's first motion, from its home pose.
        start_s, duration_s: On the cell's clock [s].
        pick_time_s: When the tool reaches the object [s, cell clock].
        pick_coordinate: Belt coordinate of the object at the pick [m] (inside the
            picking area or not).
        pick_offset_m: How far the object is from the planned grasp point at the pick
            (≤ ``cell.pick_tolerance_m`` unless the iterations ran out).
        predicted_energy: C*(duration) of the cost model.
        motion: The optimized motion.
        waypoints: Its joint waypoints, shape (5, dof) (for the baseline).
        committed: Started, or about to: no longer re-planned.
    """

    arrival: ObjectArrival
    robot: int
    from_home: bool
    start_s: float
    duration_s: float
    pick_time_s: float
    pick_coordinate: float
    pick_offset_m: float
    predicted_energy: float
    motion: Motion
    waypoints: np.ndarray
    committed: bool = False

    @property
    def finish_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def object_id(self) -> str:
        return self.arrival.object_id

    @property
    def realized_energy(self) -> float:
        return self.motion.cost


@dataclass(frozen=True)
class Unschedulable:
    arrival: ObjectArrival
    reason: str


@dataclass(frozen=True)
class Timeline:
    """A robot's whole motion: samples on the cell's clock and the planned torques."""

    samples: evaluate.SampledTrajectory
    torques: np.ndarray

    @property
    def t(self):
        return self.samples.t

    @property
    def q(self):
        return self.samples.q

    @property
    def qd(self):
        return self.samples.qd


@dataclass(frozen=True)
class RobotClearance:
    """How close two robots' timelines come: ``distance`` [m] at ``time`` [s, cell
    clock] between their bodies ``pair``; ``margin`` the collision margin."""

    robots: tuple[str, str]
    distance: float
    time: float
    pair: tuple[str, str]
    margin: float


@dataclass(frozen=True)
class CellSchedule:
    """The cell's plan after a re-plan.

    Attributes:
        objective: What the tasks minimize.
        tasks: Every planned task (committed ones included), by start time.
        unscheduled: Objects no robot can take, with the reason.
        timelines: Per robot name (none without tasks).
        horizon: [begin, end] of the energy accounting [s, cell clock].
        predicted_energy, realized_energy: Σ over the tasks of C*(T) and of the
            optimized trajectories' energy.
        idle_energy: Holding still between motions over the horizon.
        baseline_motion_energy, baseline_idle_energy: The time-optimal baseline's.
        missing_sequences, duplicate_sequences: Detected in the arrivals.
        robot_clearance: Per pair of robots with collision models, the smallest distance
            between them over the horizon and when (``RobotClearance``).
        optimal: False when the instance violated an assumption of the thesis (the
            schedule is feasible, optimal only under the assumptions); see ``message``.
        message: What happened, in words.
    """

    objective: Objective
    tasks: tuple[TaskPlan, ...]
    unscheduled: tuple[Unschedulable, ...]
    timelines: dict
    horizon: tuple[float, float]
    predicted_energy: float
    realized_energy: float
    idle_energy: float
    baseline_motion_energy: float
    baseline_idle_energy: float
    missing_sequences: tuple[int, ...]
    duplicate_sequences: tuple[int, ...]
    optimal: bool
    message: str
    robot_clearance: tuple = ()

    @property
    def conflicts(self) -> tuple:
        """The robot pairs that come closer than the collision margin."""
        return tuple(c for c in self.robot_clearance if c.distance < c.margin)

    @property
    def total_energy(self) -> float:
        return self.realized_energy + self.idle_energy

    @property
    def baseline_energy(self) -> float:
        return self.baseline_motion_energy + self.baseline_idle_energy


@dataclass(frozen=True)
class _Conflict:
    """A tentative task's motion closer to robot ``other`` than the collision margin plus
    ``CLEARANCE_SLACK_M``.

    Attributes:
        task: The tentative task.
        other: The other robot's index.
        clearance: The closest approach during the motion (the task's robot first).
        other_task: What the other robot is doing then (None: holding still).
    """

    task: TaskPlan
    other: int
    clearance: RobotClearance
    other_task: TaskPlan | None

    @property
    def movable(self) -> list[TaskPlan]:
        """The conflict's tentative tasks, the later-starting first."""
        tasks = [self.task]
        if self.other_task is not None and not self.other_task.committed:
            tasks.append(self.other_task)
        return sorted(tasks, key=lambda t: t.start_s, reverse=True)

    def opponent(self, task: TaskPlan) -> int:
        """The robot that ``task`` (one of the conflict's) comes too close to."""
        return self.other if task is self.task else self.task.robot

    def __str__(self) -> str:
        c = self.clearance
        return (f'{c.robots[0]} and {c.robots[1]} {c.distance:.3f} m apart at {c.time:.2f} s '
                f'(margin {c.margin:.3f} m)')


def _duration_range(model: CostModel, first: CostModel | None) -> tuple[float, float]:
    """[T_min, T_max] of a robot's next task: its cost model's range, cut to that of its
    first-motion model ``first`` while it may still start from home."""
    if first is None:
        return model.t_min_s, model.t_max_s
    return max(model.t_min_s, first.t_min_s), min(model.t_max_s, first.t_max_s)


def _replaced(tasks, old: TaskPlan, new: TaskPlan) -> list[TaskPlan]:
    """``tasks`` with ``old`` (by identity) replaced by ``new``, by start time."""
    return sorted((new if t is old else t for t in tasks), key=lambda t: t.start_s)


# --- the scheduler ----------------------------------------------------------------------------

class CellScheduler:
    """The online scheduler of one cell and objective (see the module docstring)."""

    def __init__(self, cell: Cell, objective: Objective, models: ModelSource,
                 planner: Planner, *, n_time_points: int | None = None,
                 commit_lead_s: float | None = None, journal: CellJournal | None = None):
        if objective is Objective.TIME:
            raise ValueError('a cell is scheduled for an energy objective, not time')
        self.cell = cell
        self.objective = objective
        self.models = models
        self.planner = planner
        self.n_time_points = n_time_points or cell.n_time_points
        self.commit_lead_s = cell.commit_lead_s if commit_lead_s is None else commit_lead_s
        self.arrivals: dict[int, ObjectArrival] = {}
        self.missing: set[int] = set()
        self.duplicates: list[int] = []
        self.committed: list[TaskPlan] = []
        self.tentative: list[TaskPlan] = []
        self._pick_fraction: dict[tuple, float] = {}      # (robot, from_home) → t_pick / T
        self._realized: dict[tuple, TaskPlan] = {}
        self._pick_times = PickTimes(cell)
        self.journal = None
        if journal is not None:
            self._restore(journal)
        self.journal = journal

    def _restore(self, journal: CellJournal) -> None:
        """The arrivals and committed tasks of an earlier run (``cell_journal``)."""
        arrivals, commits = journal.load()
        for arrival in arrivals:
            self.add(arrival)
        for c in commits:
            samples, torques = motion_arrays(c)
            motion = Motion(samples, torques, float(c['cost']), np.array(c['waypoint_times']))
            self.committed.append(TaskPlan(
                self.arrivals[int(c['sequence'])], int(c['robot']), bool(c['from_home']),
                float(c['start_s']), float(c['duration_s']), float(c['pick_time_s']),
                float(c['pick_coordinate']), float(c['pick_offset_m']),
                float(c['predicted_energy']), motion, np.array(c['waypoints']),
                committed=True))

    # --- arrivals --------------------------------------------------------------------------

    def add(self, arrival: ObjectArrival) -> str | None:
        """Accept an arrival; a duplicate sequence number is refused, a gap remembered.
        Returns a warning for the log, or None."""
        seq = arrival.sequence
        if seq in self.arrivals:
            self.duplicates.append(seq)
            return f'duplicate sequence {seq} (object {arrival.object_id!r}) ignored'
        if self.journal is not None:
            self.journal.arrival(arrival)
        warning = None
        if self.arrivals:
            last = max(self.arrivals)
            if seq > last + 1:
                gap = set(range(last + 1, seq))
                self.missing |= gap
                warning = f'sequence gap: {min(gap)}..{max(gap)} missing before {seq}'
        self.missing.discard(seq)
        self.arrivals[seq] = arrival
        return warning

    # --- re-planning -----------------------------------------------------------------------

    def replan(self, now: float) -> CellSchedule:
        """Commit what starts before ``now + commit_lead_s``, schedule the rest, and
        optimize the scheduled tasks (see the module docstring)."""
        lead = now + self.commit_lead_s
        for task in self.tentative:
            if task.start_s < lead:
                if self.journal is not None:
                    self.journal.commit(task)
                self.committed.append(dataclasses.replace(task, committed=True))
        done = {t.arrival.sequence for t in self.committed}
        pending = [a for s, a in sorted(self.arrivals.items()) if s not in done]
        tasks, unscheduled, optimal, message = self._schedule(pending, lead)
        tasks, notes = self._resolve(tasks, unscheduled, lead)
        self.tentative = tasks
        return self._result(unscheduled, optimal, '; '.join(m for m in [message, *notes] if m))

    def _task_id(self, robot: int, from_home: bool) -> str:
        where = 'home' if from_home else 'place'
        return (f'{self.cell.cell_id}/{self.cell.robots[robot].name}/from_{where}/'
                f'{self.objective.value}')

    def _model(self, robot: int, from_home: bool) -> CostModel:
        problem = self.cell.task_problem(robot, self.objective, from_home=from_home)
        return self.models.model(problem, self._task_id(robot, from_home))

    def _robot_states(self) -> tuple[list[float], list[bool]]:
        """Per robot: when it is free (its last committed task's finish; −inf without
        one) and whether it is still at home (no committed task)."""
        free_from, at_home = [], []
        for i in range(len(self.cell.robots)):
            mine = [t for t in self.committed if t.robot == i]
            free_from.append(max((t.finish_s for t in mine), default=-math.inf))
            at_home.append(not mine)
        return free_from, at_home

    def _start_window(self, robot, arrival, free_from, lead):
        """The starts open to robot ``robot`` for ``arrival``: [max(t_in, free_from,
        lead), t_out] of ``Cell.start_window``. Returns (window, None), or (None, the
        reason) when it is empty."""
        name = self.cell.robots[robot].name
        window = self.cell.start_window(robot, arrival)
        if window is None:
            return None, f'{name}: the belt stands still outside its area'
        lo, hi = max(window[0], free_from, lead), window[1]
        if hi < lo:
            return None, (f'{name}: leaves the picking area at {hi:.2f} s, before the robot '
                          f'can start ({lo:.2f} s)')
        return (lo, hi), None

    def _schedule(self, pending, lead):
        cell = self.cell
        if not pending:
            return [], [], True, 'nothing to schedule'
        free_from, at_home = self._robot_states()
        reasons, windows = {}, {}
        for j, arrival in enumerate(pending):
            for i in range(len(cell.robots)):
                window, reason = self._start_window(i, arrival, free_from[i], lead)
                if window is None:
                    reasons.setdefault(j, []).append(reason)
                else:
                    windows[(i, j)] = window
        origin = min((w[0] for w in windows.values()), default=lead)
        models, failed = {}, {}
        for i in sorted({i for i, _ in windows}):
            try:
                models[i] = (self._model(i, False), self._model(i, True) if at_home[i]
                             else None)
            except (PlanningFailed, EnergyPlannerError) as error:
                failed[i] = f'{cell.robots[i].name}: no cost model: {error}'
                log.error('%s', failed[i])
        for (i, j) in windows:
            if i in failed:
                reasons.setdefault(j, []).append(failed[i])
        usable = {(i, j): w for (i, j), w in windows.items() if i not in failed}
        least = {(i, j): self._least_duration(i, pending[j], window, models[i], origin)
                 for (i, j), window in usable.items()}
        idle_power = tuple(evaluate.idle_energy(r.robot, r.place_configuration, 1.0,
                                                self.objective) for r in cell.robots)
        # Per (robot, object): at least this duration, where the time-optimal motion to the
        # object's own pick point took longer than the estimate (``TooShort``).
        minimum = {}
        for attempt in range(DURATION_ROUNDS):
            why = {j: list(r) for j, r in reasons.items()}
            pairs = self._robot_tasks(usable, models, least, minimum, origin, why)
            unscheduled = [Unschedulable(pending[j], '; '.join(r)) for j, r in why.items()
                           if not any(k[1] == j for k in pairs)]
            if not pairs:
                return [], unscheduled, True, 'no object can be taken by any robot'
            completion = max(p.start_max + p.max_duration for p in pairs.values())
            problem = SchedulingProblem(len(cell.robots), len(pending), pairs, completion,
                                        self.n_time_points, idle_power)
            optimal, message = True, ''
            try:
                result = schedule(problem, allow_unscheduled=True)
            except AssumptionError as error:
                optimal, message = False, str(error)
                log.warning('%s', message)
                result = schedule(problem, check=False, allow_unscheduled=True)
            planned = {t.task for t in result.tasks}
            unscheduled += [Unschedulable(pending[u.task], u.reason) for u in result.unscheduled
                            if u.task not in planned and
                            all(x.arrival is not pending[u.task] for x in unscheduled)]
            tasks, longer = [], {}
            chosen = sorted(result.tasks, key=lambda t: t.start_s)
            for n, t in enumerate(chosen):
                arrival, from_home = pending[t.task], t.first_motion and at_home[t.robot]
                next_start = min((origin + u.start_s for u in chosen[n + 1:]
                                  if u.robot == t.robot), default=math.inf)
                try:
                    tasks.append(self._realize_scheduled(t, arrival, from_home,
                                                         origin + t.start_s, next_start,
                                                         pairs[(t.robot, t.task)]))
                except (PlanningFailed, EnergyPlannerError) as error:
                    if isinstance(error, TooShort) and attempt + 1 < DURATION_ROUNDS:
                        longer[(t.robot, t.task)] = (1.0 + SLOWER_MARGIN) * error.minimum_s
                        continue
                    unscheduled.append(Unschedulable(
                        arrival, f'{cell.robots[t.robot].name}: the task at T = '
                                 f'{t.duration_s:.3g} s could not be planned: {error}'))
            if not longer:
                break
            # Schedule again with those objects' least durations.
            log.info('scheduling again: %d tasks need longer than their cost models allow',
                     len(longer))
            minimum.update(longer)
        return tasks, unscheduled, optimal, message or result.message

    def _robot_tasks(self, windows, models, least, minimum, origin, why) -> dict:
        """The dynamic program's pairs (i, j) → RobotTask of the start ``windows``, times
        from ``origin``: durations in the range of robot i's models, at least
        ``minimum[(i, j)]`` and the pick point's ``least[(i, j)]``. A pair whose least
        duration exceeds that range everywhere gets its reason in ``why[j]``."""
        pairs = {}
        for (i, j), (lo, hi) in windows.items():
            model, first = models[i]
            shortest, longest = _duration_range(model, first)
            shortest = max(shortest, minimum.get((i, j), 0.0))
            fastest = max(shortest, float(np.min(least[(i, j)](
                np.linspace(lo, hi, ESTIMATE_STARTS) - origin))))
            if fastest <= longest:
                pairs[(i, j)] = RobotTask(cost=model, first_cost=first,
                                          start_min=lo - origin, start_max=hi - origin,
                                          min_duration=shortest, max_duration=longest,
                                          least_duration=least[(i, j)])
            else:
                why.setdefault(j, []).append(
                    f'{self.cell.robots[i].name}: the motion to its pick point takes '
                    f'{fastest:.4g} s, beyond the cost model\'s {longest:.4g} s')
        return pairs

    def _realize_scheduled(self, t, arrival, from_home, start, next_start,
                           pair: RobotTask) -> TaskPlan:
        """The dynamic program's task ``t`` realized (``_realize``). One too short for
        its pick point is realized at (1 + SLOWER_MARGIN) times that minimum where it
        ends by ``next_start``, the robot's next task.

        Raises:
            TooShort: it does not end by then.
            PlanningFailed, EnergyPlannerError: it could not be planned.
        """
        try:
            return self._realize(arrival, t.robot, from_home, start, t.duration_s, t.cost)
        except TooShort as short:
            duration = (1.0 + SLOWER_MARGIN) * short.minimum_s
            if start + duration > next_start:
                raise
            cost = (pair.first_cost if from_home and pair.first_cost is not None
                    else pair.cost)(duration)
            log.info('%s, object %s: %.4g s instead of %.4g s (%s)',
                     self.cell.robots[t.robot].name, arrival.object_id, duration,
                     t.duration_s, short)
            return self._realize(arrival, t.robot, from_home, start, duration, float(cost))

    def _least_duration(self, robot, arrival, window, models, origin):
        """d(tˢ − origin) of the pair (``pick_time``): the kinds of task the robot may do it
        as, with their models' T_min and the learned pick fractions."""
        model, first = models
        kinds = [(False, model.t_min_s)] + ([(True, first.t_min_s)] if first is not None
                                             else [])
        estimate = self._pick_times.least_duration(
            robot, arrival, window,
            [(from_home, t_min, self._pick_fraction.get((robot, from_home),
                                                        DEFAULT_PICK_FRACTION))
             for from_home, t_min in kinds])
        return lambda start: estimate(np.asarray(start, dtype=float) + origin)

    def _realize(self, arrival, robot, from_home, start, duration, predicted) -> TaskPlan:
        """The task optimized at ``duration``, with the pick point on the object.

        Each further solve moves the pick point to where the object is at the planned
        pick, and starts from the previous solve's motion: the pick moved by the belt's
        travel in the change of the pick time, a few centimetres, so that motion is
        nearly feasible and nearly optimal (continuation). The first solve starts, in the
        same way, from the task realized at another start (a retime), else from the
        time-optimal motion (``_start``). A solve that fails from a motion of its own
        task is started again as the first one would be; a further solve that fails
        altogether keeps the previous motion, with its pick offset reported.
        """
        key = (robot, arrival.sequence, from_home, round(start, 6), round(duration, 6))
        if key in self._realized:
            return self._realized[key]
        cell = self.cell
        pick_time = start + self._pick_fraction.get((robot, from_home),
                                                    DEFAULT_PICK_FRACTION) * duration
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
        time-optimal one, time-scaled (feasible, where the default initial guess of a
        four-sector motion often is not); for the shared DC bus, the energy-loss optimum
        started from it. A motion's shared-bus loss never exceeds its energy loss
        (max(Σ_j p_j, 0) ≤ Σ_j max(p_j, 0)), so that start is already as good as the
        energy-loss schedule's motion, where the time-scaled start costs about 2.5× as
        much and a four-sector shared-bus solve from it often ends at the budget near it
        (README, the cell demo)."""
        start = self.planner.plan(dataclasses.replace(problem, objective=Objective.TIME,
                                                      duration=Duration.free()), None)
        fastest = float(start.waypoint_times[-1])
        if problem.duration.value < fastest:
            raise TooShort(problem.duration.value, fastest)
        if self.objective is Objective.ENERGY_LOSS_SHARED_BUS:
            start = self.planner.plan(dataclasses.replace(problem,
                                                          objective=Objective.ENERGY_LOSS),
                                      start)
        return start

    # --- clearance between robots (module docstring, point 5) ----------------------------

    def _resolve(self, tasks, unscheduled, lead):
        """Resolve the conflicts of the tentative ``tasks``; the dropped ones are appended
        to ``unscheduled``. Returns the tentative tasks, by start, and a note per change."""
        tasks, notes, reassigned = sorted(tasks, key=lambda t: t.start_s), [], set()
        for _ in range(RESOLVE_ROUNDS):
            conflict = self._first_conflict(tasks)
            if conflict is None:
                return tasks, notes
            tasks, note = self._settle(conflict, tasks, unscheduled, lead, reassigned)
            notes.append(note)
        while (conflict := self._first_conflict(tasks)) is not None:
            tasks, note = self._drop(conflict.movable[0], conflict, tasks, unscheduled,
                                     f'not resolved within {RESOLVE_ROUNDS} rounds')
            notes.append(note)
        return tasks, notes

    def _settle(self, conflict: _Conflict, tasks, unscheduled, lead, reassigned):
        """One conflict: retime one of its tentative tasks, else reassign one (an object
        at most once, so that none moves back and forth), else drop the later-starting.
        Returns the tasks and a note."""
        for task in conflict.movable:
            retimed = self._retime(task, conflict, tasks, lead)
            if retimed is not None:
                note = (f'object {task.object_id}: {self.cell.robots[task.robot].name} '
                        f'starts {retimed.start_s - task.start_s:.2f} s later ({conflict})')
                log.info('%s', note)
                return _replaced(tasks, task, retimed), note
        for task in conflict.movable:
            if task.arrival.sequence in reassigned:
                continue
            moved = self._reassign(task, tasks, unscheduled, lead)
            if moved is not None:
                reassigned.add(task.arrival.sequence)
                tasks, robot = moved
                note = (f'object {task.object_id}: moved from {self.cell.robots[task.robot].name}'
                        f' to {self.cell.robots[robot].name} ({conflict})')
                log.info('%s', note)
                return tasks, note
        return self._drop(conflict.movable[0], conflict, tasks, unscheduled,
                          'no start in its window clears it and no other robot can take it')

    def _first_conflict(self, tasks) -> _Conflict | None:
        """The first tentative task (by start) whose motion comes closer to another robot
        than the margin plus ``CLEARANCE_SLACK_M`` (``_motion_conflict``), with the closest
        such robot; None if there is none."""
        if not tasks:
            return None
        timelines = self._check_timelines(tasks)
        for task in tasks:
            found = self._motion_conflict(task, timelines, task.start_s)
            if found is not None:
                other, clearance = found
                moving = next((t for t in self.committed + list(tasks) if t.robot == other
                               and t.start_s <= clearance.time <= t.finish_s), None)
                return _Conflict(task, other, clearance, moving)
        return None

    def _check_timelines(self, tasks) -> dict[int, Timeline]:
        """By robot index, the timelines (``_timeline``) of the robots with collision
        models, for the committed tasks and ``tasks``, over the span of their motions."""
        everything = sorted(self.committed + list(tasks), key=lambda t: t.start_s)
        span = (min(t.start_s for t in everything), max(t.finish_s for t in everything))
        return {i: self._timeline(i, [t for t in everything if t.robot == i], span)
                for i, r in enumerate(self.cell.robots) if r.robot.collision is not None}

    def _motion_conflict(self, task: TaskPlan, timelines, begin: float,
                         period: float | None = None):
        """From ``begin`` to the end of ``task``'s motion: the other robot that comes
        closest to ``task``'s robot, if closer than the margin plus ``CLEARANCE_SLACK_M``,
        and that clearance (``_pair_clearance`` on a lattice of ``period``, by default the
        cell's sample period); None if every other robot keeps its distance."""
        if task.robot not in timelines:
            return None
        found = [(other, self._pair_clearance(task.robot, timelines[task.robot], other,
                                              timeline, begin, task.finish_s, period))
                 for other, timeline in timelines.items() if other != task.robot]
        close = [(other, c) for other, c in found
                 if c.distance < c.margin + CLEARANCE_SLACK_M]
        return min(close, key=lambda f: f[1].distance, default=None)

    def _retime(self, task: TaskPlan, conflict: _Conflict, tasks, lead) -> TaskPlan | None:
        """``task`` delayed to the earliest start s' that clears (point 5a) and optimized
        there; None if no start does or the optimization fails.

        s' ranges over (s, s_max], s_max = min(the window's end, the robot's next start −
        T, the last finish of every other task: later, all the others hold still); the
        candidates are s + k·``RETIME_STEP_S``, the end of the other robot's conflicting
        motion, and s_max.
        """
        free_from, _ = self._robot_states()
        (_, hi), _ = self._start_window(task.robot, task.arrival, free_from[task.robot], lead)
        others = [t for t in self.committed + list(tasks) if t is not task]
        latest = min(hi, max((t.finish_s for t in others), default=task.start_s),
                     min((t.start_s for t in tasks if t.robot == task.robot and
                          t.start_s > task.start_s), default=math.inf) - task.duration_s)
        if latest <= task.start_s:
            return None
        candidates = {latest} | {task.start_s + k * RETIME_STEP_S for k in
                                 range(1, int((latest - task.start_s) / RETIME_STEP_S) + 1)}
        other = conflict.task if task is conflict.other_task else conflict.other_task
        if other is not None:
            candidates.add(other.finish_s)
        coarse = SCREEN_STRIDE * self.cell.sample_period_s
        for start in sorted(c for c in candidates if task.start_s < c <= latest):
            shifted = dataclasses.replace(task, start_s=start,
                                          pick_time_s=task.pick_time_s + start - task.start_s)
            trial = self._check_timelines(_replaced(tasks, task, shifted))
            if any(self._motion_conflict(shifted, trial, task.start_s, period) is not None
                   for period in (coarse, self.cell.sample_period_s)):
                continue
            try:
                return self._realize(task.arrival, task.robot, task.from_home, start,
                                     task.duration_s, task.predicted_energy)
            except (PlanningFailed, EnergyPlannerError) as error:
                log.info('object %s: no retime to %.2f s: %s', task.object_id, start, error)
                return None
        return None

    def _reassign(self, task: TaskPlan, tasks, unscheduled, lead):
        """``task``'s object given to another robot (point 5b), at the earliest start in
        that robot's window where a duration in its cost models' range (``task``'s own T
        where it fits) fits between its tasks. Returns the tasks (``_rechain``ed) and the
        robot, or None if no robot can take it."""
        free_from, at_home = self._robot_states()
        rest = [t for t in tasks if t is not task]
        for robot in range(len(self.cell.robots)):
            if robot == task.robot:
                continue
            window, _ = self._start_window(robot, task.arrival, free_from[robot], lead)
            if window is None:
                continue
            try:
                model = self._model(robot, False)
                first = self._model(robot, True) if at_home[robot] else None
            except (PlanningFailed, EnergyPlannerError):
                continue
            shortest, longest = _duration_range(model, first)
            mine = [t for t in rest if t.robot == robot]
            for after, before in zip([-math.inf] + [t.finish_s for t in mine],
                                     [t.start_s for t in mine] + [math.inf]):
                start = max(after, window[0])
                if start > window[1]:
                    break
                duration = min(max(task.duration_s, shortest), longest, before - start)
                if duration < shortest:
                    continue
                from_home = at_home[robot] and after == -math.inf
                predicted = (first if from_home else model)(duration)
                try:
                    moved = self._realize(task.arrival, robot, from_home, start, duration,
                                          predicted)
                except (PlanningFailed, EnergyPlannerError) as error:
                    log.info('object %s: %s cannot take it: %s', task.object_id,
                             self.cell.robots[robot].name, error)
                    break
                return self._rechain(rest + [moved], unscheduled), robot
        return None

    def _drop(self, task: TaskPlan, conflict: _Conflict, tasks, unscheduled, why: str):
        """``task`` unscheduled (point 5c), the reason naming the other robot, the time and
        the distance. Returns the tasks (``_rechain``ed) and the reason."""
        c = conflict.clearance
        reason = (f'{self.cell.robots[task.robot].name}: {c.distance:.3f} m from '
                  f'{self.cell.robots[conflict.opponent(task)].name} at {c.time:.2f} s, closer '
                  f'than the collision margin {c.margin:.3f} m + {CLEARANCE_SLACK_M:.3f} m; '
                  f'{why}')
        log.warning('object %s unscheduled: %s', task.object_id, reason)
        unscheduled.append(Unschedulable(task.arrival, reason))
        return self._rechain([t for t in tasks if t is not task], unscheduled), \
            f'object {task.object_id}: {reason}'

    def _rechain(self, tasks, unscheduled) -> list[TaskPlan]:
        """The tentative ``tasks`` with each robot's first one from home if the robot has
        not moved yet and every other one from its place pose: a task whose rest pose
        changed (a reassignment or a drop before it) is optimized again from the new one,
        at its start and T, its predicted energy from that pose's cost model; one that
        cannot be is appended to ``unscheduled`` with the reason."""
        _, at_home = self._robot_states()
        tasks = sorted(tasks, key=lambda t: t.start_s)
        while True:
            first = {}
            for t in tasks:
                first.setdefault(t.robot, t)
            wrong = next((t for t in tasks
                          if t.from_home != (at_home[t.robot] and first[t.robot] is t)), None)
            if wrong is None:
                return tasks
            from_home, name = not wrong.from_home, self.cell.robots[wrong.robot].name
            try:
                again = self._realize(wrong.arrival, wrong.robot, from_home, wrong.start_s,
                                      wrong.duration_s,
                                      self._model(wrong.robot, from_home)(wrong.duration_s))
                tasks = _replaced(tasks, wrong, again)
            except (PlanningFailed, EnergyPlannerError) as error:
                unscheduled.append(Unschedulable(wrong.arrival, (
                    f'{name}: the task at {wrong.start_s:.2f} s could not be planned from its '
                    f'{"home" if from_home else "place pose"}: {error}')))
                tasks = [t for t in tasks if t is not wrong]

    # --- the result ------------------------------------------------------------------------

    def _result(self, unscheduled, optimal, message) -> CellSchedule:
        tasks = tuple(sorted(self.committed + self.tentative, key=lambda t: t.start_s))
        baseline = [self._baseline(t) for t in tasks]
        starts = [t.start_s for t in tasks] + [b[0] for b in baseline]
        ends = [t.finish_s for t in tasks] + [b[0] + b[1] for b in baseline]
        horizon = (min(starts), max(ends)) if tasks else (0.0, 0.0)
        timelines, idle, baseline_idle = {}, 0.0, 0.0
        for i, r in enumerate(self.cell.robots if tasks else ()):
            mine = [k for k, t in enumerate(tasks) if t.robot == i]
            timelines[r.name] = self._timeline(i, [tasks[k] for k in mine], horizon)
            idle += self._idle(i, [(tasks[k].start_s, tasks[k].duration_s) for k in mine],
                               horizon)
            baseline_idle += self._idle(i, [baseline[k][:2] for k in mine], horizon)
        return CellSchedule(
            objective=self.objective, tasks=tasks, unscheduled=tuple(unscheduled),
            timelines=timelines, horizon=horizon,
            predicted_energy=float(sum(t.predicted_energy for t in tasks)),
            realized_energy=float(sum(t.realized_energy for t in tasks)),
            idle_energy=idle, baseline_motion_energy=float(sum(b[2] for b in baseline)),
            baseline_idle_energy=baseline_idle,
            missing_sequences=tuple(sorted(self.missing)),
            duplicate_sequences=tuple(self.duplicates), optimal=optimal, message=message,
            robot_clearance=self._clearance(timelines, horizon))

    def _clearance(self, timelines, horizon) -> tuple:
        """Every pair of robots with collision models over ``horizon``
        (``_pair_clearance``)."""
        robots = [i for i, r in enumerate(self.cell.robots)
                  if r.name in timelines and r.robot.collision is not None]
        name = lambda i: self.cell.robots[i].name   # noqa: E731
        return tuple(self._pair_clearance(a, timelines[name(a)], b, timelines[name(b)],
                                          *horizon)
                     for a, b in itertools.combinations(robots, 2))

    def _pair_clearance(self, a: int, timeline_a: Timeline, b: int, timeline_b: Timeline,
                        begin: float, end: float, period: float | None = None) -> RobotClearance:
        """The smallest distance between robots a and b over [begin, end], their timelines
        resampled at the instants k·``period`` of the cell clock in it (by default the
        cell's sample period; positions interpolated linearly between the timelines'
        samples, holds are constant). One lattice for every check: a check of part of the
        horizon samples the instants that the check of the whole horizon does.
        """
        period = period or self.cell.sample_period_s
        k = np.arange(math.ceil(begin / period - 1e-9), math.floor(end / period + 1e-9) + 1)
        grid = k * period if len(k) else np.array([begin])
        q = [evaluate.positions_at(grid, tl.t, tl.q) for tl in (timeline_a, timeline_b)]
        ra, rb = self.cell.robots[a], self.cell.robots[b]
        c = min_distance_between(ra.robot, q[0], rb.robot, q[1])
        return RobotClearance((ra.name, rb.name), c.distance, float(grid[c.sample]), c.pair,
                              self.cell.options.collision_margin_m)

    def _baseline(self, task: TaskPlan) -> tuple[float, float, float]:
        """(start, duration, energy) of the task done time-optimally (Ruckig) through
        the same waypoints, picking at the same moment."""
        robot = self.cell.robots[task.robot].robot.with_payload(
            self.cell.payload_of(task.arrival))
        fastest = time_optimal(robot, task.waypoints)
        samples = fastest.sample(evaluate.uniform_grid(fastest.duration))
        energy = evaluate.cost(robot, self.objective, samples)
        start = task.pick_time_s - float(fastest.waypoint_times[self.cell.pick_waypoint])
        return start, fastest.duration, energy

    def _idle(self, robot: int, motions, horizon) -> float:
        """Holding energy of robot ``robot`` over ``horizon`` outside ``motions``
        ((start, duration) pairs): at home before the first, at the place pose after."""
        r = self.cell.robots[robot]
        begin, end = horizon
        energy, t, pose = 0.0, begin, r.home
        for start, duration in sorted(motions):
            energy += evaluate.idle_energy(r.robot, pose, max(start - t, 0.0), self.objective)
            t, pose = start + duration, r.place_configuration
        return energy + evaluate.idle_energy(r.robot, pose, max(end - t, 0.0), self.objective)

    def _timeline(self, robot: int, tasks, horizon) -> Timeline:
        """Home from ``horizon[0]``, each task's samples, the place pose to
        ``horizon[1]``; between tasks the robot holds still (two equal points)."""
        r, dof = self.cell.robots[robot], self.cell.robots[robot].robot.dof
        rest = lambda t, q: (np.array([t]), q[None, :], np.zeros((1, dof)),   # noqa: E731
                             np.zeros((1, dof)), r.robot.gravity_torque(q)[None, :])
        parts = [rest(horizon[0], r.home)]
        for task in tasks:
            s = task.motion.samples
            parts.append((task.start_s + s.t, s.q, s.qd, s.qdd, task.motion.torques))
        last = tasks[-1].motion.samples.q[-1] if tasks else r.home
        parts.append(rest(horizon[1], last))
        t, q, qd, qdd, tau = (np.concatenate([p[k] for p in parts]) for k in range(5))
        keep = np.concatenate([[True], np.diff(t) > 1e-9])
        return Timeline(evaluate.SampledTrajectory(t[keep], q[keep], qd[keep], qdd[keep]),
                        tau[keep])
