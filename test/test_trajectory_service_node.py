"""trajectory_service over real DDS, in-process: good and bad requests, action, cancel."""
import math
import sys
import time

import numpy as np
import pytest
from energy_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from energy_planner_msgs.msg import ErrorCode, TrajectoryProblem, Waypoint
from energy_planner_msgs.srv import PlanTrajectory
from rclpy.action import ActionClient
from rclpy.parameter import Parameter

from energy_planner.nodes.trajectory_service import TrajectoryServiceNode
from energy_planner.trajectory import optimizer, resolution, sensitivity
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.problem import Duration, SolverOptions
from energy_planner.trajectory.problem import TrajectoryProblem as TrajectoryProblemCore
from energy_planner.trajectory.problem import Waypoint as WaypointCore
from rostools import call, ros_session, spin_until_done

A = [0.0, -1.8, 1.6, -1.4, -1.57, 0.0]
B = [1.4, -1.1, 0.9, -1.3, -1.57, 0.8]


def joint_waypoint(q, **fields):
    return Waypoint(space=Waypoint.JOINT_SPACE, positions=list(map(float, q)), **fields)


def problem(waypoints=None, **fields):
    msg = TrajectoryProblem(robot_id='ur10', objective=TrajectoryProblem.EFFORT,
                            duration_mode=TrajectoryProblem.DURATION_GIVEN, duration_s=2.0)
    msg.waypoints = waypoints if waypoints is not None else [joint_waypoint(A), joint_waypoint(B)]
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


@pytest.fixture(scope='module')
def session():
    def make(context):
        return TrajectoryServiceNode(
            context=context,
            parameter_overrides=[Parameter('time_budget_s', value=20.0),
                                 Parameter('sample_period_s', value=0.02)])
    with ros_session(make) as (executor, client_node, _):
        service = client_node.create_client(PlanTrajectory, 'plan_trajectory')
        action = ActionClient(client_node, PlanTrajectoryAction, 'plan_trajectory')
        yield executor, client_node, service, action
        action.destroy()


def plan(session, msg):
    executor, _, service, _ = session
    return call(executor, service, PlanTrajectory.Request(problem=msg))


def test_a_good_request_is_planned_within_limits(session):
    response = plan(session, problem())
    assert response.success, response.message
    assert response.error_code.value == ErrorCode.SUCCESS
    points = response.plan.trajectory.points
    assert response.plan.trajectory.joint_names[0] == 'shoulder_pan_joint'
    np.testing.assert_allclose(points[0].positions, A, atol=1e-9)
    np.testing.assert_allclose(points[-1].positions, B, atol=1e-9)
    end = points[-1].time_from_start
    assert end.sec + end.nanosec * 1e-9 == pytest.approx(2.0)
    assert len(points[0].effort) == 6 and len(points[0].accelerations) == 6
    report = response.plan.constraints
    assert max(report.max_torque_ratio, report.max_velocity_ratio,
               report.max_acceleration_ratio) <= 1.0 + 1e-3
    assert response.plan.baseline.available
    assert response.plan.cost < response.plan.baseline.equal_duration_cost


def test_a_refined_plan_reports_the_duration_slope_of_its_finest_rung(session, ur10):
    """The slope of the plan refined to k = 8 is that of the k = 8 rung's layout (the
    request's own, k = 5, gave a number of the wrong layout)."""
    msg = problem()
    msg.options.max_interior_control_points = 8
    msg.options.compute_duration_slope = True
    response = plan(session, msg)
    assert response.success, response.message
    here = TrajectoryProblemCore(ur10, (WaypointCore(np.array(A)), WaypointCore(np.array(B))),
                                 Objective.EFFORT, Duration.given(2.0),
                                 SolverOptions(max_interior_control_points=8))
    result = optimizer.plan(here)
    assert response.plan.interior_control_points == result.trajectory.spline.n_interior == 8
    expected = sensitivity.duration_slope(resolution.solved_problem(here, result),
                                          result.decision).slope
    assert response.plan.duration_slope == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize('mutate, code, field', [
    (lambda m: setattr(m, 'robot_id', 'ur5'), ErrorCode.UNKNOWN_ROBOT, 'problem.robot_id'),
    (lambda m: setattr(m.waypoints[0], 'positions', [0.0] * 5), ErrorCode.INVALID_REQUEST,
     'problem.waypoints[0].position'),
    (lambda m: setattr(m.waypoints[1], 'positions', [math.nan] * 6), ErrorCode.INVALID_REQUEST,
     'problem.waypoints[1].position'),
    (lambda m: setattr(m.waypoints[1], 'positions', [4.0] + B[1:]), ErrorCode.INVALID_REQUEST,
     'problem.waypoints[1].position'),
    (lambda m: setattr(m, 'waypoints', []), ErrorCode.INVALID_REQUEST, 'problem.waypoints'),
    (lambda m: setattr(m, 'duration_s', -1.0), ErrorCode.INVALID_REQUEST, 'problem.duration_s'),
    (lambda m: setattr(m, 'duration_s', 0.2), ErrorCode.INFEASIBLE, 'sector 0'),
    (lambda m: setattr(m, 'objective', 7), ErrorCode.INVALID_REQUEST, 'problem.objective'),
    (lambda m: setattr(m.payload, 'mass', -3.0), ErrorCode.INVALID_REQUEST,
     'problem.payload.mass'),
])
def test_bad_requests_get_the_error_code_and_the_field(session, mutate, code, field):
    msg = problem()
    mutate(msg)
    response = plan(session, msg)
    assert not response.success
    assert response.error_code.value == code, response.message
    assert field in response.message


def test_an_unreachable_pose_is_infeasible_and_says_so(session):
    far = Waypoint(space=Waypoint.TASK_SPACE)
    far.pose.position.x, far.pose.orientation.w = 5.0, 1.0
    response = plan(session, problem([joint_waypoint(A), far]))
    assert response.error_code.value == ErrorCode.INFEASIBLE
    assert 'unreachable' in response.message and 'problem.waypoints[1].pose' in response.message


def test_the_node_still_serves_after_bad_requests(session):
    plan(session, problem(robot_id='nobody'))
    assert plan(session, problem()).success


def test_the_action_reports_progress_and_result(session):
    executor, _, _, action = session
    assert action.wait_for_server(timeout_sec=10)
    feedback = []
    goal = action.send_goal_async(PlanTrajectoryAction.Goal(
        problem=problem(duration_mode=TrajectoryProblem.DURATION_FREE)),
        feedback_callback=lambda msg: feedback.append(msg.feedback))
    spin_until_done(executor, goal, 10)
    handle = goal.result()
    assert handle.accepted
    result = handle.get_result_async()
    spin_until_done(executor, result, 60)
    answer = result.result().result
    assert answer.success, answer.message
    assert answer.plan.duration_s > 0
    assert feedback and all(f.iteration > 0 for f in feedback)


def test_cancel_stops_the_solve_and_the_node_stays_healthy(session):
    executor, _, _, action = session
    slow = problem(duration_mode=TrajectoryProblem.DURATION_FREE,
                   objective=TrajectoryProblem.ENERGY_LOSS)
    slow.options.interior_control_points = 24
    slow.options.quadrature_points = 120
    feedback = []
    goal = action.send_goal_async(PlanTrajectoryAction.Goal(problem=slow),
                                  feedback_callback=lambda msg: feedback.append(msg))
    spin_until_done(executor, goal, 10)
    handle = goal.result()
    deadline = time.monotonic() + 10
    while not feedback and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert feedback, 'no feedback before cancel'
    canceled_at = time.monotonic()
    cancel = handle.cancel_goal_async()
    spin_until_done(executor, cancel, 10)
    result = handle.get_result_async()
    spin_until_done(executor, result, 30)
    assert time.monotonic() - canceled_at < 5.0
    answer = result.result().result
    assert answer.error_code.value == ErrorCode.CANCELED
    assert plan(session, problem()).success




def test_a_warm_started_request_on_two_solver_processes_is_the_plan_in_process():
    """With a warm start the node solves it and the default guess at once, each on one of
    its two solver processes; the answer is optimizer.plan's from both in turn."""
    from energy_planner.nodes import conversions
    from energy_planner.trajectory.optimizer import plan as plan_here

    def make(context):
        return TrajectoryServiceNode(
            context=context, parameter_overrides=[Parameter('solver_processes', value=2),
                                                  Parameter('sample_period_s', value=0.02)])
    with ros_session(make) as (executor, client_node, (node,)):
        service = client_node.create_client(PlanTrajectory, 'plan_trajectory')
        neighbour = call(executor, service, PlanTrajectory.Request(problem=problem()))
        assert neighbour.success, neighbour.message
        msg = problem(duration_s=2.5)
        msg.options.skip_baseline = True
        msg.options.warm_start_interior_control_points = neighbour.plan.interior_control_points
        msg.options.warm_start_spline_coordinates = neighbour.plan.spline_coordinates
        msg.options.warm_start_sector_durations_s = neighbour.plan.sector_durations_s
        response = call(executor, service, PlanTrajectory.Request(problem=msg))
        request = conversions.plan_request_from_msg(msg, node.robots, node.defaults)
    assert len(request.initial) == 2
    here = plan_here(request.problem, initial=request.initial)
    assert response.success, response.message
    assert response.plan.cost == here.cost
    assert response.plan.iterations == here.iterations
    assert response.plan.start == here.start != ''
    np.testing.assert_array_equal(response.plan.spline_coordinates,
                                  np.concatenate([z.ravel() for z in here.trajectory.reduced]))
