"""The demo's clearance report: the published timelines checked at every sample, each
robot against itself and the cell's obstacles and the robots against each other."""
import dataclasses

import numpy as np
from energy_planner_msgs.msg import Schedule

from energy_planner.cell_file import load_cell
from energy_planner.nodes import conversions
from energy_planner.nodes.demo import _clearance
from energy_planner.nodes.conversions import time_msg
from energy_planner.trajectory import evaluate
from energy_planner.trajectory.collision import CollisionGeometry


def schedule(cell, positions: dict, start_s: dict) -> Schedule:
    """A Schedule whose timeline of robot name holds positions[name] (N, 6), one sample
    per sample period from start_s[name]."""
    msg = Schedule()
    for r in cell.robots:
        q = positions[r.name]
        t = np.arange(len(q)) * cell.sample_period_s
        zeros = np.zeros_like(q)
        trajectory = conversions.joint_trajectory_msg(
            r.robot, evaluate.SampledTrajectory(t, q, zeros, zeros), zeros)
        trajectory.header.stamp = time_msg(start_s[r.name])
        msg.robot_ids.append(r.name)
        msg.timelines.append(trajectory)
    return msg


def into_the_conveyor(cell) -> np.ndarray:
    """A configuration of robot 1 that reaches into an obstacle."""
    geometry = CollisionGeometry(cell.robots[0].robot)
    rng = np.random.default_rng(0)
    q = rng.uniform(-3.0, 3.0, (400, 6))
    return q[np.argmin(geometry.distance_values(q).min(axis=1))]


def test_resting_robots_clear_the_margin_and_a_motion_into_an_obstacle_does_not(capsys):
    shipped = load_cell('pick_and_place')
    cell = dataclasses.replace(shipped, options=dataclasses.replace(shipped.options,
                                                                    check_collisions=True))
    home = {r.name: np.tile(r.home, (50, 1)) for r in cell.robots}
    starts = {'robot1': 100.0, 'robot2': 100.5}      # overlapping, not aligned
    assert not _clearance(cell, schedule(cell, home, starts))
    out = capsys.readouterr().out
    assert 'robot1-robot2' in out and 'CLOSER' not in out

    path = home.copy()
    path['robot1'] = np.vstack([home['robot1'][:25], np.tile(into_the_conveyor(cell), (5, 1)),
                                home['robot1'][:20]])
    assert _clearance(cell, schedule(cell, path, starts))
    assert 'CLOSER THAN THE MARGIN' in capsys.readouterr().out
    # Reported, not failed, where the cell does not check collisions in planning.
    unchecked = dataclasses.replace(cell, options=dataclasses.replace(cell.options,
                                                                      check_collisions=False))
    assert not _clearance(unchecked, schedule(unchecked, path, starts))
    assert 'not checked in planning' in capsys.readouterr().out


def test_the_table_reads_the_schedules_energies_and_counts_the_scheduled_objects():
    from energy_planner_msgs.msg import ScheduledTask
    from energy_planner.nodes.demo import OBJECTIVES, table
    schedules = {}
    for k, objective in enumerate(OBJECTIVES):
        msg = Schedule(realized_energy=900.0 + k, idle_energy=300.0, baseline_energy=1600.0,
                       baseline_idle_energy=400.0)
        msg.tasks = [ScheduledTask(status=ScheduledTask.DONE),
                     ScheduledTask(status=ScheduledTask.UNSCHEDULABLE, reason='no robot')]
        schedules[objective] = msg
    rows = table(schedules, objects=2)
    assert [r.objective for r in rows] == list(OBJECTIVES)
    for k, row in enumerate(rows):
        assert (row.motion_energy_j, row.idle_energy_j) == (900.0 + k, 300.0)
        assert (row.baseline_motion_energy_j, row.baseline_idle_energy_j) == (1200.0, 400.0)
        assert (row.scheduled, row.objects) == (1, 2)


def test_the_clearance_report_keeps_the_closest_robot_and_pair_for_the_page():
    shipped = load_cell('pick_and_place')
    cell = dataclasses.replace(shipped, options=dataclasses.replace(shipped.options,
                                                                    check_collisions=True))
    home = {r.name: np.tile(r.home, (50, 1)) for r in cell.robots}
    path = home.copy()
    path['robot1'] = np.vstack([home['robot1'][:25], np.tile(into_the_conveyor(cell), (5, 1)),
                                home['robot1'][:20]])
    results = []
    assert _clearance(cell, schedule(cell, path, {'robot1': 0.0, 'robot2': 0.0}),
                      'energy_loss', results)
    (found,) = results
    assert (found.objective, found.robot_name, found.pair_name) == (
        'energy_loss', 'robot1', 'robot1-robot2')
    assert found.closer and found.robot_m < cell.options.collision_margin_m < found.pair_m
    assert found.margin_m == cell.options.collision_margin_m


def test_unscheduled_objects_are_listed_with_their_reasons():
    from energy_planner_msgs.msg import ScheduledTask
    from energy_planner.nodes.demo import OBJECTIVES, unscheduled
    schedules = {o: Schedule() for o in OBJECTIVES}
    schedules[OBJECTIVES[1]].tasks = [
        ScheduledTask(object_id='object1', status=ScheduledTask.DONE),
        ScheduledTask(object_id='object2', status=ScheduledTask.UNSCHEDULABLE,
                      reason='left every picking area')]
    assert unscheduled(schedules) == ((OBJECTIVES[1], 'object2', 'left every picking area'),)
