"""The plan_base_placement service of trajectory_service over real DDS, in-process."""
import numpy as np
import pinocchio as pin
import pytest
from energy_planner_msgs.msg import ErrorCode, TrajectoryProblem, Waypoint
from energy_planner_msgs.srv import PlanBasePlacement
from rclpy.parameter import Parameter

from energy_planner.nodes import conversions
from energy_planner.nodes.trajectory_service import TrajectoryServiceNode
from energy_planner.robot import Payload
from energy_planner.trajectory import evaluate
from rostools import call, ros_session

A = [0.0, -1.8, 1.6, -1.4, -1.57, 0.0]
B = [1.4, -1.1, 0.9, -1.3, -1.57, 0.8]
PAYLOAD = Payload(8.0, np.zeros(3), np.zeros((3, 3)))


@pytest.fixture(scope='module')
def session():
    def worker(context):
        return TrajectoryServiceNode(context=context,
                                     parameter_overrides=[Parameter('time_budget_s', value=10.0)])
    with ros_session(worker) as (executor, client_node, _):
        yield executor, client_node.create_client(PlanBasePlacement, 'plan_base_placement')


def _pose_msg(waypoint, pose):
    waypoint.space = Waypoint.TASK_SPACE
    waypoint.pose.position.x, waypoint.pose.position.y, waypoint.pose.position.z = \
        (float(v) for v in pose.translation)
    q = pin.Quaternion(pose.rotation)
    waypoint.pose.orientation.x, waypoint.pose.orientation.y, waypoint.pose.orientation.z, \
        waypoint.pose.orientation.w = q.x, q.y, q.z, q.w
    return waypoint


def request(ur10, **fields):
    """A → B, 2 s, the UR10 at the world origin; tool poses those of A and B there."""
    req = PlanBasePlacement.Request(robot_id='ur10', objective=TrajectoryProblem.EFFORT)
    req.base_pose.orientation.w = 1.0
    motion = TrajectoryProblem(duration_mode=TrajectoryProblem.DURATION_GIVEN, duration_s=2.0)
    motion.payload = conversions.payload_to_msg(PAYLOAD)
    motion.waypoints = [_pose_msg(Waypoint(), ur10.tool_pose(np.array(q))) for q in (A, B)]
    req.motions = [motion]
    req.options.interior_control_points = 3
    req.options.quadrature_points = 12
    req.options.sample_period_s = 0.02
    req.free = ['x', 'y']
    req.lower, req.upper = [-0.05, -0.05], [0.05, 0.05]
    req.max_evaluations = 6
    for name, value in fields.items():
        setattr(req, name, value)
    return req


def test_the_placement_lowers_the_cost_within_its_bounds_and_holds_every_limit(session, ur10):
    executor, client = session
    response = call(executor, client, request(ur10), timeout_s=300)
    assert response.success, response.message
    assert response.error_code.value == ErrorCode.SUCCESS
    assert response.cost <= response.start_cost
    moved = np.array(response.coordinates) - np.array(response.start_coordinates)
    assert np.all(np.abs(moved[:2]) <= 0.05 + 1e-9) and np.allclose(moved[2:], 0.0)
    (plan,) = response.plans
    samples, _ = conversions.samples_from_joint_trajectory(plan.trajectory)
    ratios = evaluate.limit_ratios(ur10.with_payload(PAYLOAD), samples)
    assert ratios.within(1e-3), ratios


@pytest.mark.parametrize('change, code, field', [
    ({'robot_id': 'ur5'}, ErrorCode.UNKNOWN_ROBOT, 'robot_id'),
    ({'objective': TrajectoryProblem.TIME}, ErrorCode.INVALID_REQUEST, 'objective'),
    ({'free': ['x', 'twist']}, ErrorCode.INVALID_REQUEST, 'placement.free'),
    ({'lower': [-0.1]}, ErrorCode.INVALID_REQUEST, 'lower'),
    ({'motions': []}, ErrorCode.INVALID_REQUEST, 'motions'),
])
def test_bad_requests_name_the_field(session, ur10, change, code, field):
    executor, client = session
    response = call(executor, client, request(ur10, **change))
    assert not response.success
    assert response.error_code.value == code
    assert response.message.startswith(field), response.message
