"""The cell model (energy_planner.cell) and the online cell scheduler
(energy_planner.scheduling.cell_schedule and its steps) with a fast stand-in planner.

The stand-in planner stretches the time-optimal trajectory (Ruckig) to the requested
duration, and the stand-in cost models are C(T) = a/T + b·T, so that these tests check
the scheduler's bookkeeping — windows, commits, timelines, energy accounting, sequence
checks, the robots' clearance — in milliseconds (seconds where robots collide); the
optimizer and cost models themselves have their own tests, and test_cell_nodes.py runs
the whole flow with them over DDS.
"""
from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from energy_planner.cell import ObjectArrival
from energy_planner.cell_file import load_cell
from energy_planner.errors import ConfigError
from energy_planner.scheduling.cell_journal import CellJournal
from energy_planner.scheduling.assignment import SLOWER_MARGIN, assign
from energy_planner.scheduling.cell_report import time_optimal_baseline
from energy_planner.scheduling.cell_schedule import CellScheduler
from energy_planner.scheduling.conflicts import RETIME_STEP_S, rechain
from energy_planner.scheduling.planning import Motion, PlanningFailed, TooShort
from energy_planner.scheduling.realize import DEFAULT_PICK_FRACTION
from energy_planner.scheduling.cost_model import CostModel, CostSample, ModelForm
from energy_planner.trajectory import evaluate
from energy_planner.trajectory.baseline import time_optimal
from energy_planner.trajectory.collision import min_distance_between
from energy_planner.trajectory.objective import Objective

SMALL_CELL = Path(__file__).parent / 'data' / 'small_cell.yaml'


@pytest.fixture(scope='module')
def cell():
    return load_cell(SMALL_CELL)


class StretchedRuckig:
    """Motions of the requested duration through the task's waypoints."""

    def __init__(self, period=0.05):
        self.period, self.calls = period, 0

    def plan(self, problem, warm):
        self.calls += 1
        waypoints = np.array([w.position for w in problem.waypoints])
        motion = time_optimal(problem.robot, waypoints, duration=problem.duration.value)
        samples = motion.sample(evaluate.periodic_grid(motion.duration, self.period))
        tau = evaluate.joint_torques(problem.robot, samples.q, samples.qd, samples.qdd)
        return Motion(samples, tau, evaluate.cost(problem.robot, problem.objective, samples,
                                                  tau), motion.waypoint_times)


class Models:
    """C(T) = a/T + b T on [t_min, 4 t_min] (effort form with G1 = 0)."""

    def __init__(self, t_min=2.0):
        self.t_min, self.asked = t_min, []

    def model(self, problem, task_id):
        self.asked.append(task_id)
        a, b = 200.0, 10.0
        times = (self.t_min, math.sqrt(a / b), 2.5 * self.t_min, 4 * self.t_min)
        samples = tuple(CostSample(t, a / t + b * t, -a / t ** 2 + b) for t in times)
        return CostModel(ModelForm.EFFORT, np.array([0.0, a, b]), self.t_min,
                         math.sqrt(a / b), 4 * self.t_min, samples, 0.0)


def scheduler(cell, planner=None, **kwargs):
    return CellScheduler(cell, Objective.ENERGY_LOSS, Models(), planner or StretchedRuckig(),
                         **kwargs)


# --- the cell ----------------------------------------------------------------------------

def test_shipped_cell_loads_with_two_robots_and_their_poses():
    cell = load_cell('pick_and_place')
    assert [r.name for r in cell.robots] == ['robot1', 'robot2']
    assert cell.pick_waypoint == 2
    for r in cell.robots:
        tool = r.robot.base_pose * r.robot.tool_pose(r.place_configuration)
        np.testing.assert_allclose(tool.translation, r.place, atol=1e-6)
        assert tool.rotation[2, 2] == pytest.approx(-1.0, abs=1e-6)     # pointing down
        a, b = r.picking_area
        np.testing.assert_allclose(r.pick, cell.conveyor_in.point(0.5 * (a + b)))


def test_task_waypoints_reach_the_object_and_move_with_the_belt(cell):
    robot = cell.robots[0]
    pick = robot.pick + np.array([0.05, 0.0, 0.0])
    waypoints = cell.task_waypoints(0, from_home=True, pick=pick)
    assert len(waypoints) == 3
    np.testing.assert_array_equal(waypoints[0].position, robot.home)
    np.testing.assert_array_equal(waypoints[-1].position, robot.place_configuration)
    at_pick = waypoints[cell.pick_waypoint]
    model = robot.robot.with_payload(cell.payload)
    tool = robot.robot.base_pose * model.tool_pose(at_pick.position)
    np.testing.assert_allclose(tool.translation, pick, atol=1e-6)
    # World-frame linear velocity of the tool = the belt's.
    data = model.model.createData()
    pin.computeJointJacobians(model.model, data, at_pick.position)
    pin.framesForwardKinematics(model.model, data, at_pick.position)
    jacobian = pin.getFrameJacobian(model.model, data, model.tool_frame_id,
                                    pin.LOCAL_WORLD_ALIGNED)
    velocity = robot.robot.base_pose.rotation @ (jacobian @ at_pick.velocity)[:3]
    np.testing.assert_allclose(velocity, cell.conveyor_in.speed * cell.conveyor_in.direction,
                               atol=1e-9)


def test_start_window_is_while_the_object_is_in_the_picking_area(cell):
    arrival = ObjectArrival('o', 1, 10.0, (0.0, 0.0))
    a, b = cell.robots[1].picking_area
    t_in, t_out = cell.start_window(1, arrival)
    assert cell.belt_coordinate(arrival, t_in) == pytest.approx(a)
    assert cell.belt_coordinate(arrival, t_out) == pytest.approx(b)
    assert t_in == pytest.approx(10.0 + a / cell.conveyor_in.speed)


def _write_cell(tmp_path, change):
    data = yaml.safe_load(SMALL_CELL.read_text())
    change(data)
    path = tmp_path / 'cell.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('change, key', [
    (lambda d: d.pop('conveyor_in'), 'conveyor_in'),
    (lambda d: d['robots'][0].pop('home'), 'robots[0].home'),
    (lambda d: d['robots'][0].update(place=[5.0, 5.0, 0.3]), 'robots[0]'),
    (lambda d: d['robots'][1].update(name='robot1'), 'robots[1].name'),
    (lambda d: d['robots'][0].update(picking_area=[1.0, 0.5]), 'robots[0].picking_area'),
    (lambda d: d['planning'].update(stars=3), 'planning.stars'),
    (lambda d: d['conveyor_in'].update(speed=-1.0), 'conveyor_in.speed'),
    (lambda d: d['object'].update(mass='heavy'), 'object.mass'),
    (lambda d: d.pop('max_object_mass_kg'), 'max_object_mass_kg'),
    (lambda d: d.update(max_object_mass_kg=5.0), 'max_object_mass_kg'),   # < object.mass
    (lambda d: d['conveyor_in'].pop('width'), 'conveyor_in.width'),
    (lambda d: d['conveyor_in'].update(width=0.0), 'conveyor_in.width'),
    (lambda d: d['scheduling'].update(max_lead_s=0.0), 'scheduling.max_lead_s'),
    (lambda d: d['scheduling'].update(share_cost_models='yes'),
     'scheduling.share_cost_models'),
])
def test_a_bad_cell_file_names_the_file_and_key(tmp_path, change, key):
    path = _write_cell(tmp_path, change)
    with pytest.raises(ConfigError) as error:
        load_cell(path)
    assert error.value.field.startswith(f'{path}: {key}')


# --- the online scheduler ------------------------------------------------------------------

def _arrivals(cell, start=0.0):
    return cell.demo_objects(start)


def test_every_object_is_scheduled_within_its_window_on_continuous_timelines(cell):
    s = scheduler(cell)
    for a in _arrivals(cell):
        assert s.add(a) is None
    plan = s.replan(now=-10.0)
    assert not plan.unscheduled and len(plan.tasks) == 3
    by_robot = {}
    for task in plan.tasks:
        t_in, t_out = cell.start_window(task.robot, task.arrival)
        assert t_in - 1e-9 <= task.start_s <= t_out + 1e-9
        assert task.pick_offset_m <= cell.pick_tolerance_m
        by_robot.setdefault(task.robot, []).append(task)
    for robot, tasks in by_robot.items():
        assert tasks[0].from_home and not any(t.from_home for t in tasks[1:])
        for before, after in zip(tasks, tasks[1:]):
            assert before.finish_s <= after.start_s + 1e-9
    for name, timeline in plan.timelines.items():
        t, q = timeline.t, timeline.q
        assert np.all(np.diff(t) > 0)
        assert t[0] == pytest.approx(plan.horizon[0]) and t[-1] == pytest.approx(plan.horizon[1])
        # Continuity: no jump in position between consecutive samples beyond what the
        # velocity limit allows.
        limit = cell.robots[0].robot.limits.velocity
        assert np.all(np.abs(np.diff(q, axis=0)) <= limit * np.diff(t)[:, None] + 1e-9)
    assert plan.realized_energy == pytest.approx(sum(t.realized_energy for t in plan.tasks))
    assert plan.idle_energy > 0 and plan.baseline_idle_energy > 0


def _holding_energy(cell, plan):
    """Σ over the robots of the holding energy outside their motions over the horizon:
    at home before the first, at the place pose after each."""
    expected = 0.0
    for i, r in enumerate(cell.robots):
        pose, t = r.home, plan.horizon[0]
        for task in (x for x in plan.tasks if x.robot == i):
            expected += evaluate.idle_energy(r.robot, pose, task.start_s - t, Objective.ENERGY_LOSS)
            pose, t = r.place_configuration, task.finish_s
        expected += evaluate.idle_energy(r.robot, pose, plan.horizon[1] - t, Objective.ENERGY_LOSS)
    return expected


def test_idle_energy_is_the_holding_energy_outside_the_motions(cell):
    s = scheduler(cell)
    for a in _arrivals(cell):
        s.add(a)
    plan = s.replan(now=-10.0)
    assert plan.idle_energy == pytest.approx(_holding_energy(cell, plan), rel=1e-12)


def test_started_tasks_are_kept_and_later_arrivals_rescheduled_around_them(cell):
    s = scheduler(cell)
    first, second, third = _arrivals(cell)
    s.add(first)
    plan1 = s.replan(now=-10.0)
    (task1,) = plan1.tasks
    s.add(second)
    s.add(third)
    plan2 = s.replan(now=task1.start_s + 0.1)     # task 1 has started
    kept = next(t for t in plan2.tasks if t.object_id == first.object_id)
    assert kept.committed and kept.start_s == task1.start_s and kept.robot == task1.robot
    for t in plan2.tasks:
        if t is not kept and t.robot == kept.robot:
            assert t.start_s >= kept.finish_s - 1e-9 and not t.from_home
        if not t.committed:
            assert t.start_s >= task1.start_s + 0.1 + cell.commit_lead_s - 1e-9


def test_an_object_that_has_left_every_area_is_reported_with_the_reason(cell):
    s = scheduler(cell)
    late = ObjectArrival('late', 1, 0.0, (10.0, 0.0))       # far downstream of both areas
    s.add(late)
    plan = s.replan(now=0.0)
    assert not plan.tasks
    (dropped,) = plan.unscheduled
    assert dropped.arrival is late
    assert 'robot1' in dropped.reason and 'robot2' in dropped.reason
    assert 'leaves the picking area' in dropped.reason


def test_sequence_gaps_and_duplicates_are_detected(cell):
    s = scheduler(cell)
    a1, a2, a3 = _arrivals(cell)
    assert s.add(a1) is None
    assert 'gap' in s.add(a3)
    assert 'duplicate' in s.add(a3)
    plan = s.replan(now=-10.0)
    assert plan.missing_sequences == (2,) and plan.duplicate_sequences == (3,)
    s.add(a2)
    assert s.replan(now=-10.0).missing_sequences == ()


def test_a_task_whose_optimization_fails_is_reported_not_dropped(cell):
    class Failing(StretchedRuckig):
        def plan(self, problem, warm):
            raise PlanningFailed('infeasible: no trajectory satisfies every limit')

    s = scheduler(cell, Failing())
    (a1, *_) = _arrivals(cell)
    s.add(a1)
    plan = s.replan(now=-10.0)
    assert not plan.tasks
    (dropped,) = plan.unscheduled
    assert 'could not be planned' in dropped.reason and 'no trajectory' in dropped.reason


def test_unchanged_tasks_are_not_optimized_again(cell):
    planner = StretchedRuckig()
    s = scheduler(cell, planner)
    for a in _arrivals(cell):
        s.add(a)
    s.replan(now=-10.0)
    calls = planner.calls
    s.replan(now=-10.0)
    assert planner.calls == calls


def test_the_baseline_picks_at_the_same_moments(cell):
    s = scheduler(cell)
    for a in _arrivals(cell):
        s.add(a)
    plan = s.replan(now=-10.0)
    for task in plan.tasks:
        start, duration, energy = time_optimal_baseline(cell, s.objective, task)
        fastest = time_optimal(cell.robots[task.robot].robot.with_payload(cell.payload),
                               task.waypoints)
        assert duration == pytest.approx(fastest.duration)
        assert start + fastest.waypoint_times[cell.pick_waypoint] == pytest.approx(task.pick_time_s)
        assert energy > 0


def test_a_robot_without_a_cost_model_leaves_its_objects_to_the_other(cell):
    class Robot1Fails(Models):
        def model(self, problem, task_id):
            if '/robot1/' in task_id:
                raise PlanningFailed('cost model: timeout')
            return super().model(problem, task_id)

    s = CellScheduler(cell, Objective.ENERGY_LOSS, Robot1Fails(), StretchedRuckig())
    for a in _arrivals(cell):
        s.add(a)
    plan = s.replan(now=-10.0)
    assert plan.tasks and all(cell.robots[t.robot].name == 'robot2' for t in plan.tasks)
    for dropped in plan.unscheduled:
        assert 'robot1: no cost model: cost model: timeout' in dropped.reason
    assert len(plan.tasks) + len(plan.unscheduled) == 3


def test_a_restarted_scheduler_resumes_from_its_journal(cell, tmp_path):
    path = tmp_path / 'journal.jsonl'
    first = scheduler(cell, journal=CellJournal(path, cell.cell_id, 'energy_loss'))
    a1, a2, a3 = _arrivals(cell)
    first.add(a1)
    first.add(a2)
    plan = first.replan(now=-10.0)
    started = plan.tasks[0]
    first.add(a3)
    before = first.replan(now=started.start_s + 0.1)     # commits the first task
    # A kill in the middle of a write leaves a partial last line.
    with path.open('ab') as f:
        f.write(b'{"arrival": {"object_id": "half')
    again = scheduler(cell, journal=CellJournal(path, cell.cell_id, 'energy_loss'))
    assert sorted(again.arrivals) == [1, 2, 3]
    (kept,) = again.committed
    assert kept.arrival.sequence == started.arrival.sequence
    assert kept.start_s == started.start_s and kept.robot == started.robot
    np.testing.assert_array_equal(kept.motion.samples.q, started.motion.samples.q)
    after = again.replan(now=started.start_s + 0.1)
    assert sorted(t.arrival.sequence for t in after.tasks) == \
        sorted(t.arrival.sequence for t in before.tasks)


def test_a_journal_of_another_cell_or_a_foreign_file_is_refused_untouched(cell, tmp_path):
    path = tmp_path / 'journal.jsonl'
    CellJournal(path, cell.cell_id, 'energy_loss')
    with pytest.raises(ConfigError, match='objective'):
        CellJournal(path, cell.cell_id, 'effort')
    foreign = tmp_path / 'notes.txt'
    foreign.write_text('shopping list\n')
    with pytest.raises(ConfigError, match='not a scheduler journal'):
        CellJournal(foreign, cell.cell_id, 'energy_loss')
    assert foreign.read_text() == 'shopping list\n'


def test_a_failed_further_pick_iteration_keeps_the_first_motion_and_reports_its_offset(cell):
    class SecondSolveFails(StretchedRuckig):
        """Plans the time-optimal starts and the first motion; the re-plan onto the
        object fails."""

        energy_solves = 0

        def plan(self, problem, warm):
            if problem.objective is not Objective.TIME:
                self.energy_solves += 1
                if self.energy_solves > 1:
                    raise PlanningFailed('timeout: no feasible point')
            return super().plan(problem, warm)

    s = CellScheduler(cell, Objective.ENERGY_LOSS, Models(), SecondSolveFails())
    (a1, *_) = _arrivals(cell)
    s.add(a1)
    (task,) = s.replan(now=-10.0).tasks
    # The first guess of the pick time (DEFAULT_PICK_FRACTION of the duration) is off,
    # so the object is not where the kept motion grasps: the offset says by how much.
    expected = cell.conveyor_in.speed * abs(
        task.pick_time_s - (task.start_s + DEFAULT_PICK_FRACTION * task.duration_s))
    assert task.pick_offset_m == pytest.approx(expected)
    assert task.pick_offset_m > cell.pick_tolerance_m


def test_the_robots_clearance_is_checked_along_the_timelines(cell):
    s = scheduler(cell)
    for a in _arrivals(cell):
        s.add(a)
    plan = s.replan(now=-10.0)
    (clearance,) = plan.robot_clearance
    assert clearance.robots == ('robot1', 'robot2')
    assert plan.horizon[0] <= clearance.time <= plan.horizon[1]
    assert 0.0 < clearance.distance < 2.0 and not plan.conflicts


# --- two robots sharing space -----------------------------------------------------------------

def _crowd(data):
    """Robot 2 1 m from robot 1 (1.6 m in small_cell), picking in a 0.2 m stretch of the
    belt inside robot 1's area: their rest poses stay at least 0.4 m apart, but their arms
    collide when they reach for neighbouring objects at the same time."""
    data['robots'][1].update(base={'position': [1.0, 0.7, 0.0], 'yaw': 0.0},
                             place=[1.0, 1.4, 0.3], picking_area=[1.2, 1.4])


# The independent checks of clearance sample the timelines this many times as densely
# as the scheduler does (like the collision module's check of a plan).
DENSE = 4


@pytest.fixture(scope='module')
def crowded(tmp_path_factory):
    return load_cell(_write_cell(tmp_path_factory.mktemp('crowded'), _crowd))


def _positions(t, q, grid):
    """q(t) interpolated linearly at ``grid`` (held beyond the ends), shape (len(grid), dof)."""
    return np.column_stack([np.interp(grid, t, q[:, j]) for j in range(q.shape[1])])


def _closest(cell, paths):
    """The closest approach of any two robots; ``paths``: robot index → joint positions on
    one time grid."""
    return min((min_distance_between(cell.robots[a].robot, paths[a], cell.robots[b].robot,
                                     paths[b])
                for a, b in itertools.combinations(sorted(paths), 2)),
               key=lambda c: c.distance)


def _published_clearance(cell, plan, step):
    """The closest approach of the robots along the published timelines, resampled every
    ``step`` through each motion and at every motion's end and the horizon's ends (between
    motions every robot holds still)."""
    grid = np.unique(np.concatenate([np.arange(t.start_s, t.finish_s, step) for t in plan.tasks] +
                                    [[t.finish_s for t in plan.tasks], plan.horizon]))
    return _closest(cell, {i: _positions(plan.timelines[r.name].t, plan.timelines[r.name].q, grid)
                           for i, r in enumerate(cell.robots)})


def _naive(s, arrivals, now):
    """The tasks as the dynamic program schedules them, optimized, before any conflict is
    resolved; one per robot."""
    tasks, *_ = assign(s.replan_state(now + s.cell.commit_lead_s), list(arrivals),
                       s.n_time_points, s.pick_times)
    assert len({t.robot for t in tasks}) == len(tasks)
    return tasks


def _naive_clearance(cell, tasks, step):
    """The closest approach when each of ``tasks`` is its robot's only motion (home before
    it, the place pose after), every ``step`` over their span."""
    grid = np.arange(min(t.start_s for t in tasks), max(t.finish_s for t in tasks), step)
    return _closest(cell, {t.robot: _positions(t.start_s + t.motion.samples.t,
                                               t.motion.samples.q, grid) for t in tasks})


def _assert_feasible_and_accounted(cell, plan, arrivals, lead, cost_scale=lambda robot: 1.0):
    """Every tentative task starts in its window and grasps its object where the object
    is at the pick; every object is a task or unscheduled, once; the energies are those
    of the tasks (C(T) of the stand-in models, times ``cost_scale(robot)``) and of the
    holds between them."""
    for task in plan.tasks:
        if not task.committed:
            t_in, t_out = cell.start_window(task.robot, task.arrival)
            assert max(t_in, lead) - 1e-9 <= task.start_s <= t_out + 1e-9
        r = cell.robots[task.robot]
        grasp = r.robot.base_pose * r.robot.tool_pose(task.waypoints[cell.pick_waypoint])
        offset = np.linalg.norm(grasp.translation -
                                cell.object_position(task.arrival, task.pick_time_s))
        assert offset <= cell.pick_tolerance_m + 1e-6
        T = task.duration_s
        assert task.predicted_energy == pytest.approx(cost_scale(task.robot) * (200 / T + 10 * T))
    ids = [t.object_id for t in plan.tasks] + [u.arrival.object_id for u in plan.unscheduled]
    assert sorted(ids) == sorted(a.object_id for a in arrivals)
    assert plan.predicted_energy == pytest.approx(sum(t.predicted_energy for t in plan.tasks))
    assert plan.realized_energy == pytest.approx(sum(t.motion.cost for t in plan.tasks))
    assert plan.idle_energy == pytest.approx(_holding_energy(cell, plan), rel=1e-12)


def test_concurrent_motions_that_would_collide_are_retimed_within_their_windows(crowded):
    cell, now = crowded, -1.0
    margin, step = cell.options.collision_margin_m, cell.sample_period_s / DENSE
    # 10 cm apart on the belt: robot 2 can take the first only until 1.5 s, robot 1 both;
    # one each is cheapest, and they would reach for them together.
    arrivals = [ObjectArrival('o1', 1, 0.0, (1.25, 0.0)), ObjectArrival('o2', 2, 0.0, (1.15, 0.0))]
    s = scheduler(cell)
    for a in arrivals:
        s.add(a)
    naive = {t.object_id: t for t in _naive(s, arrivals, now)}
    assert _naive_clearance(cell, list(naive.values()), step).distance < margin
    plan = s.replan(now)
    assert not plan.unscheduled and not plan.conflicts
    assert _published_clearance(cell, plan, step).distance >= margin
    assert all(t.robot == naive[t.object_id].robot for t in plan.tasks)
    assert any(t.start_s > naive[t.object_id].start_s + 1e-9 for t in plan.tasks)
    _assert_feasible_and_accounted(cell, plan, arrivals, now + cell.commit_lead_s)


def test_a_started_task_keeps_its_times_and_a_colliding_new_one_gives_way(crowded):
    cell = crowded
    margin, step = cell.options.collision_margin_m, cell.sample_period_s / DENSE
    first = ObjectArrival('o1', 1, 0.0, (1.25, 0.0))
    second = ObjectArrival('o2', 2, 0.0, (1.15, 0.0))
    s = scheduler(cell)
    s.add(first)
    (started,) = s.replan(now=-1.0).tasks
    s.add(second)
    now = started.start_s - cell.commit_lead_s + 0.01          # the first task is committed
    plan = s.replan(now)
    kept = next(t for t in plan.tasks if t.object_id == 'o1')
    assert kept.committed and kept.robot == started.robot and kept.start_s == started.start_s
    np.testing.assert_array_equal(kept.motion.samples.q, started.motion.samples.q)
    (naive,) = _naive(s, [second], now)          # o2 alone, around the committed task
    assert _naive_clearance(cell, [kept, naive], step).distance < margin
    new = next(t for t in plan.tasks if t.object_id == 'o2')
    assert new.robot != kept.robot and new.start_s > naive.start_s
    assert not plan.conflicts and _published_clearance(cell, plan, step).distance >= margin
    _assert_feasible_and_accounted(cell, plan, [first, second], now + cell.commit_lead_s)


# Robot 1 can take o2 only until 0.1 s after the earliest start (0.4 s), robot 2 o1
# likewise, and neither can take both: they would reach across each other at once.
CROSSED = ([ObjectArrival('o1', 1, 0.0, (1.35, 0.0)), ObjectArrival('o2', 2, 0.0, (1.40, 0.0))],
           -0.6)


def test_a_collision_no_retime_clears_is_reported_with_the_robot_time_and_distance(crowded):
    cell, (arrivals, now) = crowded, CROSSED
    margin, step = cell.options.collision_margin_m, cell.sample_period_s / DENSE
    s = scheduler(cell)
    for a in arrivals:
        s.add(a)
    naive = _naive(s, arrivals, now)
    assert _naive_clearance(cell, naive, step).distance < margin
    for t in naive:
        assert cell.start_window(t.robot, t.arrival)[1] - t.start_s < RETIME_STEP_S
    plan = s.replan(now)
    (dropped,) = plan.unscheduled
    (kept,) = plan.tasks
    lost = next(t for t in naive if t.arrival is dropped.arrival)
    found = re.match(rf'{cell.robots[lost.robot].name}: (-?[0-9.]+) m from '
                     rf'{cell.robots[kept.robot].name} at ([0-9.]+) s, closer than the '
                     rf'collision margin', dropped.reason)
    assert found, dropped.reason
    assert float(found[1]) < margin and lost.start_s <= float(found[2]) <= lost.finish_s
    assert not plan.conflicts and _published_clearance(cell, plan, step).distance >= margin
    _assert_feasible_and_accounted(cell, plan, arrivals, now + cell.commit_lead_s)


class Robot3Costly(Models):
    """Robot 3's tasks cost five times as much: the dynamic program leaves it idle."""

    def model(self, problem, task_id):
        model = super().model(problem, task_id)
        if '/robot3/' not in task_id:
            return model
        return dataclasses.replace(model, coefficients=5 * model.coefficients, samples=tuple(
            CostSample(x.time_s, 5 * x.cost, 5 * x.slope) for x in model.samples))


def test_a_collision_no_retime_clears_moves_the_object_to_a_robot_whose_window_allows(tmp_path):
    def third(data):
        _crowd(data)
        data['robots'].append(dict(data['robots'][1], name='robot3', picking_area=[3.0, 3.9],
                                   base={'position': [2.6, 0.7, 0.0], 'yaw': 0.0},
                                   place=[2.6, 1.4, 0.3]))
    cell, (arrivals, now) = load_cell(_write_cell(tmp_path, third)), CROSSED
    margin, step = cell.options.collision_margin_m, cell.sample_period_s / DENSE
    s = CellScheduler(cell, Objective.ENERGY_LOSS, Robot3Costly(), StretchedRuckig())
    for a in arrivals:
        s.add(a)
    naive = {t.object_id: t for t in _naive(s, arrivals, now)}
    assert {t.robot for t in naive.values()} == {0, 1}
    assert _naive_clearance(cell, list(naive.values()), step).distance < margin
    plan = s.replan(now)
    assert not plan.unscheduled and not plan.conflicts
    (moved,) = [t for t in plan.tasks if t.robot == 2]
    (stayed,) = [t for t in plan.tasks if t.robot != 2]
    assert stayed.robot == naive[stayed.object_id].robot
    assert moved.start_s >= cell.start_window(2, moved.arrival)[0] - 1e-9
    assert _published_clearance(cell, plan, step).distance >= margin
    _assert_feasible_and_accounted(cell, plan, arrivals, now + cell.commit_lead_s,
                                   cost_scale=lambda robot: 5.0 if robot == 2 else 1.0)


def test_motions_into_the_other_robots_resting_arm_are_not_kept(tmp_path):
    # Robot 2 (its base, place and picking area) next to robot 1: a task of either runs
    # into the other's arm holding still at home, whenever it starts.
    def crowd(data):
        data['robots'][1].update(base={'position': [0.3, 0.7, 0.0], 'yaw': 0.0},
                                 place=[0.3, 1.4, 0.3], picking_area=[1.0, 1.6])
    near = load_cell(_write_cell(tmp_path, crowd))
    s = scheduler(near)
    (arrival, *_) = _arrivals(near)
    s.add(arrival)
    plan = s.replan(now=-10.0)
    assert not plan.tasks and not plan.conflicts
    (dropped,) = plan.unscheduled
    assert dropped.arrival is arrival
    assert re.search(r'm from robot[12] at [0-9.]+ s, closer than the collision margin',
                     dropped.reason), dropped.reason


def test_a_task_whose_rest_pose_changed_is_planned_again_from_the_new_one(cell):
    # What a drop or a reassignment can leave behind: robot 1's first task planned from
    # its place pose, its second from home.
    s = scheduler(cell)
    a1, a2, _ = _arrivals(cell)
    start = cell.start_window(0, a1)[0]
    first = s.realizer.realize(a1, 0, False, start, 5.0, 0.0)
    second = s.realizer.realize(a2, 0, True, start + 5.0, 5.0, 0.0)
    unscheduled = []
    tasks = rechain(s.replan_state(-math.inf), [second, first], unscheduled)
    assert not unscheduled and [t.object_id for t in tasks] == [a1.object_id, a2.object_id]
    assert [t.from_home for t in tasks] == [True, False]
    r = cell.robots[0]
    for task, rest, before in zip(tasks, (r.home, r.place_configuration), (first, second)):
        np.testing.assert_allclose(task.motion.samples.q[0], rest, atol=1e-9)
        assert (task.start_s, task.duration_s) == (before.start_s, before.duration_s)
        assert task.predicted_energy == pytest.approx(200 / 5.0 + 10 * 5.0)

    class NotFromHome(StretchedRuckig):
        def plan(self, problem, warm):
            if np.allclose(problem.waypoints[0].position, r.home):
                raise PlanningFailed('infeasible: no trajectory satisfies every limit')
            return super().plan(problem, warm)

    s = scheduler(cell, NotFromHome())
    first = s.realizer.realize(a1, 0, False, start, 5.0, 0.0)
    unscheduled = []
    assert rechain(s.replan_state(-math.inf), [first], unscheduled) == []
    (dropped,) = unscheduled
    assert dropped.arrival is a1
    assert 'could not be planned from its home: infeasible' in dropped.reason


def test_a_shared_bus_task_starts_from_the_energy_loss_optimum(cell):
    """Its solve starts from the energy-loss motion (itself started from the time-optimal
    one), whose shared-bus loss is at most its energy loss."""
    class Recording(StretchedRuckig):
        def __init__(self):
            super().__init__()
            self.requests = []

        def plan(self, problem, warm):
            self.requests.append((problem.objective, warm))
            return super().plan(problem, warm)

    planner = Recording()
    s = CellScheduler(cell, Objective.ENERGY_LOSS_SHARED_BUS, Models(), planner)
    s.add(_arrivals(cell)[0])
    result = s.replan(now=-10.0)
    assert result.tasks
    objectives = [o for o, _ in planner.requests]
    assert objectives[:3] == [Objective.TIME, Objective.ENERGY_LOSS,
                              Objective.ENERGY_LOSS_SHARED_BUS]
    _, loss_start = planner.requests[2]
    assert loss_start is not None
    robot = cell.robots[result.tasks[0].robot].robot.with_payload(
        cell.payload_of(result.tasks[0].arrival))
    shared = evaluate.cost(robot, Objective.ENERGY_LOSS_SHARED_BUS, loss_start.samples)
    assert shared <= loss_start.cost + 1e-9


def test_a_refining_cell_task_starts_from_the_time_optimal_motion_of_its_first_rung(cell):
    """Where the cell's plans refine, the time-optimal start is planned unrefined: a
    finer rung's is shorter than the task's first rung can follow (resolution.unrefined);
    the task's own solve keeps the cell's refinement."""
    class Recording(StretchedRuckig):
        def __init__(self):
            super().__init__()
            self.requests = []

        def plan(self, problem, warm):
            self.requests.append((problem.objective,
                                  problem.options.max_interior_control_points))
            return super().plan(problem, warm)

    planner = Recording()
    refining = dataclasses.replace(cell, options=dataclasses.replace(
        cell.options, max_interior_control_points=cell.options.interior_control_points + 2))
    s = CellScheduler(refining, Objective.ENERGY_LOSS, Models(), planner)
    s.add(_arrivals(refining)[0])
    assert s.replan(now=-10.0).tasks
    assert planner.requests[:2] == [
        (Objective.TIME, 0),
        (Objective.ENERGY_LOSS, refining.options.max_interior_control_points)]


def test_further_pick_iterations_and_retimes_continue_from_the_task_s_own_motion(cell):
    """Only a task's first solve starts from the time-optimal motion: each further pick
    iteration starts from the previous one's motion, a retime from the motion at its
    earlier start; a solve that fails from such a motion starts again from the
    time-optimal one."""
    class Recording(StretchedRuckig):
        def __init__(self, refuse_warm=False):
            super().__init__()
            self.requests, self.refuse_warm = [], refuse_warm    # (objective, warm, motion)

        def plan(self, problem, warm):
            time_optimal = [m for o, _, m in self.requests if o is Objective.TIME]
            if self.refuse_warm and warm is not None and \
                    not any(warm is m for m in time_optimal):
                raise PlanningFailed('timeout: no feasible point within the time budget')
            motion = super().plan(problem, warm)
            self.requests.append((problem.objective, warm, motion))
            return motion

    planner = Recording()
    s = scheduler(cell, planner)
    a1 = _arrivals(cell)[0]
    start = cell.start_window(0, a1)[0]
    first = s.realizer.realize(a1, 0, True, start, 5.0, 0.0)
    (fastest, *solves) = planner.requests
    assert fastest[0] is Objective.TIME and fastest[1] is None
    assert len(solves) >= 2, 'the stretched motion picks off the predicted time'
    assert all(objective is Objective.ENERGY_LOSS for objective, _, _ in solves)
    assert solves[0][1] is fastest[2]
    for (_, _, previous), (_, warm, _) in zip(solves, solves[1:]):
        assert warm is previous
    assert first.motion is solves[-1][2]

    planner.requests.clear()
    s.realizer.realize(a1, 0, True, start + RETIME_STEP_S, 5.0, 0.0)
    assert [o for o, _, _ in planner.requests] == [Objective.ENERGY_LOSS] * \
        len(planner.requests)
    assert planner.requests[0][1] is first.motion

    planner = Recording(refuse_warm=True)
    s = scheduler(cell, planner)
    s.realizer.realize(a1, 0, True, start, 5.0, 0.0)
    planner.requests.clear()
    retimed = s.realizer.realize(a1, 0, True, start + RETIME_STEP_S, 5.0, 0.0)
    assert [o for o, _, _ in planner.requests] == [Objective.TIME, Objective.ENERGY_LOSS]
    assert retimed.motion is planner.requests[1][2]


class FastestModels(Models):
    """C(T) = 10 T on [t_min, 4 t_min]: the least energy at the least time."""

    def model(self, problem, task_id):
        self.asked.append(task_id)
        times = (self.t_min, self.t_min, 2.5 * self.t_min, 4 * self.t_min)
        samples = tuple(CostSample(t, 10.0 * t, 10.0) for t in times)
        return CostModel(ModelForm.EFFORT, np.array([0.0, 0.0, 10.0]), self.t_min,
                         self.t_min, 4 * self.t_min, samples, 0.0)


def test_a_task_given_less_than_its_pick_s_minimum_time_is_slowed_where_there_is_room(cell):
    """The models promise 0.5 s; the motion to the object's pick point needs more: the
    task is planned at (1 + SLOWER_MARGIN) times that, without a doomed solve at 0.5 s,
    where the robot has time; on its own, such a task fails at once naming the minimum."""
    class Recording(StretchedRuckig):
        def __init__(self):
            super().__init__()
            self.fastest, self.given = [], []

        def plan(self, problem, warm):
            motion = super().plan(problem, warm)
            if problem.objective is Objective.TIME:
                self.fastest.append(float(motion.waypoint_times[-1]))
            else:
                self.given.append(problem.duration.value)
            return motion

    planner = Recording()
    s = CellScheduler(cell, Objective.ENERGY_LOSS, FastestModels(t_min=0.5), planner)
    s.add(_arrivals(cell)[0])
    result = s.replan(now=-10.0)
    (task,) = result.tasks
    assert not result.unscheduled
    assert planner.fastest[0] > 0.5 and 0.5 not in planner.given
    assert task.duration_s == pytest.approx((1 + SLOWER_MARGIN) * planner.fastest[0])
    assert task.duration_s > planner.fastest[-1]
    assert task.predicted_energy == pytest.approx(10.0 * task.duration_s)

    planner = Recording()
    s = CellScheduler(cell, Objective.ENERGY_LOSS, FastestModels(t_min=0.5), planner)
    a1 = _arrivals(cell)[0]
    with pytest.raises(TooShort, match=r'0\.5 s is shorter than the time-optimal motion'):
        s.realizer.realize(a1, 0, True, cell.start_window(0, a1)[0], 0.5, 5.0)
    assert planner.given == []


class NominalModels(FastestModels):
    """C(T) = 10 T from the least time of the task at its nominal pick point: the
    time-optimal motion of the stand-in planner (Ruckig) to it."""

    def model(self, problem, task_id):
        self.t_min = time_optimal(problem.robot, np.array([w.position for w in
                                                            problem.waypoints])).duration
        return super().model(problem, task_id)


def test_the_first_schedule_gives_each_task_its_own_pick_point_s_least_duration(cell, caplog):
    """Models true at the nominal pick point, costs that favour the least duration: the
    dynamic program gives every object at least the time-optimal motion to its own pick
    point (``pick_time``) in its first round, where the nominal T_min is too short for the
    objects picked upstream of the nominal point."""
    models = NominalModels()
    s = CellScheduler(cell, Objective.ENERGY_LOSS, models, StretchedRuckig())
    for a in _arrivals(cell):
        s.add(a)
    with caplog.at_level(logging.INFO, logger='energy_planner.scheduling'):
        result = s.replan(now=-10.0)
    assert 'scheduling again' not in caplog.text and 'instead of' not in caplog.text
    assert not result.unscheduled and len(result.tasks) == len(_arrivals(cell))
    nominal = {i: models.model(cell.task_problem(i, Objective.ENERGY_LOSS, from_home=True),
                               '').t_min_s for i in range(len(cell.robots))}
    assert any(t.duration_s > nominal[t.robot] + 0.1 for t in result.tasks)
    for task in result.tasks:
        robot = cell.robots[task.robot].robot
        assert task.duration_s >= time_optimal(robot, task.waypoints).duration


def test_tasks_the_models_promise_too_fast_are_rescheduled_with_their_least_durations(
        cell, caplog):
    """Models that promise 0.5 s for every task: the dynamic program packs a robot's
    tasks back to back at 0.5 s, where the motions need seconds. Each is then scheduled
    again with its pick point's least duration, so every object is taken, none sooner
    than its time-optimal motion, none overlapping the next."""
    class Recording(StretchedRuckig):
        def __init__(self):
            super().__init__()
            self.fastest = []

        def plan(self, problem, warm):
            motion = super().plan(problem, warm)
            if problem.objective is Objective.TIME:
                self.fastest.append(float(motion.waypoint_times[-1]))
            return motion

    planner = Recording()
    s = CellScheduler(cell, Objective.ENERGY_LOSS, FastestModels(t_min=0.5), planner)
    arrivals = _arrivals(cell)
    for a in arrivals:
        s.add(a)
    with caplog.at_level(logging.INFO, logger='energy_planner.scheduling'):
        result = s.replan(now=-10.0)
    assert 'scheduling again' in caplog.text
    assert not result.unscheduled and len(result.tasks) == len(arrivals)
    for task in result.tasks:
        assert task.duration_s >= min(planner.fastest)
    for robot in range(len(cell.robots)):
        mine = sorted((t for t in result.tasks if t.robot == robot), key=lambda t: t.start_s)
        for a, b in zip(mine, mine[1:]):
            assert a.start_s + a.duration_s <= b.start_s + 1e-9
