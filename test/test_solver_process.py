"""SolverPool: plans in child processes answer like optimizer.plan, and within a bound of
their budget or their cancel even when one solver iteration takes longer."""
import dataclasses
import os
import signal
import threading
import time

import numpy as np
import pytest

from energy_planner.errors import InvalidRequestError
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import check, plan
from energy_planner.trajectory.problem import Duration, SolverOptions, TrajectoryProblem, Waypoint
from energy_planner.trajectory.result import Status
from energy_planner.trajectory.solver_process import (CANCEL_GRACE_S, SolverPool,
                                                      SolverProcessDied, _SharedBudget,
                                                      hard_stop_s)

A = np.array([0.0, -1.2, 1.0, -1.4, -1.57, 0.0])
B = np.array([1.2, -0.9, 0.6, -1.2, -1.57, 0.8])
# Passing the result back, and a loaded machine.
SLACK_S = 1.5


def rest(q):
    return Waypoint(position=q, velocity=np.zeros(6), acceleration=np.zeros(6))


def small(ur10, budget_s=10.0):
    return TrajectoryProblem(ur10, (rest(A), rest(B)), Objective.EFFORT, Duration.given(2.0),
                             SolverOptions(interior_control_points=3, quadrature_points=10,
                                           time_budget_s=budget_s))


def slow(ur10, budget_s):
    """One SLSQP iteration of this problem takes seconds (385 variables)."""
    return TrajectoryProblem(ur10, (rest(A), rest(B)), Objective.ENERGY_LOSS, Duration.free(),
                             SolverOptions(interior_control_points=64, quadrature_points=200,
                                           time_budget_s=budget_s, solver='slsqp'))


@pytest.fixture(scope='module')
def pool():
    with SolverPool(1) as pool:
        yield pool


def test_a_plan_in_the_pool_is_the_plan_in_process(pool, ur10):
    problem = small(ur10)
    here, there = plan(problem), pool.plan(problem)
    assert there.status is Status.SUCCESS
    assert there.cost == pytest.approx(here.cost, rel=1e-12)
    assert np.array_equal(there.decision, here.decision)
    assert there.iterations == here.iterations


def test_feedback_comes_from_the_child(pool, ur10):
    seen = []
    result = pool.plan(small(ur10), feedback=seen.append)
    assert seen and seen[0].iteration == 1
    assert result.success and result.iterations >= seen[-1].iteration


def test_a_plan_whose_iteration_outlasts_its_budget_is_stopped_in_time(pool, ur10):
    budget = 0.3
    started = time.monotonic()
    result = pool.plan(slow(ur10, budget))
    elapsed = time.monotonic() - started
    assert elapsed <= hard_stop_s(budget) + SLACK_S
    # In process the same plan answers only after its first few-second iteration.
    assert result.status in (Status.TIMEOUT, Status.SUCCESS)
    if result.status is Status.TIMEOUT:
        assert 'time budget' in result.message and result.trajectory is None
    assert pool.plan(small(ur10)).success        # a fresh child took over


def test_a_stopped_plan_ends_at_its_best_reported_point_checked(pool, ur10):
    """Its first evaluation (the initial guess, feasible at 6 s) comes after about 0.1 s,
    the next one after the first iteration, about 2.5 s later (measured in process),
    beyond the hard stop at 1 s. (With a budget that ends before the first evaluation
    does, NLopt stops after it and the child answers in time.) SLSQP: the SQP looks at
    the clock between its iterations, and ends at its budget by itself."""
    budget = 0.5
    problem = TrajectoryProblem(ur10, (rest(A), rest(B)), Objective.EFFORT,
                                Duration.given(6.0),
                                SolverOptions(interior_control_points=64,
                                              quadrature_points=200, time_budget_s=budget,
                                              solver='slsqp'))
    started = time.monotonic()
    result = pool.plan(problem)
    assert time.monotonic() - started <= hard_stop_s(budget) + SLACK_S
    assert result.status is Status.SUCCESS, result.message
    assert 'ended' in result.termination and result.trajectory is not None
    assert result.limits.within(1e-3) and result.iterations >= 1
    assert result.cost == pytest.approx(check(problem, problem.layout, result.decision)[1])


def test_a_cancel_stops_a_plan_within_the_grace(pool, ur10):
    sent = threading.Event()
    timer = threading.Timer(0.5, sent.set)
    timer.start()
    started = time.monotonic()
    result = pool.plan(slow(ur10, 60.0), cancel=sent.is_set)
    elapsed = time.monotonic() - started
    assert result.status is Status.CANCELED
    assert elapsed <= 0.5 + CANCEL_GRACE_S + SLACK_S
    assert pool.plan(small(ur10)).success


def test_a_child_that_dies_is_an_error_and_is_replaced(pool, ur10):
    process = pool._idle.queue[0]
    threading.Timer(0.5, os.kill, (process.pid, signal.SIGKILL)).start()
    with pytest.raises(SolverProcessDied, match='exit code'):
        pool.plan(slow(ur10, 60.0))
    assert pool.plan(small(ur10)).success


def test_what_plan_raises_is_raised_in_the_caller(pool, ur10):
    with pytest.raises(ValueError, match='decision variables'):
        pool.plan(small(ur10), initial=np.zeros(3))
    assert pool.plan(small(ur10)).success


@pytest.fixture(scope='module')
def pair():
    with SolverPool(2) as pool:
        yield pool


def starts_of(problem, neighbour_duration_s):
    """A warm start from the plan at a neighbouring duration, the default guess, and the
    warm start thrown far off (a start that finds a dearer optimum, or none)."""
    neighbour = plan(dataclasses.replace(problem, duration=Duration.given(neighbour_duration_s)))
    warm = problem.layout.warm_start(neighbour.trajectory.reduced, neighbour.trajectory.durations)
    wild = warm + np.random.default_rng(3).normal(0.0, 1.0, warm.size)
    return [warm, None, wild]


@pytest.mark.parametrize('refine_to, starts', [(0, 1), (6, 1), (0, 4)],
                         ids=['one rung', 'refined', 'perturbed starts beyond the list'])
def test_starts_at_once_give_the_plan_in_process(pair, ur10, refine_to, starts):
    """Solved each on a process of its own, the starts give the plan in process to the
    bit."""
    problem = small(ur10)
    problem = dataclasses.replace(problem, duration=Duration.given(2.5), options=dataclasses.replace(
        problem.options, max_interior_control_points=refine_to, starts=starts))
    initial = starts_of(problem, 2.0)
    here, there = plan(problem, initial=initial), pair.plan(problem, initial=initial)
    assert here.success and there.status is here.status
    assert there.cost == here.cost
    assert np.array_equal(there.decision, here.decision)
    assert there.iterations == here.iterations
    assert there.trajectory.spline.n_interior == here.trajectory.spline.n_interior
    assert there.start == here.start != ''


@pytest.mark.parametrize('duration', [Duration.given(2.5), Duration.free()],
                         ids=['default guess and perturbed', 'held durations, in one process'])
def test_the_options_starts_at_once_give_the_plan_in_process(pair, ur10, duration):
    problem = small(ur10)
    problem = dataclasses.replace(problem, duration=duration, options=dataclasses.replace(
        problem.options, starts=3))
    here, there = plan(problem), pair.plan(problem)
    assert here.success and there.status is here.status
    assert there.cost == here.cost and there.iterations == here.iterations
    assert np.array_equal(there.decision, here.decision)
    assert there.start == here.start != ''


def test_starts_at_once_report_the_evaluations_of_all(pair, ur10):
    problem = dataclasses.replace(small(ur10), duration=Duration.given(2.5))
    seen = []
    result = pair.plan(problem, initial=starts_of(problem, 2.0), feedback=seen.append)
    iterations = [p.iteration for p in seen]
    assert iterations == sorted(iterations)
    assert result.success and iterations[-1] <= result.iterations


def with_every_process_busy(pool, call):
    """call() while every process of the idle ``pool`` is taken out, as plans elsewhere
    would hold them; they are given back after call() returns, or after a guard of 60 s
    (a call that would wait for them for ever then ends and shows it)."""
    busy, results = [pool._take(None, None) for _ in range(pool.size)], []
    thread = threading.Thread(target=lambda: results.append(call()))
    thread.start()
    thread.join(60.0)
    returned_while_busy = not thread.is_alive()
    for process in busy:
        pool._give_back(process)
    thread.join()
    return results[0], returned_while_busy


def test_a_start_is_not_tried_once_the_plan_s_budget_is_spent(pair):
    """The budget of starts at once runs from the first hand-over: the first start has
    all of it, a later one what is left, and one still waiting for a process when it is
    spent gets none."""
    budget = _SharedBudget(5.0)
    assert budget.left_s() == 5.0 and not budget.spent()
    budget.started -= 1.0
    assert 0.0 < budget.left_s() <= 4.0
    budget.started -= 10.0
    assert budget.spent() and budget.left_s() is None
    assert with_every_process_busy(pair, lambda: pair._take(budget, None)) == (None, True)


def test_starts_waiting_for_a_process_give_up_at_a_cancel(pair, ur10):
    """Every process busy with other plans: the starts of a canceled plan stop waiting,
    and the plan ends CANCELED without having begun."""
    result, returned_while_busy = with_every_process_busy(pair, lambda: pair.plan(
        slow(ur10, 60.0), initial=[None, None], cancel=lambda: True))
    assert returned_while_busy
    assert result.status is Status.CANCELED and result.trajectory is None
    assert result.message == 'canceled before the solve began'


def test_the_core_errors_survive_the_process_boundary():
    import pickle
    error = pickle.loads(pickle.dumps(InvalidRequestError('waypoints[1].position', 'NaN')))
    assert (error.field, error.reason) == ('waypoints[1].position', 'NaN')
    assert str(error) == 'waypoints[1].position: NaN'
