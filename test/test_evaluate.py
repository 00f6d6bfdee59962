"""The referee: costs and limit ratios against hand formulas and closed-form integrals."""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from energy_planner.resources import robot_config
from energy_planner.robot import load_robot, robot_from_parameters
from energy_planner.trajectory.evaluate import (
    LimitRatios, SampledTrajectory, cost, idle_energy, joint_torques, limit_ratios,
    motor_currents, motor_voltages, uniform_grid)
from energy_planner.trajectory.objective import Objective

POSE_A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])

# One revolute joint about z carrying a point mass at distance D: gravity (along -z) is
# parallel to the axis, so the joint torque is exactly τ = m D² q̈.
MASS, DISTANCE = 2.0, 0.5
HINGE_INERTIA = MASS * DISTANCE ** 2
HINGE_URDF = f"""<?xml version="1.0"?>
<robot name="hinge">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <origin xyz="{DISTANCE} 0 0" rpy="0 0 0"/>
      <mass value="{MASS}"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="3" effort="100" velocity="5"/>
  </joint>
</robot>
"""
HINGE_MOTOR = dict(gear_ratio=[50.0], torque_constant=[0.2], back_emf_constant=[0.2],
                   resistance=[1.5], inductance=[0.01], rotor_inertia=[1e-4])


@pytest.fixture(scope='module')
def ur10():
    return load_robot(robot_config('ur10'))


@pytest.fixture
def hinge(tmp_path):
    urdf = tmp_path / 'hinge.urdf'
    urdf.write_text(HINGE_URDF)
    limits = dict(position_min=[-1.0], position_max=[3.0], velocity=[5.0],
                  acceleration=[20.0], jerk=[100.0], torque=[10.0])
    return robot_from_parameters(urdf, limits, HINGE_MOTOR, robot_id='hinge', tool_frame='arm')


def with_inductance(robot, inductance):
    motors = dataclasses.replace(robot.motors, inductance=np.asarray(inductance, dtype=float))
    return dataclasses.replace(robot, motors=motors)


def holding_still(q, duration, n=2001):
    t = uniform_grid(duration, n)
    zeros = np.zeros((t.size, q.size))
    return SampledTrajectory(t=t, q=np.tile(q, (t.size, 1)), qd=zeros, qdd=zeros)


def random_motion(dof, seed, duration=2.0, n=2001):
    """q(t) = q0 + Σ_k a_k sin(ω_k t + φ_k) per joint, with exact derivatives."""
    rng = np.random.default_rng(seed)
    t = uniform_grid(duration, n)[:, None, None]
    amplitude = rng.uniform(0.1, 0.6, (1, dof, 3))
    omega = rng.uniform(1.0, 6.0, (1, dof, 3))
    phase = rng.uniform(0.0, 2 * np.pi, (1, dof, 3))
    angle = omega * t + phase
    q = POSE_A[:dof] + np.sum(amplitude * np.sin(angle), axis=2)
    qd = np.sum(amplitude * omega * np.cos(angle), axis=2)
    qdd = -np.sum(amplitude * omega ** 2 * np.sin(angle), axis=2)
    return SampledTrajectory(t=t[:, 0, 0], q=q, qd=qd, qdd=qdd)


def test_uniform_grid_spans_the_duration():
    t = uniform_grid(2.5)
    assert t.shape == (2001,)
    assert t[0] == 0.0 and t[-1] == 2.5
    assert_allclose(np.diff(t), 2.5 / 2000, rtol=1e-12)


@pytest.mark.parametrize('q', [POSE_A, np.array([0.3, -0.7, 1.2, 0.4, 2.0, -1.0])])
def test_effort_of_holding_still_is_gravity_torque_squared_times_duration(ur10, q):
    duration = 3.0
    tau_g = ur10.gravity_torque(q)
    assert np.linalg.norm(tau_g) > 10.0
    expected = tau_g @ tau_g * duration
    assert_allclose(cost(ur10, Objective.EFFORT, holding_still(q, duration)), expected,
                    rtol=1e-12)
    assert_allclose(idle_energy(ur10, q, duration, Objective.EFFORT), expected, rtol=1e-12)


@pytest.mark.parametrize('objective', [Objective.ENERGY_LOSS, Objective.ENERGY_LOSS_SHARED_BUS])
def test_energy_loss_of_holding_still_is_resistive_heating(ur10, objective):
    duration = 1.5
    tau_g = ur10.gravity_torque(POSE_A)
    m = ur10.motors
    expected = np.sum(m.resistance * (tau_g / (m.gear_ratio * m.torque_constant)) ** 2) \
        * duration
    assert expected > 0.0
    assert_allclose(cost(ur10, objective, holding_still(POSE_A, duration)), expected,
                    rtol=1e-12)
    assert_allclose(idle_energy(ur10, POSE_A, duration, objective), expected, rtol=1e-12)


def test_joint_torques_match_mass_matrix_and_nonlinear_effects(ur10):
    traj = random_motion(ur10.dof, seed=3, n=11)
    data = ur10.model.createData()
    expected = [pin.crba(ur10.model, data, q) @ qdd
                + pin.nonLinearEffects(ur10.model, data, q, qd)
                for q, qd, qdd in zip(traj.q, traj.qd, traj.qdd)]
    assert_allclose(joint_torques(ur10, traj.q, traj.qd, traj.qdd), expected, atol=1e-9)


def test_effort_of_a_single_joint_quintic_matches_the_closed_form_integral(hinge):
    # Rest-to-rest quintic q = h (10 s³ - 15 s⁴ + 6 s⁵), s = t / T:
    # q̈ = h / T² (60 s - 180 s² + 120 s³) and ∫₀ᵀ q̈² dt = 120 h² / (7 T³).
    height, duration = 1.3, 0.8
    t = uniform_grid(duration, 20001)
    s = t / duration
    q = height * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
    qd = height / duration * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4)
    qdd = height / duration ** 2 * (60 * s - 180 * s ** 2 + 120 * s ** 3)
    traj = SampledTrajectory(t=t, q=q[:, None], qd=qd[:, None], qdd=qdd[:, None])

    assert_allclose(joint_torques(hinge, traj.q, traj.qd, traj.qdd)[:, 0],
                    HINGE_INERTIA * qdd, atol=1e-12)
    expected = HINGE_INERTIA ** 2 * 120 * height ** 2 / (7 * duration ** 3)
    assert_allclose(cost(hinge, Objective.EFFORT, traj), expected, rtol=1e-6)


def test_motor_current_and_voltage_follow_the_motor_model(hinge):
    gear, km, kg, r, inductance, rotor = (HINGE_MOTOR[key][0] for key in (
        'gear_ratio', 'torque_constant', 'back_emf_constant', 'resistance', 'inductance',
        'rotor_inertia'))
    t = np.array([0.0, 0.1])
    qd = np.array([[0.5], [1.5]])
    qdd = np.array([[2.0], [-1.0]])
    tau = HINGE_INERTIA * qdd
    expected_i = (tau / gear + rotor * gear * qdd) / km
    current = motor_currents(hinge, qdd, tau)
    assert_allclose(current, expected_i, rtol=1e-12)
    # With two samples np.gradient is the one difference quotient at both ends.
    di_dt = (expected_i[1] - expected_i[0]) / 0.1
    expected_v = r * expected_i + inductance * di_dt + kg * gear * qd
    assert_allclose(motor_voltages(hinge, t, qd, current), expected_v, rtol=1e-12)


def test_inductance_adds_half_l_times_the_change_of_current_squared(hinge):
    # q̈ = a + b t > 0 and q̇ > 0: the current i = c q̈ rises linearly and the power i v
    # stays positive, so the inductance adds ∫ l i di/dt dt = l (i(T)² - i(0)²) / 2.
    # Both np.gradient of a linear current and the trapezoid rule of i di/dt are exact.
    a, b, v0, duration = 1.0, 4.0, 0.5, 1.2
    t = uniform_grid(duration, 501)
    qdd = a + b * t
    qd = v0 + a * t + b * t ** 2 / 2
    q = v0 * t + a * t ** 2 / 2 + b * t ** 3 / 6 - 0.5
    traj = SampledTrajectory(t=t, q=q[:, None], qd=qd[:, None], qdd=qdd[:, None])
    resistive = with_inductance(hinge, [0.0])
    current = motor_currents(hinge, traj.qdd, joint_torques(hinge, traj.q, traj.qd, traj.qdd))
    assert np.all(current > 0)
    assert np.all(current * motor_voltages(resistive, t, traj.qd, current) > 0)

    expected = 0.5 * HINGE_MOTOR['inductance'][0] * (current[-1, 0] ** 2 - current[0, 0] ** 2)
    for objective in (Objective.ENERGY_LOSS, Objective.ENERGY_LOSS_SHARED_BUS):
        difference = cost(hinge, objective, traj) - cost(resistive, objective, traj)
        assert_allclose(difference, expected, rtol=1e-9)
    assert cost(hinge, Objective.EFFORT, traj) == cost(resistive, Objective.EFFORT, traj)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_inductance_changes_the_loss_by_at_most_the_inductive_power(ur10, seed):
    # |max(p + Δ, 0) - max(p, 0)| ≤ |Δ| with Δ = l i di/dt, joint by joint.
    traj = random_motion(ur10.dof, seed)
    tau = joint_torques(ur10, traj.q, traj.qd, traj.qdd)
    current = motor_currents(ur10, traj.qdd, tau)
    inductive = np.abs(ur10.motors.inductance * current * np.gradient(current, traj.t, axis=0))
    bound = np.trapezoid(inductive.sum(axis=1), traj.t)
    difference = cost(ur10, Objective.ENERGY_LOSS, traj, tau) \
        - cost(with_inductance(ur10, np.zeros(6)), Objective.ENERGY_LOSS, traj, tau)
    assert 1e-3 * bound < abs(difference) <= bound


@pytest.mark.parametrize('seed', [0, 1, 2, 3, 4])
def test_shared_bus_loss_is_at_most_the_per_joint_loss(ur10, seed):
    traj = random_motion(ur10.dof, seed)
    tau = joint_torques(ur10, traj.q, traj.qd, traj.qdd)
    per_joint = cost(ur10, Objective.ENERGY_LOSS, traj, tau)
    shared = cost(ur10, Objective.ENERGY_LOSS_SHARED_BUS, traj, tau)
    current = motor_currents(ur10, traj.qdd, tau)
    net = np.trapezoid(np.sum(current * motor_voltages(ur10, traj.t, traj.qd, current), axis=1),
                       traj.t)
    # Braking joints feed the others on a shared bus, so this motion costs strictly less.
    assert max(net, 0.0) <= shared < per_joint


def test_limit_ratios_of_a_constructed_trajectory(ur10):
    zeros = np.zeros((3, 6))
    q, qd, qdd, tau = zeros.copy(), zeros.copy(), zeros.copy(), zeros.copy()
    q[1, 5] = -2.5
    qd[0, 0], qd[2, 2] = 1.08, -2.52
    qdd[2, 4] = 13.2
    tau[0, 1], tau[1, 3] = 297.0, -27.0
    traj = SampledTrajectory(t=[0.0, 0.1, 0.3], q=q, qd=qd, qdd=qdd)
    ratios = limit_ratios(ur10, traj, tau)
    assert_allclose([ratios.torque, ratios.velocity, ratios.acceleration, ratios.position],
                    [297 / 330, 2.52 / 3.15, 13.2 / 12, 2.5 / 3.14159], rtol=1e-12)
    assert_allclose(ratios.worst(), 1.1, rtol=1e-12)
    assert not ratios.within()
    assert ratios.within(tolerance=0.11)


def test_position_ratio_is_relative_to_the_middle_of_the_range(hinge):
    # Limits [-1, 3]: middle 1, half range 2.
    q = np.array([[-0.5], [2.8], [1.0]])
    traj = SampledTrajectory(t=[0.0, 1.0, 2.0], q=q, qd=np.zeros((3, 1)), qdd=np.zeros((3, 1)))
    assert_allclose(limit_ratios(hinge, traj).position, 0.9, rtol=1e-12)


def test_limit_ratios_compute_torques_when_not_given(ur10):
    ratios = limit_ratios(ur10, holding_still(POSE_A, 1.0, n=5))
    assert_allclose(ratios.torque, np.max(np.abs(ur10.gravity_torque(POSE_A))
                                          / ur10.limits.torque), rtol=1e-12)
    assert ratios.velocity == ratios.acceleration == 0.0


def test_within_allows_the_tolerance():
    assert LimitRatios(torque=1.0009, velocity=0.2, acceleration=0.0, position=0.0).within()
    assert not LimitRatios(torque=0.5, velocity=0.2, acceleration=0.0,
                           position=1.002).within()


@pytest.mark.parametrize('kwargs', [
    dict(t=np.zeros((3, 1)), q=np.zeros((3, 6)), qd=np.zeros((3, 6)), qdd=np.zeros((3, 6))),
    dict(t=[0.0, 1.0, 2.0], q=np.zeros((2, 6)), qd=np.zeros((3, 6)), qdd=np.zeros((3, 6))),
    dict(t=[0.0, 1.0, 2.0], q=np.zeros((3, 6)), qd=np.zeros((3, 5)), qdd=np.zeros((3, 6))),
    dict(t=[0.0, 1.0, 2.0], q=np.zeros(3), qd=np.zeros(3), qdd=np.zeros(3)),
    dict(t=[0.0, 2.0, 1.0], q=np.zeros((3, 6)), qd=np.zeros((3, 6)), qdd=np.zeros((3, 6))),
    dict(t=[0.0], q=np.zeros((1, 6)), qd=np.zeros((1, 6)), qdd=np.zeros((1, 6))),
    dict(t=[0.0, 1.0, np.nan], q=np.zeros((3, 6)), qd=np.zeros((3, 6)), qdd=np.zeros((3, 6))),
])
def test_bad_sampled_trajectory_raises(kwargs):
    with pytest.raises(ValueError):
        SampledTrajectory(**kwargs)


def test_bad_shapes_for_the_robot_raise(ur10):
    five_joints = holding_still(POSE_A[:5], 1.0, n=4)
    with pytest.raises(ValueError):
        cost(ur10, Objective.EFFORT, five_joints)
    with pytest.raises(ValueError):
        limit_ratios(ur10, five_joints)
    traj = holding_still(POSE_A, 1.0, n=4)
    with pytest.raises(ValueError):
        cost(ur10, Objective.ENERGY_LOSS, traj, tau=np.zeros((3, 6)))
    with pytest.raises(ValueError):
        motor_currents(ur10, np.zeros((4, 6)), np.zeros((4, 5)))
    with pytest.raises(ValueError):
        motor_voltages(ur10, np.arange(3.0), np.zeros((4, 6)), np.zeros((4, 6)))
    with pytest.raises(ValueError):
        idle_energy(ur10, POSE_A[:5], 1.0, Objective.EFFORT)
    with pytest.raises(ValueError):
        idle_energy(ur10, POSE_A, -1.0, Objective.EFFORT)
    with pytest.raises(ValueError):
        uniform_grid(0.0)
