"""The cost_model node's solves shared between builds (``SharedSolves``), and the key
they are shared by (``conversions.message_key``)."""
import threading

import pytest

from energy_planner.cell_file import load_cell
from energy_planner.nodes import conversions
from energy_planner.nodes.cost_model import Canceled, SharedSolves
from energy_planner.trajectory.objective import Objective


def slow(result, calls, started=None, release=None):
    """A compute() that counts its calls and, given the events, signals that it started
    and waits for ``release``."""
    def compute():
        calls.append(result)
        if started is not None:
            started.set()
            assert release.wait(10)
        return result
    return compute


def waiting_solve(shared, key, compute, results):
    """shared.solve(key, compute) on a thread of its own, its result appended to
    ``results``; returns (the thread, an event set once that solve waits for another:
    its cancel() is polled only while it waits)."""
    waiting = threading.Event()

    def cancel():
        waiting.set()
        return False
    thread = threading.Thread(target=lambda: results.append(shared.solve(key, compute,
                                                                         cancel)))
    thread.start()
    return thread, waiting


def test_a_solve_asked_for_while_it_runs_is_computed_once_and_both_get_it():
    shared, calls, started, release = SharedSolves(), [], threading.Event(), threading.Event()
    results = []
    first = threading.Thread(target=lambda: results.append(
        shared.solve('k', slow('first', calls, started, release), lambda: False)))
    first.start()
    assert started.wait(10)
    second, waiting = waiting_solve(shared, 'k', slow('second', calls), results)
    assert waiting.wait(10)
    assert results == []                    # the second waits for the first
    release.set()
    first.join(10)
    second.join(10)
    assert calls == ['first'] and results == ['first', 'first']
    assert shared.solve('k', slow('third', calls), lambda: False) == 'first'
    assert calls == ['first']


def test_a_failed_solve_is_not_kept_and_the_waiting_build_solves_it_itself():
    shared, calls, started, release = SharedSolves(), [], threading.Event(), threading.Event()

    def failing():
        calls.append('failing')
        started.set()
        assert release.wait(10)
        raise Canceled()

    errors, results = [], []

    def first():
        try:
            shared.solve('k', failing, lambda: False)
        except Canceled as error:
            errors.append(error)
    thread = threading.Thread(target=first)
    thread.start()
    assert started.wait(10)
    waiter, waiting = waiting_solve(shared, 'k', slow('again', calls), results)
    assert waiting.wait(10)
    release.set()
    thread.join(10)
    waiter.join(10)
    assert len(errors) == 1 and results == ['again'] and calls == ['failing', 'again']


def test_a_canceled_build_stops_waiting_and_others_are_independent():
    shared, calls, started, release = SharedSolves(), [], threading.Event(), threading.Event()
    thread = threading.Thread(target=lambda: shared.solve(
        'k', slow('first', calls, started, release), lambda: False))
    thread.start()
    assert started.wait(10)
    with pytest.raises(Canceled):
        shared.solve('k', slow('never', calls), lambda: True)
    assert shared.solve('other', slow('other', calls), lambda: False) == 'other'
    release.set()
    thread.join(10)
    assert calls == ['first', 'other']


def test_a_rebuild_solves_anew_and_the_oldest_solves_leave_first():
    shared, calls = SharedSolves(capacity=2), []
    shared.solve('a', slow('a1', calls), lambda: False)
    assert shared.solve('a', slow('a2', calls), lambda: False, reuse=False) == 'a2'
    assert shared.solve('a', slow('a3', calls), lambda: False) == 'a2'
    shared.solve('b', slow('b', calls), lambda: False)
    shared.solve('c', slow('c', calls), lambda: False)
    assert shared.solve('a', slow('a4', calls), lambda: False) == 'a4'
    assert calls == ['a1', 'a2', 'b', 'c', 'a4']


def test_builds_of_both_energy_objectives_share_the_minimum_time_and_per_joint_solves():
    """The messages of the two builds of a task differ in their objective only: the
    minimum-time solves are alike, as are the per-joint energy-loss solves at a duration;
    a different duration, warm start or objective is another solve."""
    cell = load_cell('pick_and_place')
    key = {}
    for objective in (Objective.ENERGY_LOSS, Objective.ENERGY_LOSS_SHARED_BUS):
        task = conversions.problem_to_msg(cell.task_problem(0, objective, from_home=False))
        key[objective] = [conversions.message_key(conversions.build_solve_msg(task, *call))
                          for call in ((Objective.TIME, None, None),
                                       (Objective.ENERGY_LOSS, 4.3, None),
                                       (Objective.ENERGY_LOSS, 4.3 + 1e-12, None),
                                       (objective, 4.3, None))]
    loss, bus = key[Objective.ENERGY_LOSS], key[Objective.ENERGY_LOSS_SHARED_BUS]
    assert loss[:2] == bus[:2]
    assert len(set(loss[:3])) == 3 and bus[3] not in loss
    other = conversions.problem_to_msg(cell.task_problem(1, Objective.ENERGY_LOSS,
                                                         from_home=False))
    assert conversions.message_key(conversions.build_solve_msg(
        other, Objective.TIME, None, None)) != loss[0]
