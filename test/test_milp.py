"""The MILP scheduler (``scheduling.milp``): the DP's optimum and the exhaustive searches'
on the same grid, the first-motion rule, least durations by start, unscheduled tasks,
bounds and gaps, options and the lower convex hull; the choice between it and the DP
(``scheduling.method``).
"""
import math

import numpy as np
import pytest

from energy_planner.scheduling.method import Method, dp_fits, schedule_by
from energy_planner.scheduling.milp import MilpOptions, lower_hull, schedule_milp
from energy_planner.scheduling.scheduler import (RobotTask, SchedulingError,
                                                 SchedulingProblem, ScheduleStatus,
                                                 schedule, schedule_violations)
from energy_planner.scheduling.exhaustive import exhaustive_any_order
from test_scheduler import (SEEDS, _pair, assert_valid, cubic, exhaustive_arranged,
                            random_problem)

EXACT = MilpOptions(relative_gap=0.0)


def _close(a, b):
    return abs(a - b) <= 1e-7 * max(1.0, abs(b))


@pytest.mark.parametrize('least', [False, True], ids=['fixed_least', 'least_by_start'])
@pytest.mark.parametrize('seed', SEEDS)
def test_milp_equals_dp_and_exhaustive_search_on_the_same_grid(seed, least):
    problem = random_problem(seed, least)
    result = schedule_milp(problem, options=EXACT)
    reference = exhaustive_any_order(problem)
    if math.isinf(reference):
        assert result.status is ScheduleStatus.INFEASIBLE
        assert f'task {result.infeasible_task}' in result.message
        assert schedule(problem).status is ScheduleStatus.INFEASIBLE
        return
    assert result.status is ScheduleStatus.SUCCESS, result.message
    assert result.method == 'milp'
    assert _close(result.total_cost, reference)
    assert _close(result.total_cost, schedule(problem).total_cost)
    assert result.lower_bound <= result.total_cost + 1e-9 and result.gap <= 1e-6
    assert_valid(problem, result)
    assert schedule_violations(problem, result) == []


@pytest.mark.parametrize('seed', SEEDS)
def test_milp_unscheduled_option_places_most_tasks_then_least_energy(seed):
    problem = random_problem(seed, least=seed % 2 == 1)
    result = schedule_milp(problem, allow_unscheduled=True, options=EXACT)
    dropped, reference = exhaustive_arranged(problem, allow_skip=True)
    assert len(result.unscheduled) == dropped
    assert result.status is (ScheduleStatus.PARTIAL if dropped else ScheduleStatus.SUCCESS)
    assert _close(result.total_cost, reference)
    assert_valid(problem, result)
    assert all(u.reason for u in result.unscheduled)


def test_first_motion_is_each_robots_first_task_with_its_own_cost():
    base = cubic(2.0, 1.0)
    firsts = [cubic(6.0, 1.0, 3.0), cubic(5.0, 0.8, 7.0)]
    pairs = {(i, j): _pair(start + 0.3 * i, base, width=1.2, d=1.5, longest=5.0,
                           first=firsts[i])
             for j, start in enumerate((0.5, 1.5, 2.5, 3.5)) for i in range(2)}
    problem = SchedulingProblem(2, 4, pairs, completion_time=12.0, n_time_points=49)
    result = schedule_milp(problem, options=EXACT)
    assert_valid(problem, result)           # first_motion and the first cost exactly there
    assert all(result.for_robot(i) for i in range(2))
    assert _close(result.total_cost, schedule(problem).total_cost)


def test_a_cheaper_first_cost_is_not_taken_by_a_later_task():
    # The first motion is cheaper than any later one: a MILP that let a later task be
    # "first" would take it twice.
    cheap, dear = cubic(0.5, 0.2), cubic(2.0, 1.0, 4.0)
    pairs = {(0, j): _pair(2.0 * j, dear, width=0.5, d=0.8, longest=2.0, first=cheap)
             for j in range(3)}
    problem = SchedulingProblem(1, 3, pairs, completion_time=8.0, n_time_points=41)
    result = schedule_milp(problem, options=EXACT)
    assert [t.first_motion for t in result.tasks] == [True, False, False]
    assert _close(result.total_cost, exhaustive_any_order(problem))


def test_infeasible_names_the_first_task_as_the_dp_does():
    pairs = {(i, j): _pair(1.0 + 0.2 * j + 0.1 * i, d=2.5, longest=3.0)
             for i in range(2) for j in range(3)}
    pairs[(0, 3)] = _pair(1.65, d=2.5, longest=3.0)
    problem = SchedulingProblem(2, 4, pairs, completion_time=10.0, n_time_points=51)
    strict = schedule_milp(problem)
    assert strict.status is ScheduleStatus.INFEASIBLE and math.isnan(strict.total_cost)
    assert strict.infeasible_task == schedule(problem).infeasible_task
    assert strict.message.startswith(f'task {strict.infeasible_task} ')
    # A task no robot can do is named without a solve.
    nobody = SchedulingProblem(2, 5, pairs, completion_time=10.0, n_time_points=51)
    result = schedule_milp(nobody)
    assert result.infeasible_task == 4 and 'no robot-task pair' in result.message


def test_a_non_convex_cost_is_bounded_by_its_envelope_and_valued_exactly():
    # C has two dips: the MILP optimizes over the convex envelope, so its bound is
    # below the optimum and the schedule's own cost is at least the optimum.
    def bumpy(t):
        t = np.asarray(t, dtype=float)
        return 1.0 / t + 0.4 * t + 0.3 * np.cos(6.0 * t)
    pairs = {(0, j): RobotTask(cost=bumpy, start_min=3.0 * j, start_max=3.0 * j + 0.5,
                               min_duration=0.5, max_duration=2.5) for j in range(3)}
    problem = SchedulingProblem(1, 3, pairs, completion_time=10.0, n_time_points=101)
    optimum = schedule(problem).total_cost
    result = schedule_milp(problem, options=EXACT)
    assert result.lower_bound <= optimum + 1e-9 <= result.total_cost + 2e-9
    assert result.gap == pytest.approx((result.total_cost - result.lower_bound) /
                                       result.total_cost)
    assert_valid(problem, result)


def test_a_node_limit_is_deterministic():
    problem = random_problem(3)
    a = schedule_milp(problem, options=MilpOptions(node_limit=1))
    b = schedule_milp(problem, options=MilpOptions(node_limit=1))
    assert a.tasks == b.tasks and a.lower_bound == b.lower_bound


@pytest.mark.parametrize('kwargs, field', [
    ({'relative_gap': -0.1}, 'relative_gap'), ({'relative_gap': math.nan}, 'relative_gap'),
    ({'node_limit': 0}, 'node_limit'), ({'node_limit': 2.5}, 'node_limit'),
    ({'time_limit_s': 0.0}, 'time_limit_s'), ({'time_limit_s': math.nan}, 'time_limit_s'),
])
def test_bad_options_raise_naming_the_field(kwargs, field):
    with pytest.raises(SchedulingError) as raised:
        MilpOptions(**kwargs)
    assert raised.value.field == field


def test_bad_penalty_raises_naming_the_field():
    with pytest.raises(SchedulingError) as raised:
        schedule_milp(random_problem(0), allow_unscheduled=True, unscheduled_penalty=-1.0)
    assert raised.value.field == 'unscheduled_penalty'


@pytest.mark.parametrize('seed', range(10))
def test_lower_hull_is_below_every_point_convex_and_touches_its_vertices(seed):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.1, 1.0, 12))
    y = rng.normal(size=12)
    a, b = lower_hull(x, y)
    value = np.max(a[None, :] + b[None, :] * x[:, None], axis=1)
    assert np.all(value <= y + 1e-12)
    assert np.all(np.diff(b) > 0)                       # slopes increase: convex
    touched = np.isclose(value, y, atol=1e-12)
    assert touched[0] and touched[-1] and touched.sum() == len(b) + 1
    convex = x ** 2
    a, b = lower_hull(x, convex)
    assert np.allclose(np.max(a[None, :] + b[None, :] * x[:, None], axis=1), convex)


# --- the choice of method ------------------------------------------------------------------

def test_auto_takes_the_dp_where_its_state_space_fits_and_the_milp_beyond():
    problem = random_problem(2)
    states = problem.n_time_points ** problem.n_robots
    assert dp_fits(problem) and schedule_by(problem).method == 'dp'
    assert not dp_fits(problem, max_dp_states=states - 1)
    beyond = schedule_by(problem, max_dp_states=states - 1, milp_options=EXACT)
    assert beyond.method == 'milp'
    assert _close(beyond.total_cost, schedule_by(problem).total_cost)
    assert schedule_by(problem, Method.MILP).method == 'milp'
    assert schedule_by(problem, Method.DP, max_dp_states=1).method == 'dp'


def test_a_method_name_is_parsed_or_refused_naming_the_field():
    assert Method.parse('milp') is Method.MILP
    with pytest.raises(SchedulingError) as raised:
        Method.parse('simplex', 'scheduling_method')
    assert raised.value.field == 'scheduling_method' and 'auto, dp, milp' in str(raised.value)
    with pytest.raises(SchedulingError) as raised:
        schedule_by(random_problem(0), 'milp')
    assert raised.value.field == 'method'


def test_the_milp_solves_after_another_user_of_highs_set_its_threads_up_otherwise():
    """HiGHS's process-wide scheduler, set up for two threads by another solve in the
    process, would fail the MILP's one-thread solve at once; the schedule is still the
    DP's."""
    import highspy
    highspy.Highs.resetGlobalScheduler(True)     # as in a process that has not solved yet
    other = highspy.Highs()
    other.setOptionValue('output_flag', False)
    other.setOptionValue('threads', 2)
    other.addVars(1, np.array([0.0]), np.array([1.0]))
    other.run()
    assert highspy.Highs.getThreadSchedulerNumThreads() == 2
    base = cubic(2.0, 1.0)
    pairs = {(i, j): _pair(start + 0.3 * i, base, width=1.2, d=1.5, longest=5.0)
             for j, start in enumerate((0.5, 1.5, 2.5)) for i in range(2)}
    problem = SchedulingProblem(2, 3, pairs, completion_time=10.0, n_time_points=41)
    result = schedule_milp(problem, options=EXACT)
    assert_valid(problem, result)
    assert _close(result.total_cost, schedule(problem).total_cost)
