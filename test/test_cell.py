"""The cell model (energy_planner.cell) and the online cell scheduler
(energy_planner.scheduling.cell_schedule) with a fast stand-in planner.

The stand-in planner stretches the time-optimal trajectory (Ruckig) to the requested
duration, and the stand-in cost models are C(T) = a/T + b·T, so that these tests check
the scheduler's bookkeeping — windows, commits, timelines, energy accounting, sequence
checks — in milliseconds; the optimizer and cost models themselves have their own tests,
and test_cell_nodes.py runs the whole flow with them over DDS.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from energy_planner.cell import ObjectArrival, load_cell
from energy_planner.errors import ConfigError
from energy_planner.scheduling.cell_journal import CellJournal
from energy_planner.scheduling.cell_schedule import (DEFAULT_PICK_FRACTION, CellScheduler, Motion,
                                                     PlanningFailed)
from energy_planner.scheduling.cost_model import CostModel, CostSample, ModelForm
from energy_planner.trajectory import evaluate
from energy_planner.trajectory.baseline import time_optimal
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


def test_idle_energy_is_the_holding_energy_outside_the_motions(cell):
    s = scheduler(cell)
    for a in _arrivals(cell):
        s.add(a)
    plan = s.replan(now=-10.0)
    expected = 0.0
    for i, r in enumerate(cell.robots):
        pose, t = r.home, plan.horizon[0]
        for task in (x for x in plan.tasks if x.robot == i):
            expected += evaluate.idle_energy(r.robot, pose, task.start_s - t, Objective.ENERGY_LOSS)
            pose, t = r.place_configuration, task.finish_s
        expected += evaluate.idle_energy(r.robot, pose, plan.horizon[1] - t, Objective.ENERGY_LOSS)
    assert plan.idle_energy == pytest.approx(expected, rel=1e-12)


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
        start, duration, energy = s._baseline(task)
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


def test_the_robots_clearance_is_checked_along_the_timelines(cell, tmp_path):
    s = scheduler(cell)
    for a in _arrivals(cell):
        s.add(a)
    plan = s.replan(now=-10.0)
    (clearance,) = plan.robot_clearance
    assert clearance.robots == ('robot1', 'robot2')
    assert plan.horizon[0] <= clearance.time <= plan.horizon[1]
    assert 0.0 < clearance.distance < 2.0 and not plan.conflicts
    # The same cell with robot 2 (its base, place and picking area) moved next to robot 1.
    def crowd(data):
        data['robots'][1].update(base={'position': [0.3, 0.7, 0.0], 'yaw': 0.0},
                                 place=[0.3, 1.4, 0.3], picking_area=[1.0, 1.6])
    near = _write_cell(tmp_path, crowd)
    crowded = load_cell(near)
    s = scheduler(crowded)
    for a in _arrivals(crowded):
        s.add(a)
    plan = s.replan(now=-10.0)
    (conflict,) = plan.conflicts
    assert conflict.distance < conflict.margin
