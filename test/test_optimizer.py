"""What ``optimizer.plan`` returns, checked from the outside.

Every successful plan is re-checked here independently of the optimizer and of
``evaluate``: velocities and accelerations by finite differences of the sampled positions,
torques by Pinocchio's RNEA at those samples, the waypoints by sampling at their times.
The tolerances are the product's (limit ratios ≤ 1 + 1e-3) plus the finite differences'
own error (central differences at 1 ms: O(1e-6) of the values here).
"""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from energy_planner.errors import InvalidRequestError
from energy_planner.problem_file import load_problem_file
from energy_planner.resources import config_file
from energy_planner.robot import Payload
from energy_planner.trajectory import optimizer, sqp
from energy_planner.trajectory.energy import DEFAULT_SMOOTHING_W
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import TrajectoryOptimizer, plan
from energy_planner.trajectory.problem import (Duration, SolverOptions, TrajectoryProblem,
                                               Waypoint)
from energy_planner.trajectory.result import Status

A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
W = np.array([0.7, -1.9, 1.9, -1.6, -1.57, 0.4])
OPTIONS = SolverOptions(check_collisions=False)
PAYLOAD = Payload(8.0, [0.0, 0.0, 0.05], np.diag([0.02] * 3))
STEP_S = 1e-3
TOLERANCE = 1e-3 + 1e-5


def problem(robot, objective, duration, via=False):
    waypoints = [Waypoint(A, velocity=0.0, acceleration=0.0)]
    if via:
        robot = robot.with_payload(PAYLOAD)
        waypoints.append(Waypoint(W, velocity=None, acceleration=None))
    waypoints.append(Waypoint(B, velocity=0.0, acceleration=0.0))
    return TrajectoryProblem(robot, tuple(waypoints), objective, duration, OPTIONS)


CASES = {
    'effort, 2 s': (Objective.EFFORT, Duration.given(2.0), False),
    'energy loss, 2 s': (Objective.ENERGY_LOSS, Duration.given(2.0), False),
    'energy loss, free time': (Objective.ENERGY_LOSS, Duration.free(), False),
    'effort through a free-velocity via point with payload, 4 s':
        (Objective.EFFORT, Duration.given(4.0), True),
}


@pytest.fixture(scope='module', params=list(CASES), ids=list(CASES))
def planned(request, ur10):
    p = problem(ur10, *CASES[request.param])
    return p, plan(p)


def test_a_plan_succeeds_and_holds_every_limit_by_finite_differences_and_rnea(planned):
    p, result = planned
    assert result.status is Status.SUCCESS, result.message
    robot, limits = p.robot, p.robot.limits
    t = np.arange(0.0, result.trajectory.duration, STEP_S)
    q = result.trajectory.sample(t).q
    qd = np.gradient(q, STEP_S, axis=0)
    qdd = np.gradient(qd, STEP_S, axis=0)
    assert np.all(q >= limits.position_min - 1e-9) and np.all(q <= limits.position_max + 1e-9)
    assert np.all(np.abs(qd) <= limits.velocity * (1 + TOLERANCE))
    # np.gradient's one-sided ends and the sector joints (jerk jumps) keep O(h) errors in
    # the second difference: the interior samples away from them carry the check.
    inner = qdd[2:-2]
    assert np.all(np.abs(inner) <= limits.acceleration * (1 + TOLERANCE) + 0.05)
    data = robot.model.createData()
    tau = np.array([pin.rnea(robot.model, data, *state) for state in zip(q, qd, qdd)])
    assert np.all(np.abs(tau[2:-2]) <= limits.torque * (1 + TOLERANCE) + 0.5)


def test_a_plan_passes_its_waypoints(planned):
    p, result = planned
    trajectory = result.trajectory
    at = trajectory.sample(trajectory.waypoint_times)
    for k, waypoint in enumerate(p.waypoints):
        np.testing.assert_allclose(at.q[k], waypoint.position, atol=1e-6)
        if waypoint.velocity is not None:
            np.testing.assert_allclose(at.qd[k], waypoint.velocity, atol=1e-6)
        if waypoint.acceleration is not None:
            np.testing.assert_allclose(at.qdd[k], waypoint.acceleration, atol=1e-6)


def test_a_plan_is_no_dearer_than_its_initial_guess(planned):
    p, result = planned
    x0 = p.layout.initial_guess()
    rows = TrajectoryOptimizer(p)
    # Every case here starts feasible, so the solve may only improve on its start.
    assert rows.max_violation(x0) <= optimizer.FEASIBILITY_TOLERANCE
    assert rows.evaluate(result.decision).cost <= rows.evaluate(x0).cost


@pytest.mark.parametrize('duration, via', [(2.0, False), (4.0, True)],
                         ids=['effort, 2 s', 'effort through a via point, 4 s'])
def test_the_lean_working_set_reaches_the_optimum_with_every_row(ur10, monkeypatch, duration,
                                                                 via):
    """For SLSQP and effort the opposite sides' hull rows start outside the working set
    and join when a run escapes past them; the solve must end where it ends with every
    row. (A budget that no machine reaches: SLSQP stops by its tolerances here, not at a
    time that depends on how busy the machine is.)"""
    p = dataclasses.replace(problem(ur10, Objective.EFFORT, Duration.given(duration), via),
                            options=dataclasses.replace(OPTIONS, solver='slsqp',
                                                        time_budget_s=600.0))
    escapes = []
    solve_working_set = TrajectoryOptimizer._solve_working_set

    def spy(self, *args):
        x, reason, escaped = solve_working_set(self, *args)
        escapes.append(escaped is not None)
        return x, reason, escaped

    monkeypatch.setattr(TrajectoryOptimizer, '_solve_working_set', spy)
    lean = plan(p)
    assert any(escapes), 'no run escaped: the test does not exercise the mechanism'
    monkeypatch.setattr(optimizer, 'WORKING_MARGIN_HULL', {})
    escapes.clear()
    full = plan(p)
    assert not any(escapes)
    assert lean.status is Status.SUCCESS and full.status is Status.SUCCESS
    assert 'time budget' not in lean.termination + full.termination
    assert lean.cost == pytest.approx(full.cost, rel=1e-4)


def test_the_smoothing_is_the_objective_s_unless_the_options_give_one(ur10):
    per_joint = problem(ur10, Objective.ENERGY_LOSS, Duration.given(2.0))
    bus = problem(ur10, Objective.ENERGY_LOSS_SHARED_BUS, Duration.given(2.0))
    assert per_joint.smoothing_w == DEFAULT_SMOOTHING_W[Objective.ENERGY_LOSS]
    assert bus.smoothing_w == DEFAULT_SMOOTHING_W[Objective.ENERGY_LOSS_SHARED_BUS]
    assert TrajectoryOptimizer(bus).smoothing_w == bus.smoothing_w > per_joint.smoothing_w
    given = dataclasses.replace(bus, options=dataclasses.replace(bus.options, smoothing_w=0.3))
    assert given.smoothing_w == TrajectoryOptimizer(given).smoothing_w == 0.3
    with pytest.raises(InvalidRequestError, match='smoothing_w'):
        SolverOptions(smoothing_w=0.0)


def test_a_minimum_time_plan_ends_by_slsqp_from_the_sqp_s_point_at_slsqp_s_minimum(
        ur10, monkeypatch):
    """The duration is linear: the SQP's curvature model, all of it learned from the rows,
    creeps near the end (through a via point with payload it stops above SLSQP's minimum
    time), so that SLSQP ends the solve from the SQP's point."""
    fastest = problem(ur10, Objective.TIME, Duration.free(), via=True)
    runs = []
    minimize = sqp.minimize

    def counted(*args, **kwargs):
        runs.append(None)
        return minimize(*args, **kwargs)

    monkeypatch.setattr(sqp, 'minimize', counted)
    ours = plan(fastest)
    theirs = plan(dataclasses.replace(fastest, options=dataclasses.replace(
        fastest.options, solver='slsqp')))
    assert ours.success and theirs.success, (ours.message, theirs.message)
    assert runs, 'the SQP did not run'
    assert ours.termination.startswith('converged (relative change of the objective')
    assert ours.cost <= theirs.cost * (1 + 1e-6)


def test_torque_limits_no_trajectory_can_hold_are_never_a_success(ur10):
    weak = dataclasses.replace(ur10, limits=dataclasses.replace(
        ur10.limits, torque=ur10.limits.torque * 0.05))
    result = plan(problem(weak, Objective.EFFORT, Duration.given(2.0)))
    # Gravity alone needs more torque than that: no point is feasible, so none comes back.
    assert result.status in (Status.INFEASIBLE, Status.NOT_CONVERGED)
    assert result.trajectory is None and not result.success


def test_a_control_point_may_lie_beyond_a_limit_that_the_curve_keeps():
    """The reference P2's optimum rides a joint's position limit: a control point lies
    beyond the limit while the curve, held by the position hull rows, stays within it.
    Box bounds at the limit on the control points ended at a 2.4 % dearer plan."""
    reference = load_problem_file(config_file('problems', 'reference'))
    problem = reference.problems['P2-effort-free'].problem(SolverOptions())
    result = plan(problem)
    assert result.status is Status.SUCCESS
    limits = problem.robot.limits
    control_points = np.vstack(result.trajectory.reduced)
    assert np.any(control_points > limits.position_max + 1e-3)
    assert result.limits.position <= 1.0 + 1e-9


def test_a_none_among_the_starts_is_the_default_guess_solved_cold(ur10):
    """At a given duration the default start is the initial guess with the energy-loss
    continuation stage (ε = 1 W first): ``initial=[None]`` is that solve to the bit, and
    the same vector given as a warm start is solved without the stage."""
    p = problem(ur10, Objective.ENERGY_LOSS, Duration.given(2.0))
    default = plan(p)
    cold = plan(p, initial=[None])
    warm = plan(p, initial=[p.layout.initial_guess()])
    assert default.success and cold.success and warm.success
    assert cold.cost == default.cost and cold.iterations == default.iterations
    np.testing.assert_array_equal(cold.decision, default.decision)
    assert warm.iterations != cold.iterations
