"""Inverse kinematics and task-space → joint-space maps (thesis Algorithm 1, 3.1), UR10."""
import dataclasses
import logging
import re

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from energy_planner.errors import InfeasibleError, InvalidRequestError
from energy_planner.resources import robot_config
from energy_planner.robot import load_robot
from energy_planner.trajectory.ik import (joint_acceleration, joint_velocity,
                                          pose_from_position_quaternion, solve_ik)

# Poses of the benchmark (shared/bench/problems.yaml).
Q_A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
Q_B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
# wrist_2 = 0 aligns the wrist_1 and wrist_3 axes: J loses rank.
Q_WRIST_SINGULAR = np.array([0.3, -1.2, 1.1, -1.0, 0.0, 0.4])


@pytest.fixture(scope='module')
def robot():
    return load_robot(robot_config('ur10'))


def pose_error(robot, q, target):
    """‖log(T(q)⁻¹ 𝒯)‖, independent of the solver's own bookkeeping."""
    return np.linalg.norm(pin.log6(robot.tool_pose(q).actInv(target)).vector)


def local_jacobian(robot, q):
    return pin.computeFrameJacobian(robot.model, robot.model.createData(), q,
                                    robot.tool_frame_id, pin.LOCAL)


def random_configuration(robot, rng):
    """Inside the limits with a margin, away from the wrist singularity (wrist_2 = 0)."""
    low, high = robot.limits.position_min, robot.limits.position_max
    q = rng.uniform(0.9 * low, 0.9 * high)
    q[4] = np.copysign(max(abs(q[4]), 0.3), q[4])
    return q


def assert_within_limits(robot, q):
    assert np.all(q >= robot.limits.position_min)
    assert np.all(q <= robot.limits.position_max)


@pytest.mark.parametrize('case', range(8))
def test_round_trip_from_perturbed_seed(robot, case):
    rng = np.random.default_rng(case)
    q_true = random_configuration(robot, rng)
    target = robot.tool_pose(q_true)
    seed = np.clip(q_true + rng.normal(scale=0.2, size=robot.dof),
                   robot.limits.position_min, robot.limits.position_max)

    q = solve_ik(robot, target, seed)

    reached = robot.tool_pose(q)
    assert_allclose(reached.translation, target.translation, atol=1e-9)
    assert_allclose(reached.rotation, target.rotation, atol=1e-9)
    assert_within_limits(robot, q)


def test_seeded_from_the_solution_returns_it(robot):
    q = solve_ik(robot, robot.tool_pose(Q_B), Q_B)
    assert_allclose(q, Q_B, atol=1e-9)


def test_stays_on_the_branch_of_the_seed(robot):
    target = robot.tool_pose(Q_B)
    # A far seed leads to another IK branch (elbow flipped) of the same pose ...
    other = solve_ik(robot, target, np.zeros(robot.dof))
    assert pose_error(robot, other, target) <= 1e-9
    assert np.linalg.norm(other - Q_B) > 1.0
    # ... so a seed near either branch must return that branch, not just any solution.
    offset = np.array([0.05, -0.04, 0.03, -0.05, 0.04, -0.03])
    for branch in (Q_B, other):
        assert_allclose(solve_ik(robot, target, branch + offset), branch, atol=1e-8)


def test_problem_pose_b_from_seed_a(robot):
    target = robot.tool_pose(Q_B)
    q = solve_ik(robot, target, Q_A)
    assert pose_error(robot, q, target) <= 1e-9
    assert_within_limits(robot, q)


def test_restarts_when_the_seed_stalls(robot, caplog):
    # From this seed the iteration settles in a local minimum of ‖S‖ (about 0.016).
    q_true = np.array([-0.91, -2.5, 0.9, -0.79, 0.37, 2.44])
    seed = np.array([0.98, -2.12, 1.21, 1.07, 0.35, 2.13])
    target = robot.tool_pose(q_true)

    with caplog.at_level(logging.DEBUG, logger='energy_planner.trajectory.ik'):
        q = solve_ik(robot, target, seed)

    assert 'retrying' in caplog.text
    assert pose_error(robot, q, target) <= 1e-9
    assert_within_limits(robot, q)
    # The restarts find several branches of this pose; q_true is the one nearest the seed.
    assert_allclose(q, q_true, atol=1e-8)


def test_returns_the_2pi_equivalent_nearest_the_seed(robot):
    # With ±2π limits every joint angle has two equivalents inside the limits. The
    # seed stalls (as in the test above) and the restarts, spread over the limits, land
    # on arbitrary equivalents; the answer must still be near the seed joint by joint.
    wide = dataclasses.replace(robot, limits=dataclasses.replace(
        robot.limits, position_min=np.full(6, -2 * np.pi), position_max=np.full(6, 2 * np.pi)))
    q_true = np.array([-0.91, -2.5, 0.9, -0.79, 0.37, 2.44 - 2 * np.pi])
    seed = np.array([0.98, -2.12, 1.21, 1.07, 0.35, 2.13 - 2 * np.pi])
    target = wide.tool_pose(q_true)

    q = solve_ik(wide, target, seed)

    assert pose_error(wide, q, target) <= 1e-9
    assert_within_limits(wide, q)
    assert np.all(np.abs(q - seed) <= np.pi + 1e-9)


def test_wraps_a_joint_past_its_limit_instead_of_sticking_there(robot):
    # wrist_3 at 3.3 rad is outside the ±π limits; the same pose has wrist_3 at 3.3 − 2π.
    q_true = np.array([0.5, -1.2, 1.0, -1.1, 1.2, 3.3])
    seed = np.array([0.5, -1.2, 1.0, -1.1, 1.2, 3.1])
    target = robot.tool_pose(q_true)

    q = solve_ik(robot, target, seed)

    assert pose_error(robot, q, target) <= 1e-9
    assert_within_limits(robot, q)
    assert_allclose(q, q_true - [0, 0, 0, 0, 0, 2 * np.pi], atol=1e-8)


def test_unreachable_pose_is_infeasible(robot):
    target = pin.SE3(np.eye(3), np.array([5.0, 0.0, 0.0]))
    with pytest.raises(InfeasibleError) as error:
        solve_ik(robot, target, Q_A, field='waypoints[1].pose')
    assert error.value.field == 'waypoints[1].pose'
    assert 'unreachable' in error.value.reason
    # The UR10 reaches about 1.3 m: the reported residual must reflect the real gap.
    position_error = float(re.search(r'position error of ([0-9.e+-]+) m',
                                     error.value.reason).group(1))
    assert position_error > 3.0
    assert 'orientation error' in error.value.reason


@pytest.mark.parametrize('bad', [np.nan, np.inf])
def test_non_finite_target_is_invalid(robot, bad):
    target = pin.SE3(np.eye(3), np.array([0.5, bad, 0.5]))
    with pytest.raises(InvalidRequestError) as error:
        solve_ik(robot, target, Q_A, field='goal')
    assert error.value.field == 'goal'


@pytest.mark.parametrize('rotation', [np.diag([1.0, 1.0, 1.1]), np.diag([1.0, 1.0, -1.0])],
                         ids=['scaled', 'reflection'])
def test_non_rigid_target_is_invalid(robot, rotation):
    with pytest.raises(InvalidRequestError) as error:
        solve_ik(robot, pin.SE3(rotation, np.array([0.5, 0.2, 0.5])), Q_A, field='goal')
    assert 'orthonormal' in error.value.reason


def test_pose_from_position_quaternion():
    angle = 0.3
    pose = pose_from_position_quaternion([0.1, -0.2, 0.3],
                                         [0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)])
    rotation_z = np.array([[np.cos(angle), -np.sin(angle), 0.0],
                           [np.sin(angle), np.cos(angle), 0.0],
                           [0.0, 0.0, 1.0]])
    assert_allclose(pose.rotation, rotation_z, atol=1e-15)
    assert_allclose(pose.translation, [0.1, -0.2, 0.3])


def test_almost_unit_quaternion_is_normalized():
    quaternion = np.array([0.1, 0.2, 0.3, 0.9])
    quaternion *= (1.0 + 5e-7) / np.linalg.norm(quaternion)
    rotation = pose_from_position_quaternion(np.zeros(3), quaternion).rotation
    assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-14)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-14)


def test_non_unit_quaternion_is_invalid():
    with pytest.raises(InvalidRequestError) as error:
        pose_from_position_quaternion([0.0, 0.0, 0.5], [0.0, 0.0, 0.0, 1.1],
                                      field='waypoints[0].pose')
    assert error.value.field == 'waypoints[0].pose'
    assert 'not a unit quaternion' in error.value.reason


def test_non_finite_position_is_invalid():
    with pytest.raises(InvalidRequestError):
        pose_from_position_quaternion([0.0, np.nan, 0.5], [0.0, 0.0, 0.0, 1.0])


@pytest.mark.parametrize('case', range(4))
def test_joint_velocity_realizes_the_twist(robot, case):
    rng = np.random.default_rng(100 + case)
    q = random_configuration(robot, rng)
    twist = rng.normal(size=6)

    qd = joint_velocity(robot, q, twist)

    assert_allclose(local_jacobian(robot, q) @ qd, twist, atol=1e-12)
    # Independently of any Jacobian: the body twist is log(T(q − q̇h)⁻¹ T(q + q̇h)) / 2h.
    h = 1e-5
    relative = robot.tool_pose(q - qd * h).actInv(robot.tool_pose(q + qd * h))
    assert_allclose(pin.log6(relative).vector / (2 * h), twist, atol=1e-6)


def test_joint_velocity_at_a_singularity_is_infeasible(robot):
    with pytest.raises(InfeasibleError) as error:
        joint_velocity(robot, Q_WRIST_SINGULAR, np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]),
                       field='waypoints[2].twist')
    assert error.value.field == 'waypoints[2].twist'
    assert 'singular' in error.value.reason


def test_joint_velocity_at_rest_needs_no_inversion(robot):
    assert_allclose(joint_velocity(robot, Q_WRIST_SINGULAR, np.zeros(6)), np.zeros(6))


@pytest.mark.parametrize('case', range(4))
def test_joint_acceleration_realizes_the_twist_derivative(robot, case):
    rng = np.random.default_rng(200 + case)
    q0 = random_configuration(robot, rng)
    qd0 = rng.normal(size=robot.dof)
    accel = rng.normal(size=6)

    qdd = joint_acceleration(robot, q0, qd0, accel)

    # Differentiate the body twist V(t) = J(q(t)) q̇(t) along q(t) = q0 + q̇0 t + ½ q̈ t².
    def twist(t):
        return local_jacobian(robot, q0 + qd0 * t + 0.5 * qdd * t ** 2) @ (qd0 + qdd * t)

    h = 1e-5
    assert_allclose((twist(h) - twist(-h)) / (2 * h), accel, atol=1e-5)


def test_joint_acceleration_ignores_velocity_only_when_at_rest(robot):
    # With q̇ = 0 the J̇ q̇ term vanishes and q̈ = J⁻¹ V̇; with q̇ ≠ 0 it must not.
    q = Q_B
    accel = np.array([0.2, -0.1, 0.3, 0.5, -0.4, 0.1])
    at_rest = joint_acceleration(robot, q, np.zeros(6), accel)
    assert_allclose(local_jacobian(robot, q) @ at_rest, accel, atol=1e-12)
    moving = joint_acceleration(robot, q, np.full(6, 0.5), accel)
    assert np.linalg.norm(moving - at_rest) > 1e-3
