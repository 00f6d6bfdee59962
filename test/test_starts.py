"""Initial guesses beyond the layout's own (``trajectory.starts``)."""
import dataclasses

import numpy as np
import pytest

from energy_planner.trajectory import starts
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import plan
from energy_planner.trajectory.problem import Duration, TrajectoryProblem, Waypoint

A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
W = np.array([0.7, -1.9, 1.9, -1.6, -1.57, 0.4])


def via_problem(robot, objective=Objective.EFFORT, duration=Duration.free()):
    """A → W → B with W's passing time, velocity and acceleration free."""
    return TrajectoryProblem(robot, (Waypoint(A), Waypoint(W, velocity=None, acceleration=None),
                                     Waypoint(B)), objective, duration)


def test_held_durations_give_the_passing_times_and_duration_of_x_and_keep_the_rest_free(ur10):
    problem = via_problem(ur10)
    x = problem.layout.initial_guess()
    x[[i for i in problem.layout.duration if i is not None]] = [0.7, 1.1]
    held = starts.held_durations(problem, x)
    assert held.duration == Duration.given(1.8)
    assert held.waypoints[1].time == pytest.approx(0.7)
    assert held.waypoints[1].velocity is None and held.waypoints[1].acceleration is None
    assert all(i is None for i in held.layout.duration)
    np.testing.assert_allclose(held.layout.durations(held.layout.initial_guess()), [0.7, 1.1])


def test_nothing_is_held_where_no_duration_is_free_or_time_is_the_objective(ur10):
    given = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(W, time=1.2), Waypoint(B)),
                              Objective.EFFORT, Duration.given(3.0))
    assert starts.held_durations(given, given.layout.initial_guess()) is None
    split = via_problem(ur10, duration=Duration.given(3.0))     # the via time is free
    assert starts.held_durations(split, split.layout.initial_guess()).duration == \
        Duration.given(3.0)
    fastest = via_problem(ur10, Objective.TIME)
    assert starts.held_durations(fastest, fastest.layout.initial_guess()) is None


def test_energy_over_a_single_sector_is_planned_from_the_guess_itself(ur10):
    """No held start for energy loss from A to B (either objective); for effort, and for
    energy with a via point, the held start stays. The plan from the guess costs no more
    than the free plan continued from the plan at the guess's duration."""
    for objective in (Objective.ENERGY_LOSS, Objective.ENERGY_LOSS_SHARED_BUS):
        problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), objective,
                                    Duration.free())
        assert starts.held_durations(problem, problem.layout.initial_guess()) is None
    effort = dataclasses.replace(problem, objective=Objective.EFFORT)
    assert starts.held_durations(effort, effort.layout.initial_guess()) is not None
    via = via_problem(ur10, Objective.ENERGY_LOSS)
    assert starts.held_durations(via, via.layout.initial_guess()) is not None

    problem = dataclasses.replace(problem, objective=Objective.ENERGY_LOSS)
    free = plan(problem)
    assert free.success and free.start == starts.DEFAULT_GUESS, free.message
    guess = problem.layout.initial_guess()
    at_guess = plan(TrajectoryProblem(ur10, problem.waypoints, problem.objective,
                                      Duration.given(float(problem.layout.durations(guess)[0]))))
    continued = plan(problem, initial=problem.layout.warm_start(
        at_guess.trajectory.reduced, at_guess.trajectory.durations))
    assert continued.success, continued.message
    assert free.cost <= continued.cost * (1 + 1e-3)


def test_a_free_duration_plan_is_no_dearer_than_the_plan_at_the_guess_s_duration(ur10):
    """Effort from A to B: from the guess itself the free plan settles at a short motion
    with the arm stretched; the plan at the guess's duration folds the elbow, and the
    free plan goes on from there."""
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.EFFORT,
                                Duration.free())
    held = plan(starts.held_durations(problem, problem.layout.initial_guess()))
    free = plan(problem)
    assert held.success and free.success, (held.message, free.message)
    assert free.cost <= held.cost * (1 + 1e-9)


def test_a_held_duration_start_is_a_start_only_and_costs_no_dense_check(ur10, monkeypatch):
    """The held solves give the free plan its starts; the independent dense check (and
    its refinement rounds) is the free plan's alone: no check runs on a held problem."""
    from energy_planner.trajectory import optimizer
    problem = dataclasses.replace(via_problem(ur10), options=dataclasses.replace(
        via_problem(ur10).options, starts=2))
    checked = []
    check = optimizer.check

    def recorded(checked_problem, *args, **kwargs):
        checked.append(checked_problem)
        return check(checked_problem, *args, **kwargs)

    monkeypatch.setattr(optimizer, 'check', recorded)
    free = plan(problem)
    assert free.success, free.message
    assert checked and all(p is problem for p in checked)


def test_perturbed_starts_are_reproducible_and_within_the_bounds(ur10):
    problem = via_problem(ur10)
    layout = problem.layout
    x0 = layout.initial_guess()
    first, again, other = (starts.perturbed(layout, x0, i) for i in (1, 1, 2))
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    lower, upper = layout.bounds()
    assert np.all(first >= lower) and np.all(first <= upper)


def test_a_stretched_guess_doubles_one_sector_and_keeps_a_given_total(ur10):
    problem = via_problem(ur10, duration=Duration.given(3.0))
    layout = problem.layout
    guess = layout.initial_guess()
    d0 = layout.durations(guess)
    d1 = layout.durations(starts.stretched(layout, guess, 1))
    assert d1.sum() == pytest.approx(3.0)
    assert d1[1] / d1[0] == pytest.approx(2.0 * d0[1] / d0[0])
    free = via_problem(ur10)
    stretched = starts.stretched(free.layout, free.layout.initial_guess(), 0)
    np.testing.assert_allclose(free.layout.durations(stretched),
                               free.layout.durations(free.layout.initial_guess()) * [2.0, 1.0])


def test_more_starts_keep_the_cheapest_plan(ur10):
    """Energy from A through W to B, W's passing time free within a given total: the
    guess stretched in either sector is tried too, and the best plan kept. Here the
    stretched guesses find a basin 2 % cheaper (W passed later)."""
    problem = via_problem(ur10, Objective.ENERGY_LOSS, Duration.given(3.2))
    one = plan(problem)
    three = plan(dataclasses.replace(problem, options=dataclasses.replace(problem.options,
                                                                          starts=3)))
    assert one.success and three.success
    assert three.cost < one.cost * (1 - 0.01)
    assert three.iterations > one.iterations
    # The plan says which start it came from: one of the stretched guesses.
    assert one.start == starts.HELD_GUESS
    assert three.start in (starts.stretched_name(0), starts.stretched_name(1))


def test_a_plan_names_the_start_that_won(ur10):
    """Without free durations the default guess; of given starts the cheapest, by its
    index; a refined plan the start of its first rung."""
    fixed = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.EFFORT,
                              Duration.given(2.0))
    first = plan(fixed)
    assert first.start == starts.DEFAULT_GUESS
    longer = dataclasses.replace(fixed, duration=Duration.given(2.4))
    warm = longer.layout.warm_start(first.trajectory.reduced, first.trajectory.durations)
    both = plan(longer, initial=[None, warm])
    alone = [plan(longer, initial=[x]) for x in (None, warm)]
    cheaper = int(alone[1].cost < alone[0].cost)
    assert both.start == (starts.DEFAULT_GUESS, starts.given_name(1))[cheaper]
    assert both.cost == alone[cheaper].cost
    refined = plan(dataclasses.replace(longer, options=dataclasses.replace(
        longer.options, max_interior_control_points=8)), initial=[None, warm])
    assert refined.trajectory.spline.n_interior > longer.options.interior_control_points
    assert refined.start == both.start


def test_starts_are_independent_but_for_the_held_duration_starts(ur10):
    """What a solver pool may plan apart: given starts with the perturbed ones after
    them, the default guess with its perturbations; not the starts of free durations,
    which are solves with the durations held."""
    from energy_planner.trajectory.optimizer import independent_starts

    def with_starts(problem, n):
        return dataclasses.replace(problem, options=dataclasses.replace(problem.options,
                                                                        starts=n))
    given = with_starts(via_problem(ur10, duration=Duration.given(3.0)), 3)
    free = with_starts(via_problem(ur10), 3)
    fixed = with_starts(TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.EFFORT,
                                          Duration.given(2.0)), 3)
    x = fixed.layout.initial_guess()
    assert independent_starts(fixed) == 3
    assert independent_starts(fixed, x) == 3
    assert independent_starts(fixed, [x, None, x, None]) == 4
    assert independent_starts(given) == 0          # the via time is free: held starts
    assert independent_starts(free) == 0
    assert independent_starts(free, [free.layout.initial_guess()]) == 3
    assert independent_starts(with_starts(via_problem(ur10, Objective.TIME), 2)) == 2
