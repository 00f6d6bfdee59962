"""Refinement of a plan's splines until its cost settles (``trajectory.resolution``)."""
import numpy as np
import pytest

from energy_planner.errors import InvalidRequestError
from energy_planner.problem_file import load_problem_file
from energy_planner.resources import config_file
from energy_planner.trajectory import resolution
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import TrajectoryOptimizer, plan
from energy_planner.trajectory.problem import Duration, SolverOptions, TrajectoryProblem, Waypoint
from energy_planner.trajectory.result import Status
from energy_planner.trajectory.sensitivity import duration_slope

A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])


def effort_problem(robot, **options):
    return TrajectoryProblem(robot, (Waypoint(A), Waypoint(B)), Objective.EFFORT,
                             Duration.given(2.0), SolverOptions(time_budget_s=60.0, **options))


def test_the_ladder_takes_the_fewest_rungs_that_at_most_double_evenly_in_log_k():
    assert resolution.ladder(5, 16) == [5, 9, 16]
    assert resolution.ladder(4, 9) == [4, 6, 9]
    assert resolution.ladder(5, 10) == [5, 10]
    assert resolution.ladder(2, 16) == [2, 4, 8, 16]
    assert resolution.ladder(5, 5) == resolution.ladder(5, 0) == [5]
    for k, top in [(3, 4), (5, 11), (5, 64), (7, 50)]:
        rungs = resolution.ladder(k, top)
        assert rungs[0] == k and rungs[-1] == top and rungs == sorted(set(rungs))
        assert all(b <= resolution.MAX_RUNG_GROWTH * a for a, b in zip(rungs, rungs[1:]))


def test_a_rung_keeps_two_quadrature_points_per_knot_span_and_the_budget_left(ur10):
    rung = resolution.at_rung(effort_problem(ur10), 16, 3.5)
    assert rung.options.interior_control_points == 16
    assert rung.options.quadrature_points == 36 and rung.options.time_budget_s == 3.5
    assert resolution.at_rung(effort_problem(ur10), 8, 1.0).options.quadrature_points == 30


def test_a_refined_plan_is_cheaper_and_holds_every_limit(ur10):
    """An effort plan rides its acceleration limits: every rung lowers its cost."""
    coarse = plan(effort_problem(ur10))
    fine = plan(effort_problem(ur10, max_interior_control_points=12))
    assert coarse.success and fine.success, (coarse.message, fine.message)
    assert fine.trajectory.spline.n_interior == 12
    assert fine.cost < coarse.cost * (1 - 0.05)
    assert fine.limits.within(1e-3)
    assert fine.iterations > coarse.iterations


def test_refinement_stops_at_the_first_rung_that_improves_less_than_the_tolerance(ur10):
    result = plan(effort_problem(ur10, max_interior_control_points=12,
                                 refinement_tolerance=0.5))
    assert result.success and result.trajectory.spline.n_interior == 8


@pytest.mark.parametrize('options, field', [
    (dict(interior_control_points=8, max_interior_control_points=6),
     'options.max_interior_control_points'),
    (dict(max_interior_control_points=65), 'options.max_interior_control_points'),
    (dict(refinement_tolerance=0.0), 'options.refinement_tolerance'),
    (dict(refinement_tolerance=float('nan')), 'options.refinement_tolerance'),
])
def test_bad_refinement_options_are_refused_naming_the_field(options, field):
    with pytest.raises(InvalidRequestError) as error:
        SolverOptions(**options)
    assert error.value.field == field


def test_a_rung_that_still_improves_by_half_a_percent_goes_on_to_the_next():
    """P3 of the reference problems (energy loss, 2 s) costs 27.62, 27.48 and 26.88 at
    k = 8, 12 and 16: by default the refinement does not stop at 12."""
    spec = load_problem_file(config_file('problems', 'reference')).problems['P3-loss-fixed']
    result = plan(spec.problem(SolverOptions(max_interior_control_points=16,
                                             time_budget_s=60.0)))
    assert result.success and result.trajectory.spline.n_interior == 16
    assert result.limits.within(1e-3)


def test_a_rung_starts_within_its_hull_rows_moved_by_little(ur10):
    """The least-squares fit of a plan that rides its acceleration limits onto the next
    rung's knots breaks that rung's hull rows; ``within_hull`` moves it onto them by a
    small step, and leaves a start that holds them as it is."""
    coarse = plan(effort_problem(ur10))
    rung = resolution.at_rung(effort_problem(ur10), 12, 60.0)
    x = rung.layout.warm_start(coarse.trajectory.reduced, coarse.trajectory.durations)
    optimizer = TrajectoryOptimizer(rung)

    def worst_hull_row(x):
        return max(float(optimizer._hull[s].values(*rung.layout.sector_curve(x, s)).max())
                   for s in range(rung.n_sectors))

    assert worst_hull_row(x) > 0.05, 'the fit should overshoot the acceleration hull'
    moved = optimizer.within_hull(x)
    assert worst_hull_row(moved) <= 1e-7
    assert 0.0 < np.abs(moved - x).max() < 0.1
    assert optimizer.within_hull(moved) is moved


def test_the_solved_problem_of_a_refined_plan_is_its_rung_and_gives_its_duration_slope(ur10):
    """A refined plan's decision vector is in its last rung's layout: the envelope slope
    dC*/dT there matches the differences of that rung's plans at T ± h, and the
    problem as posed refuses it instead of giving a slope of the wrong layout."""
    problem = effort_problem(ur10, max_interior_control_points=8)
    result = plan(problem)
    assert result.success and result.trajectory.spline.n_interior == 8, result.message
    solved = resolution.solved_problem(problem, result)
    assert solved.options.interior_control_points == 8
    assert solved.layout.size == len(result.decision)
    slope = duration_slope(solved, result.decision)
    h = 0.01
    costs = []
    for t in (2.0 + h, 2.0 - h):
        rung = solved.with_duration(Duration.given(t))
        costs.append(plan(rung, initial=[rung.layout.warm_start(
            result.trajectory.reduced, result.trajectory.durations)]).cost)
    assert slope.slope == pytest.approx((costs[0] - costs[1]) / (2 * h), rel=0.05)
    with pytest.raises(ValueError, match='layout'):
        duration_slope(problem, result.decision)
    coarse = plan(effort_problem(ur10))
    assert resolution.solved_problem(effort_problem(ur10), coarse).layout.size == \
        len(coarse.decision)


def test_a_duration_that_only_a_finer_rung_keeps_is_planned_on_that_rung(ur10):
    """A → B between the minimum times of k = 4 and of k = 2: the first rung finds no
    trajectory, and the refined plan is the next rung's, within every limit."""
    def problem(objective, duration, top):
        return TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), objective, duration,
                                 SolverOptions(interior_control_points=2, quadrature_points=12,
                                               max_interior_control_points=top))
    fastest = [plan(problem(Objective.TIME, Duration.free(), top)).trajectory.duration
               for top in (0, 4)]
    assert fastest[1] < fastest[0]
    between = Duration.given(0.5 * (fastest[0] + fastest[1]))
    coarse = plan(problem(Objective.EFFORT, between, 0))
    assert coarse.status is Status.INFEASIBLE
    fine = plan(problem(Objective.EFFORT, between, 4))
    assert fine.success, fine.message
    assert fine.trajectory.spline.n_interior == 4 and fine.limits.within(1e-3)
    assert fine.iterations > coarse.iterations
