"""Message ↔ core round trips (no rclpy.init needed)."""
import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from energy_planner_msgs.msg import ErrorCode, TrajectoryProblem as ProblemMsg, Waypoint as WaypointMsg

from energy_planner.errors import InfeasibleError, InvalidRequestError, UnknownRobotError
from energy_planner.nodes import conversions
from energy_planner.robot import Payload
from energy_planner.scheduling.task import cache_key
from energy_planner.trajectory import evaluate, resolution
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.problem import Duration, SolverOptions, TrajectoryProblem, Waypoint

A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
W = np.array([0.7, -1.9, 1.9, -1.6, -1.57, 0.4])
DEFAULTS = conversions.RequestDefaults()
SMALL_CELL = Path(__file__).parent / 'data' / 'small_cell.yaml'


@pytest.mark.parametrize('objective, duration', [
    (objective, duration) for objective in Objective
    for duration in (Duration.given(3.0), Duration.free(), Duration.bounded(1.5, 4.0))
    if not (objective is Objective.TIME and duration.value is not None)])
def test_problem_round_trip(ur10, objective, duration):
    robot = ur10.with_payload(Payload(8.0, [0.0, 0.01, 0.05], np.diag([0.02, 0.03, 0.04])))
    problem = TrajectoryProblem(
        robot, (Waypoint(A, velocity=None), Waypoint(None, None, 0.0, time=1.2,
                                                     position_guess=W),
                Waypoint(B, acceleration=0.5 * np.ones(6))),
        objective, duration, SolverOptions(interior_control_points=5, quadrature_points=17,
                                           max_interior_control_points=9,
                                           refinement_tolerance=0.02, starts=2,
                                           solver='slsqp', knot_placement='uniform',
                                           smoothing_w=0.7))
    msg = conversions.problem_to_msg(problem)
    back = conversions.plan_request_from_msg(msg, {'ur10': ur10}, DEFAULTS).problem
    assert back.objective is objective and back.duration == duration
    assert back.options.interior_control_points == 5 and back.options.quadrature_points == 17
    assert back.options.max_interior_control_points == 9
    assert back.options.refinement_tolerance == 0.02
    assert back.options.starts == 2 and back.options.solver == 'slsqp'
    assert back.options.knot_placement == 'uniform' and back.options.smoothing_w == 0.7
    assert back.robot.model_hash == robot.model_hash
    for mine, theirs in zip(problem.waypoints, back.waypoints):
        for field in ('position', 'velocity', 'acceleration', 'position_guess'):
            a, b = getattr(mine, field), getattr(theirs, field)
            assert (a is None) == (b is None), field
            if a is not None:
                np.testing.assert_array_equal(a, b)
        assert mine.time == theirs.time


def test_payload_round_trip():
    payload = Payload(3.5, [0.1, -0.2, 0.3], [[0.1, 0.01, 0.02], [0.01, 0.2, 0.03],
                                              [0.02, 0.03, 0.3]])
    back = conversions.payload_from_msg(conversions.payload_to_msg(payload))
    assert back.mass == payload.mass
    np.testing.assert_array_equal(back.center_of_mass, payload.center_of_mass)
    np.testing.assert_array_equal(back.inertia, payload.inertia)
    assert conversions.payload_from_msg(conversions.payload_to_msg(None)) is None


def test_joint_trajectory_round_trip(ur10):
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.234567891, 37)
    samples = evaluate.SampledTrajectory(t, *(rng.normal(size=(37, 6)) for _ in range(3)))
    tau = rng.normal(size=(37, 6))
    msg = conversions.joint_trajectory_msg(ur10, samples, tau)
    assert msg.joint_names == list(ur10.joint_names)
    back, back_tau = conversions.samples_from_joint_trajectory(msg)
    np.testing.assert_allclose(back.t, t, atol=1e-9)        # nanosecond stamps
    for field in ('q', 'qd', 'qdd'):
        np.testing.assert_array_equal(getattr(back, field), getattr(samples, field))
    np.testing.assert_array_equal(back_tau, tau)


def test_periodic_grid_ends_on_the_duration():
    np.testing.assert_allclose(evaluate.periodic_grid(1.0, 0.3), [0.0, 0.3, 0.6, 0.9, 1.0])
    np.testing.assert_allclose(evaluate.periodic_grid(0.9, 0.3), [0.0, 0.3, 0.6, 0.9])


def test_task_space_waypoint_resolves_through_ik(ur10):
    msg = ProblemMsg(robot_id='ur10', duration_mode=ProblemMsg.DURATION_GIVEN, duration_s=2.0)
    start = WaypointMsg(positions=list(A))
    goal = WaypointMsg(space=WaypointMsg.TASK_SPACE)
    pose = ur10.tool_pose(B)
    goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = pose.translation
    q = pin.Quaternion(pose.rotation)
    goal.pose.orientation.x, goal.pose.orientation.y = q.x, q.y
    goal.pose.orientation.z, goal.pose.orientation.w = q.z, q.w
    msg.waypoints = [start, goal]
    problem = conversions.plan_request_from_msg(msg, {'ur10': ur10}, DEFAULTS).problem
    resolved = problem.waypoints[1].position
    assert pin.log6(ur10.tool_pose(resolved).inverse() * pose).np == pytest.approx(np.zeros(6),
                                                                                   abs=1e-9)


@pytest.mark.parametrize('error, code', [
    (UnknownRobotError('robot_id', 'x'), ErrorCode.UNKNOWN_ROBOT),
    (InvalidRequestError('waypoints', 'x'), ErrorCode.INVALID_REQUEST),
    (InfeasibleError('pose', 'x'), ErrorCode.INFEASIBLE),
    (RuntimeError('x'), ErrorCode.INTERNAL),
])
def test_error_codes(error, code):
    assert conversions.error_code(error) == code


def test_zero_options_take_the_node_defaults(ur10):
    msg = conversions.problem_to_msg(TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)),
                                                       duration=Duration.given(2.0)))
    msg.options.interior_control_points = 0
    msg.options.max_interior_control_points = 0
    msg.options.quadrature_points = 0
    msg.options.time_budget_s = 0.0
    msg.options.starts, msg.options.solver = 0, ''
    defaults = conversions.RequestDefaults(SolverOptions(interior_control_points=7,
                                                         quadrature_points=11,
                                                         time_budget_s=3.0, starts=2,
                                                         solver='slsqp'), 0.05)
    request = conversions.plan_request_from_msg(msg, {'ur10': ur10}, defaults)
    assert request.problem.options.interior_control_points == 7
    assert request.problem.options.quadrature_points == 11
    assert request.problem.options.time_budget_s == 3.0
    assert request.problem.options.starts == 2
    assert request.problem.options.solver == 'slsqp'
    assert request.sample_period_s == 0.05


def test_a_node_default_refinement_is_what_a_request_leaves_open(ur10):
    """A node that refines by default (``max_interior_control_points:=8``) refines the
    requests that leave the refinement at 0, up to 8; a request that already has 8 or
    more control points, or that says none (its own control points), is planned as it
    is; one below its control points is refused."""
    refining = conversions.RequestDefaults(SolverOptions(max_interior_control_points=8))
    msg = conversions.problem_to_msg(TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)),
                                                       duration=Duration.given(2.0)))

    def refinement(interior, requested):
        msg.options.interior_control_points = interior
        msg.options.max_interior_control_points = requested
        return conversions.plan_request_from_msg(msg, {'ur10': ur10}, refining) \
            .problem.options.max_interior_control_points

    assert refinement(3, 0) == 8
    assert refinement(10, 0) == 0 and refinement(8, 0) == 0
    assert refinement(5, 5) == 0 and refinement(5, 12) == 12
    with pytest.raises(InvalidRequestError, match='options.max_interior_control_points'):
        refinement(5, 4)


def test_a_problem_without_refinement_stays_so_through_a_refining_node(ur10):
    """What a cell's planning section says (no refinement unless it asks) holds over ROS
    as in process: its task messages, and the cost-model solves sent from them, are not
    refined by a node whose default refines, and a refining task keeps its own top."""
    refining = conversions.RequestDefaults(SolverOptions(max_interior_control_points=8))
    for top in (0, 6):
        problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.ENERGY_LOSS,
                                    Duration.free(), SolverOptions(
                                        interior_control_points=2,
                                        max_interior_control_points=top))
        task = conversions.task_plan_msg(problem, 0.02, None)
        solve = conversions.build_solve_msg(conversions.cost_model_goal(problem, 'a').problem,
                                            Objective.ENERGY_LOSS, 3.0, None)
        for msg in (task, solve):
            options = conversions.plan_request_from_msg(msg, {'ur10': ur10},
                                                        refining).problem.options
            assert options.max_interior_control_points == top
            assert options.interior_control_points == 2

# --- the cell's and the cost-model builds' messages -------------------------------------

@pytest.mark.parametrize('seconds', [0.0, 1e-9, 1.5, 1766239200.123456789, 2.0 - 4e-10])
def test_time_round_trip_to_the_nanosecond(seconds):
    msg = conversions.time_msg(seconds)
    assert 0 <= msg.nanosec < 1_000_000_000
    assert conversions.seconds_from_time(msg) == pytest.approx(seconds, abs=1e-9)


@pytest.mark.parametrize('mass', [None, 3.5])
def test_arrival_round_trip(mass):
    from energy_planner.cell_file import load_cell
    cell_model = load_cell(SMALL_CELL)
    from energy_planner.cell import ObjectArrival
    lateral = 0.5 * cell_model.conveyor_in.width * 0.5
    arrival = ObjectArrival('box-7', 7, 1234.25, (0.125, lateral), mass)
    msg = conversions.arrival_to_msg(arrival)
    back = conversions.arrival_from_msg(msg, cell_model, now_s=1234.0)
    assert back == arrival


def test_a_build_solve_asks_for_what_the_builder_reads(ur10):
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.ENERGY_LOSS,
                                Duration.free())
    task = conversions.problem_to_msg(problem)
    warm = (5, [0.1, 0.2], [1.0])
    given = conversions.build_solve_msg(task, Objective.ENERGY_LOSS, 2.5, warm)
    assert (given.duration_mode, given.duration_s) == (ProblemMsg.DURATION_GIVEN, 2.5)
    assert given.options.compute_duration_slope and given.options.skip_baseline
    assert given.options.warm_start_interior_control_points == 5
    fastest = conversions.build_solve_msg(task, Objective.TIME, None, None)
    assert fastest.objective == ProblemMsg.TIME
    assert fastest.duration_mode == ProblemMsg.DURATION_FREE
    assert not fastest.options.compute_duration_slope
    assert not fastest.options.warm_start_spline_coordinates
    # The minimum time of a task whose plans refine: at the first rung alone.
    refines = dataclasses.replace(problem, options=SolverOptions(
        interior_control_points=3, max_interior_control_points=9))
    refining = conversions.problem_to_msg(refines)
    first = conversions.build_solve_msg(conversions.with_plan_options(
        refining, resolution.unrefined(refines).options), Objective.TIME, None, None)
    request = conversions.plan_request_from_msg(first, {'ur10': ur10}, DEFAULTS)
    assert resolution.ladder(request.problem.options.interior_control_points,
                             request.problem.options.max_interior_control_points) == [3]
    assert refining.options.max_interior_control_points == 9
    # The task's own message is left as it was.
    assert task.objective == ProblemMsg.ENERGY_LOSS and not task.options.skip_baseline
    # A cost model's task ignores the duration it is sent with.
    sent = conversions.build_solve_msg(task, Objective.ENERGY_LOSS, 2.5, None)
    back = conversions.cost_model_task_from_msg(sent, {'ur10': ur10}, DEFAULTS, 'problem')
    assert back.duration == Duration.free() and back.objective is Objective.ENERGY_LOSS


def test_a_cost_model_solve_plans_what_its_model_is_keyed_by(ur10):
    """A BuildCostModel goal that leaves its options at 0 is keyed by the cost_model
    node's defaults (``cache_key``); the solves the node sends carry them, so that a
    worker started with other defaults plans the task the key names."""
    goal = conversions.problem_to_msg(TrajectoryProblem(
        ur10, (Waypoint(A), Waypoint(B)), Objective.ENERGY_LOSS, Duration.free()))
    for field in ('interior_control_points', 'quadrature_points', 'hull_refinement',
                  'max_interior_control_points'):
        setattr(goal.options, field, 0)
    goal.options.refinement_tolerance = goal.options.collision_margin_m = 0.0
    goal.options.smoothing_w, goal.options.starts = 0.0, 0
    goal.options.solver = goal.options.knot_placement = ''
    goal.options.collisions = goal.options.COLLISIONS_DEFAULT
    task = conversions.cost_model_task_from_msg(goal, {'ur10': ur10}, DEFAULTS, 'problem')
    worker = conversions.RequestDefaults(SolverOptions(
        interior_control_points=8, quadrature_points=40, hull_refinement=2,
        max_interior_control_points=12, refinement_tolerance=0.05, check_collisions=False,
        collision_margin_m=0.05, starts=3, solver='slsqp', knot_placement='uniform',
        smoothing_w=2.0))
    sent = conversions.build_solve_msg(conversions.with_plan_options(goal, task.options),
                                       Objective.ENERGY_LOSS, 3.0, None)
    planned = conversions.plan_request_from_msg(sent, {'ur10': ur10}, worker).problem
    assert cache_key(planned) == cache_key(task)
    # The goal itself is left as it was.
    assert goal.options.interior_control_points == 0

def test_a_plan_message_carries_the_b_spline_its_trajectory_samples(ur10):
    """A consumer that rebuilds the B-spline from the message alone (its knots, reduced
    coordinates and sector durations; the boundary control points by the closed form of
    eq. 3.2.12 on those knots) gets the positions of its JointTrajectory."""
    from energy_planner.trajectory.optimizer import plan
    from energy_planner.trajectory.spline import ORDER, basis_matrix
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.EFFORT,
                                Duration.given(2.0), SolverOptions(time_budget_s=60.0))
    msg = conversions.plan_to_msg(plan(problem), 0.05, None)
    knots = np.asarray(msg.knots)
    a, b = knots[ORDER], knots[ORDER + 1]
    z = np.asarray(msg.spline_coordinates).reshape(msg.interior_control_points + 6, 6)
    T = msg.sector_durations_s[0]
    q0, dq0, ddq0, q1, dq1, ddq1 = z[0], z[1] / T, z[2] / T ** 2, z[-1], z[-2] / T, z[-3] / T ** 2
    a, b = a * T, b * T
    c = np.concatenate([[q0, q0 + a / 3 * dq0, q0 + (a + b) / 3 * dq0 + a * b / 6 * ddq0],
                        z[3:-3],
                        [q1 - (a + b) / 3 * dq1 + a * b / 6 * ddq1, q1 - a / 3 * dq1, q1]])
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                  for p in msg.trajectory.points])
    positions = np.array([p.positions for p in msg.trajectory.points])
    np.testing.assert_allclose(basis_matrix(knots, ORDER, t / T) @ c, positions,
                               rtol=0, atol=1e-9)
