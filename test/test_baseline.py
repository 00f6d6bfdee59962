"""The Ruckig time-optimal baseline: closed-form durations, limits, boundary states."""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from energy_planner.errors import InfeasibleError, InvalidRequestError
from energy_planner.resources import robot_config
from energy_planner.robot import load_robot
from energy_planner.trajectory.baseline import time_optimal
from energy_planner.trajectory.evaluate import cost, limit_ratios, uniform_grid
from energy_planner.trajectory.objective import Objective

# Poses of ../shared/bench/problems.yaml.
POSE_A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
POSE_B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
POSE_W = np.array([0.7, -1.9, 1.9, -1.6, -1.57, 0.4])


@pytest.fixture(scope='module')
def ur10():
    return load_robot(robot_config('ur10'))


@pytest.mark.parametrize('joint, distance', [(0, 2.5), (3, 2.0), (2, -2.0)])
def test_single_joint_duration_is_the_closed_form_s_curve(ur10, joint, distance):
    # Rest to rest with both the acceleration and the velocity limit reached (v ≥ a²/j and
    # |D| ≥ v (v/a + a/j)): jerk phases of a/j, constant-acceleration phases, a cruise;
    # T = |D|/v + v/a + a/j.
    v, a, j = (getattr(ur10.limits, name)[joint] for name in ('velocity', 'acceleration',
                                                               'jerk'))
    assert v >= a ** 2 / j and abs(distance) >= v * (v / a + a / j)
    goal = POSE_A.copy()
    goal[joint] += distance
    trajectory = time_optimal(ur10, [POSE_A, goal])
    assert_allclose(trajectory.duration, abs(distance) / v + v / a + a / j, rtol=1e-12)

    samples = trajectory.sample(uniform_grid(trajectory.duration))
    others = np.arange(6) != joint
    assert_allclose(samples.q[:, others], np.tile(POSE_A[others], (2001, 1)), atol=1e-12)
    assert_allclose(np.max(np.abs(samples.qd[:, joint])), v, rtol=1e-9)
    assert_allclose(np.max(np.abs(samples.qdd[:, joint])), a, rtol=1e-9)


@pytest.mark.parametrize('waypoints, duration', [
    ([POSE_A, POSE_B], None), ([POSE_A, POSE_B], 2.0), ([POSE_A, POSE_W, POSE_B], None),
    ([POSE_B, POSE_W, POSE_A], 3.0)])
def test_sampled_motion_respects_velocity_acceleration_and_jerk_limits(ur10, waypoints,
                                                                       duration):
    trajectory = time_optimal(ur10, np.array(waypoints), duration=duration)
    samples = trajectory.sample(uniform_grid(trajectory.duration))
    lim = ur10.limits
    assert np.all(np.abs(samples.qd) <= lim.velocity + 1e-9)
    assert np.all(np.abs(samples.qdd) <= lim.acceleration + 1e-9)
    # q̈ is piecewise linear, so its difference quotients are averages of the jerk.
    jerk = np.diff(samples.qdd, axis=0) / np.diff(samples.t)[:, None]
    assert np.all(np.abs(jerk) <= lim.jerk * (1 + 1e-6))
    if duration is None:
        # Time-optimal: some joint rides a velocity or an acceleration limit.
        ratios = limit_ratios(ur10, samples)
        assert max(ratios.velocity, ratios.acceleration) > 1 - 1e-3


def test_boundary_states_are_reached_exactly(ur10):
    trajectory = time_optimal(ur10, [POSE_A, POSE_B])
    ends = trajectory.sample(np.array([0.0, trajectory.duration]))
    assert_allclose(ends.q, [POSE_A, POSE_B], atol=1e-12)
    assert_allclose(ends.qd, 0.0, atol=1e-12)
    assert_allclose(ends.qdd, 0.0, atol=1e-12)
    assert not trajectory.stops_at_waypoints
    assert_allclose(trajectory.waypoint_times, [0.0, trajectory.duration])


def test_times_outside_the_trajectory_hold_the_boundary_states(ur10):
    start_velocity = np.array([0.5, 0.0, -0.3, 0.0, 0.0, 0.2])
    goal_velocity = np.array([0.0, 0.4, 0.0, 0.0, -0.6, 0.0])
    trajectory = time_optimal(ur10, [POSE_A, POSE_B], start_velocity=start_velocity,
                              goal_velocity=goal_velocity)
    end = trajectory.duration
    samples = trajectory.sample(np.array([-1.0, 0.0, end, end + 1.0]))
    assert_allclose(samples.q, [POSE_A, POSE_A, POSE_B, POSE_B], atol=1e-12)
    assert_allclose(samples.qd, [start_velocity, start_velocity, goal_velocity, goal_velocity],
                    atol=1e-12)


def test_equal_duration_is_met_and_spread_in_proportion(ur10):
    fastest = time_optimal(ur10, [POSE_A, POSE_W, POSE_B])
    duration = 4.0
    stretched = time_optimal(ur10, [POSE_A, POSE_W, POSE_B], duration=duration)
    assert abs(stretched.duration - duration) <= 1e-9
    assert_allclose(stretched.waypoint_times, fastest.waypoint_times * duration
                    / fastest.duration, rtol=1e-9)
    ends = stretched.sample(stretched.waypoint_times)
    assert_allclose(ends.q, [POSE_A, POSE_W, POSE_B], atol=1e-12)
    assert '4 s' in stretched.message


def test_a_slower_equal_duration_motion_costs_less_than_the_fastest(ur10):
    # Problem P3 of problems.yaml (A → B in 2 s). With gravity, effort also charges the
    # holding torque, |τ_g|² per second, so it is compared without gravity.
    fastest = time_optimal(ur10, [POSE_A, POSE_B])
    slower = time_optimal(ur10, [POSE_A, POSE_B], duration=2.0)
    assert abs(slower.duration - 2.0) <= 1e-9 and fastest.duration < 1.9

    def referee(robot, objective, trajectory):
        return cost(robot, objective, trajectory.sample(uniform_grid(trajectory.duration)))

    assert referee(ur10, Objective.ENERGY_LOSS, slower) \
        < referee(ur10, Objective.ENERGY_LOSS, fastest)
    model = ur10.model.copy()
    model.gravity = pin.Motion.Zero()
    weightless = dataclasses.replace(ur10, model=model)
    assert referee(weightless, Objective.EFFORT, slower) \
        < 0.5 * referee(weightless, Objective.EFFORT, fastest)


def test_interior_waypoints_are_passed_at_rest(ur10):
    trajectory = time_optimal(ur10, [POSE_A, POSE_W, POSE_B])
    assert trajectory.stops_at_waypoints
    assert 'rest' in trajectory.message
    assert 0.0 < trajectory.waypoint_times[1] < trajectory.duration
    middle = trajectory.sample(trajectory.waypoint_times[1] + np.array([-1e-9, 0.0, 1e-9]))
    assert_allclose(middle.q, np.tile(POSE_W, (3, 1)), atol=1e-9)
    assert_allclose(middle.qd, 0.0, atol=1e-9)
    # Each segment on its own is time-optimal.
    first = time_optimal(ur10, [POSE_A, POSE_W])
    second = time_optimal(ur10, [POSE_W, POSE_B])
    assert_allclose(trajectory.duration, first.duration + second.duration, rtol=1e-12)


def test_too_short_a_duration_is_infeasible(ur10):
    fastest = time_optimal(ur10, [POSE_A, POSE_B])
    with pytest.raises(InfeasibleError) as error:
        time_optimal(ur10, [POSE_A, POSE_B], duration=0.9 * fastest.duration)
    assert error.value.field == 'duration'


def test_waypoint_outside_the_position_limits_is_invalid(ur10):
    outside = POSE_W.copy()
    outside[2] = 3.2
    with pytest.raises(InvalidRequestError) as error:
        time_optimal(ur10, [POSE_A, outside, POSE_B])
    assert error.value.field == 'waypoints[1]'


@pytest.mark.parametrize('kwargs, field', [
    (dict(start_velocity=[2.5, 0, 0, 0, 0, 0]), 'start_velocity'),
    (dict(goal_acceleration=[0, 0, 0, 0, 0, -13.0]), 'goal_acceleration'),
    (dict(start_acceleration=[0, 0, 0]), 'start_acceleration'),
    (dict(duration=-1.0), 'duration'),
])
def test_bad_boundary_states_are_invalid(ur10, kwargs, field):
    with pytest.raises(InvalidRequestError) as error:
        time_optimal(ur10, [POSE_A, POSE_B], **kwargs)
    assert error.value.field == field


def test_a_profile_overshooting_a_position_limit_is_infeasible(ur10):
    # Ruckig's community edition ignores position limits; the baseline checks them.
    near_limit = POSE_A.copy()
    near_limit[0] = 3.1
    with pytest.raises(InfeasibleError) as error:
        time_optimal(ur10, [near_limit, POSE_A], start_velocity=[2.0, 0, 0, 0, 0, 0])
    assert 'ErrorPositionalLimits' in error.value.reason


def test_a_goal_state_ruckig_rejects_is_infeasible(ur10):
    # At the velocity limit and decelerating: just before, the joint was faster than allowed.
    with pytest.raises(InfeasibleError) as error:
        time_optimal(ur10, [POSE_A, POSE_B], goal_velocity=[2.16, 0, 0, 0, 0, 0],
                     goal_acceleration=[-6.0, 0, 0, 0, 0, 0])
    assert 'ErrorInvalidInput' in error.value.reason
