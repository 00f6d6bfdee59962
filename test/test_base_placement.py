"""Base-link placement (thesis 3.5.3): gradients against central differences, the
placement against the referee, and errors for bad options.

Tolerances: the partial derivatives in θ at a fixed decision vector go through IK
(solved to 1e-12) and are compared with central differences of step 1e-5, whose
truncation error is O(h²) ≈ 1e-10 relative and IK round-off ≈ 1e-12 / 1e-5 = 1e-7;
1e-6 of the gradient's norm is above both. The envelope-theorem gradient of the optimal
cost C*(θ) is compared with central differences of re-solved optima (step 1e-3), which
carry the solver's tolerance, so that check is relative 2%.
"""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from energy_planner import cli
from energy_planner.cli.common import EXIT_BAD_INPUT, EXIT_SUCCESS
from energy_planner.errors import InfeasibleError, InvalidRequestError
from energy_planner.robot import Payload
from energy_planner.trajectory import base_placement as bp
from energy_planner.trajectory import evaluate
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import LIMIT_TOLERANCE, TrajectoryOptimizer, plan
from energy_planner.trajectory.problem import (Duration, SolverOptions, TaskSpaceWaypoint,
                                               Waypoint)

A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
W = np.array([0.7, -1.9, 1.9, -1.6, -1.57, 0.4])
PAYLOAD = Payload(8.0, [0.0, 0.0, 0.05], np.diag([0.02] * 3))
SMALL = SolverOptions(interior_control_points=3, quadrature_points=12)
# Central differences: the smoothed max(P, 0) of energy loss curves sharply where a motor
# switches between drawing and regenerating (σ'' = 1/(2ε) there), hence the short step.
STEP = 1e-7
TOLERANCE = 1e-6


def task(robot, *, via=False, duration=2.0):
    """A → (W) → B with the payload, world poses = the tool poses at the start base."""
    poses = [robot.tool_pose(q) for q in ((A, W, B) if via else (A, B))]
    waypoints = [TaskSpaceWaypoint(poses[0])]
    waypoints += [TaskSpaceWaypoint(p, None, None) for p in poses[1:-1]]
    waypoints.append(TaskSpaceWaypoint(poses[-1]))
    return (bp.Motion(tuple(waypoints), Duration.given(duration), PAYLOAD),)


def test_base_pose_coordinates_and_jacobian(ur10):
    rng = np.random.default_rng(3)
    theta = rng.uniform(-0.5, 0.5, 6)
    np.testing.assert_allclose(bp.coordinates(bp.base_pose(theta)), theta, atol=1e-12)
    pose = bp.base_pose(theta)
    numeric = np.zeros((6, 6))
    for i in range(6):
        e = np.zeros(6)
        e[i] = 1e-6
        numeric[:, i] = (pin.log6(pose.inverse() * bp.base_pose(theta + e)).vector -
                         pin.log6(pose.inverse() * bp.base_pose(theta - e)).vector) / 2e-6
    np.testing.assert_allclose(bp.base_jacobian(theta), numeric, atol=1e-8)


@pytest.mark.parametrize('seed', range(4))
def test_partial_gradient_in_theta_matches_central_differences(ur10, seed):
    """∂J/∂θ and ∂c/∂θ at fixed x: waypoints through dq/dθ = −J_q⁻¹ J_θ, gravity
    through the base orientation; every coordinate free, random base poses."""
    rng = np.random.default_rng(seed)
    objective = (Objective.EFFORT, Objective.ENERGY_LOSS)[seed % 2]
    problem = bp.BasePlacementProblem(ur10, task(ur10, via=seed >= 2), objective, SMALL,
                                      bp.PlacementOptions(free=bp.COORDINATES), seed=A)
    branch = bp.IKBranch(problem)
    theta = branch.theta0 + rng.uniform(-0.1, 0.1, 6)
    at = branch.at(theta)[0]
    optimizer = TrajectoryOptimizer(at.problem)
    x = optimizer.layout.initial_guess() + 0.03 * rng.standard_normal(optimizer.layout.size)
    _, d_cost, d_rows = bp.sensitivity(at, x)
    numeric_cost, numeric_rows = np.zeros(6), np.zeros_like(d_rows)
    for i in range(6):
        e = np.zeros(6)
        e[i] = STEP
        plus, minus = (TrajectoryOptimizer(branch.at(theta + sign * e)[0].problem).evaluate(x)
                       for sign in (1.0, -1.0))
        numeric_cost[i] = (plus.cost - minus.cost) / (2 * STEP)
        numeric_rows[:, i] = (plus.inequality - minus.inequality) / (2 * STEP)
    assert np.abs(d_cost[3:5]).max() > 0        # tilting the base changes the cost
    np.testing.assert_allclose(d_cost, numeric_cost,
                               atol=TOLERANCE * np.linalg.norm(numeric_cost))
    np.testing.assert_allclose(d_rows, numeric_rows, atol=TOLERANCE * np.abs(numeric_rows).max())


def test_envelope_gradient_matches_resolved_optima(ur10):
    problem = bp.BasePlacementProblem(ur10, task(ur10), Objective.EFFORT, SMALL,
                                      bp.PlacementOptions(), seed=A)
    branch = bp.IKBranch(problem)
    theta = branch.theta0.copy()
    result = plan(branch.at(theta)[0].problem)
    assert result.success
    _, gradient, residual = bp.envelope_gradient(branch.at(theta)[0], result.decision)
    assert residual < 1e-2
    h = 1e-3
    for i in problem.placement.indices:
        e = np.zeros(6)
        e[i] = h
        costs = []
        for sign in (1.0, -1.0):
            at = branch.at(theta + sign * e)[0]
            solved = plan(at.problem, initial=result.decision)
            assert solved.success
            costs.append(TrajectoryOptimizer(at.problem).evaluate(solved.decision).cost)
        numeric = (costs[0] - costs[1]) / (2 * h)
        assert gradient[i] == pytest.approx(numeric, rel=0.02,
                                            abs=0.02 * np.abs(gradient).max())


def test_placement_is_not_worse_and_holds_every_limit(ur10):
    problem = bp.BasePlacementProblem(
        ur10, task(ur10), Objective.EFFORT, SMALL,
        bp.PlacementOptions(bounds={'x': (-0.05, 0.05), 'y': (-0.05, 0.05)},
                            max_evaluations=8), seed=A)
    result = bp.place_base(problem)
    assert result.success, result.message
    assert result.cost <= result.start_cost
    displacement = result.coordinates - result.start_coordinates
    assert np.all(np.abs(displacement[:2]) <= 0.05 + 1e-12)
    assert np.all(displacement[2:5] == 0.0)
    assert abs(displacement[5]) <= 0.5 + 1e-12
    # The referee, independently: the optimized trajectory on the robot at the new base.
    for plan_result in result.plans:
        trajectory, robot = plan_result.trajectory, plan_result.robot
        assert np.allclose(robot.base_pose.homogeneous, result.pose.homogeneous)
        samples = trajectory.sample(evaluate.uniform_grid(trajectory.duration))
        assert evaluate.limit_ratios(robot, samples).within(LIMIT_TOLERANCE)
        assert evaluate.cost(robot, Objective.EFFORT, samples) == \
            pytest.approx(plan_result.cost, rel=1e-12)
        # The joint waypoints reach the world poses from the new base.
        q_end = samples.q[-1]
        reached = robot.base_pose * robot.tool_pose(q_end)
        goal = problem.motions[0].waypoints[-1].pose
        assert np.allclose(reached.homogeneous, goal.homogeneous, atol=1e-8)


def test_a_placement_whose_plans_refine_moves_on_their_finest_rung(ur10):
    """Each base pose's plan refined to k = 6: the envelope gradient and the next pose's
    start are of the rung the plan ended on (they were of the problem as posed, whose
    layout is smaller: the placement failed at its second pose)."""
    def placed(options):
        return bp.place_base(bp.BasePlacementProblem(
            ur10, task(ur10), Objective.EFFORT, options,
            bp.PlacementOptions(bounds={'x': (-0.05, 0.05), 'y': (-0.05, 0.05)},
                                max_evaluations=8), seed=A))
    coarse = placed(SMALL)
    fine = placed(dataclasses.replace(SMALL, max_interior_control_points=6))
    assert fine.success, fine.message
    assert [p.trajectory.spline.n_interior for p in fine.plans] == [6]
    assert fine.cost < fine.start_cost and fine.cost < coarse.cost
    assert all(p.limits.within(LIMIT_TOLERANCE) for p in fine.plans)


def test_an_unreachable_start_pose_names_the_waypoint(ur10):
    far = pin.SE3(np.eye(3), np.array([3.0, 0.0, 0.5]))
    motions = (bp.Motion((TaskSpaceWaypoint(ur10.tool_pose(A)), TaskSpaceWaypoint(far)),
                         Duration.given(2.0)),)
    with pytest.raises(InfeasibleError, match=r'motions\[0\]\.waypoints\[1\]\.pose'):
        bp.place_base(bp.BasePlacementProblem(ur10, motions, seed=A))


def test_a_base_pose_that_leaves_the_workspace_is_rejected(ur10):
    problem = bp.BasePlacementProblem(ur10, task(ur10), seed=A,
                                      placement=bp.PlacementOptions(bounds={'x': (-2, 2)}))
    branch = bp.IKBranch(problem)
    with pytest.raises(bp.Rejected, match=r'motions\[0\]\.waypoints\[\d\]'):
        branch.at(branch.theta0 + np.array([-2.0, 0, 0, 0, 0, 0]))


@pytest.mark.parametrize('change, field', [
    (dict(placement=dict(free=('x', 'w'))), 'placement.free'),
    (dict(placement=dict(free=())), 'placement.free'),
    (dict(placement=dict(bounds={'x': (0.1, 0.2)})), 'placement.bounds.x'),
    (dict(placement=dict(bounds={'z': (-0.1, 0.1)})), 'placement.bounds.z'),
    (dict(placement=dict(bounds={'y': (-np.inf, 0.1)})), 'placement.bounds.y'),
    (dict(placement=dict(bounds={'y': 'wide'})), 'placement.bounds.y'),
    (dict(placement=dict(max_evaluations=0)), 'placement.max_evaluations'),
    (dict(placement=dict(time_budget_s=-1.0)), 'placement.time_budget_s'),
    (dict(motions=()), 'motions'),
    (dict(motions='joint'), 'motions[0].waypoints[0]'),
    (dict(motions='twist'), 'motions[0].waypoints[1].twist'),
    (dict(objective='effort'), 'objective'),
    (dict(seed=[0.0, 1.0]), 'seed'),
])
def test_bad_options_name_the_field(ur10, change, field):
    motions = task(ur10)
    if change.get('motions') == 'joint':
        motions = (bp.Motion((Waypoint(A), motions[0].waypoints[1]), Duration.given(2.0)),)
    elif change.get('motions') == 'twist':
        moving = TaskSpaceWaypoint(motions[0].waypoints[1].pose, twist=np.ones(6))
        motions = (bp.Motion((motions[0].waypoints[0], moving), Duration.given(2.0)),)
    elif 'motions' in change:
        motions = change['motions']
    with pytest.raises(InvalidRequestError) as error:
        placement = bp.PlacementOptions(**change.get('placement', {}))
        bp.BasePlacementProblem(ur10, motions, change.get('objective', Objective.EFFORT),
                                placement=placement, seed=change.get('seed'))
    assert error.value.field == field


CLI_FAST = ['--control-points', '3', '--quadrature-points', '12', '--max-evaluations', '4']


def test_cli_place_base_prints_the_costs_and_draws_the_placement(tmp_path, capsys):
    picture = tmp_path / 'placement.png'
    code = cli.main(['place-base', 'reference', '--id', 'P1-effort-fixed', '--return',
                     '--bound', 'x=-0.05:0.05', '--plot', str(picture), *CLI_FAST])
    out = capsys.readouterr().out
    assert code == EXIT_SUCCESS, out
    assert 'base placement success' in out and 'displacement' in out and 'motion 1:' in out
    assert picture.stat().st_size > 10_000


@pytest.mark.parametrize('arguments, field', [
    (['--free', 'x,w'], 'placement.free'),
    (['--bound', 'x=0.1'], '--bound'),
    (['--bound', 'z=-0.1:0.1'], 'placement.bounds.z'),
])
def test_cli_place_base_bad_options_exit_2_naming_the_field(capsys, arguments, field):
    code = cli.main(['place-base', 'reference', '--id', 'P1-effort-fixed', *arguments])
    assert code == EXIT_BAD_INPUT
    assert f'error: {field}:' in capsys.readouterr().err
