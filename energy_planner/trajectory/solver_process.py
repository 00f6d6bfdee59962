"""Plans in child processes, so that an answer comes within a bound of its time budget.

``optimizer.plan`` checks its budget and the cancel flag at every objective evaluation,
but one SLSQP iteration (its QP subproblem, O(n²m) for n variables and m rows) cannot be
interrupted: on a 2-waypoint problem with k = 64 and 200 Gauss points one iteration takes
about 3 s, on 20 waypoints the set-up alone 0.5 s. A ``SolverPool`` runs each plan in a
long-lived child process and stops the child when the plan has not answered

    budget + max(HARD_STOP_GRACE_S, HARD_STOP_GRACE_FRACTION · budget)

after it was handed over, or CANCEL_GRACE_S after a cancel; a fresh child takes the next
plan. A stopped plan ends at the cheapest iterate the child reported that held every row
of the optimizer, through the same independent checks as any plan
(``optimizer.result_at``), or TIMEOUT where there was none; a canceled one CANCELED. A plan that answers
in time is exactly ``optimizer.plan``'s result. A child that dies (a crash in a native
library) raises ``SolverProcessDied`` in the caller and takes only its own process down.

A plan from several starts is the cheapest of the plans from each start alone, which
``optimizer.plan`` solves one after the other. Where none depends on another's solve
(``optimizer.independent_starts``: given starts, as a cost-model build's warm start and
default guess, and ``options.starts`` but for the held-duration starts of free
durations), a pool of more than one process solves them at once, each on a process of
its own (``plan(start=i)``), and refines the cheapest along the ladder
(``resolution``), so that the answer is that of ``optimizer.plan`` (the same plan, to
the last bit, however many processes and however busy the machine), in the time of the
slowest start where the processes have a core each (docs/BENCHMARKS.md, "The demo
cell's builds"). The starts share the plan's budget as they do in sequence: it runs from
the moment the first start is handed to a process, a later start has what is left, and
one that finds no process free before it is spent is not tried.

Children come from a forkserver that has imported the optimizer once (a fork of it costs
milliseconds; a fork of the multi-threaded ROS process would not be safe), and receive
each problem pickled (a UR10 problem is about 20 kB).
"""
from __future__ import annotations

import dataclasses
import math
import multiprocessing
import queue
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable

import numpy as np

from energy_planner.trajectory import resolution
from energy_planner.trajectory.optimizer import Progress, independent_starts, plan, result_at
from energy_planner.trajectory.problem import TrajectoryProblem
from energy_planner.trajectory.result import PlanResult, Status

HARD_STOP_GRACE_S = 0.5
HARD_STOP_GRACE_FRACTION = 0.1
CANCEL_GRACE_S = 0.5
# How often the parent looks at the child, and the least time between two progress
# reports the child sends [s].
POLL_S = 0.02
PROGRESS_PERIOD_S = 0.05

_CONTEXT = multiprocessing.get_context('forkserver')
_CONTEXT.set_forkserver_preload([__name__])


class SolverProcessDied(RuntimeError):
    """The child process of a plan ended without an answer."""


def hard_stop_s(budget_s: float) -> float:
    """Seconds after the hand-over at which a plan with budget ``budget_s`` is stopped."""
    return budget_s + max(HARD_STOP_GRACE_S, HARD_STOP_GRACE_FRACTION * budget_s)


def _serve(conn, canceled) -> None:
    """The child: plan every problem it receives until the parent goes away (an interrupt
    of the terminal is the parent's to handle)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            problem, initial, start = conn.recv()
        except (EOFError, OSError):
            return
        last, best = [-math.inf], [math.inf]

        def feedback(progress: Progress):
            if progress.feasible and progress.cost < best[0] and progress.x is not None:
                best[0] = progress.cost
                conn.send(('best', progress.x))
            now = time.monotonic()
            if now - last[0] >= PROGRESS_PERIOD_S:
                last[0] = now
                conn.send(('progress', dataclasses.replace(progress, x=None)))

        try:
            reply = ('result', plan(problem, initial=initial, start=start,
                                    feedback=feedback, cancel=lambda: bool(canceled.value)))
        except Exception as error:      # re-raised in the caller
            reply = ('error', error)
        try:
            conn.send(reply)
        except OSError:                 # the parent is gone
            return
        except Exception as error:      # an exception that does not pickle
            conn.send(('error', RuntimeError(repr(reply[1]) + f' ({error!r})')))


@dataclass(frozen=True)
class Stopped:
    """A plan the parent ended: the cheapest iterate the child reported that held every
    row of the optimizer (None: none), and the child's last progress report."""

    best_x: np.ndarray | None
    last: Progress | None


class SolverProcess:
    """One child process and its pipe; runs one plan at a time."""

    def __init__(self):
        self._conn, child = _CONTEXT.Pipe()
        # The cancel flag, in shared memory: a byte, not an Event, whose named semaphores
        # outlive a parent that is ended before it releases them (the resource tracker
        # then reports them leaked).
        self._canceled = _CONTEXT.RawValue('b', 0)
        self._process = _CONTEXT.Process(target=_serve, args=(child, self._canceled),
                                         name='energy_planner-solver', daemon=True)
        self._process.start()
        child.close()

    @property
    def pid(self) -> int:
        return self._process.pid

    @property
    def alive(self) -> bool:
        return self._process.is_alive()

    def stop(self) -> None:
        self._process.kill()
        self._process.join()
        self._conn.close()

    def _died(self) -> SolverProcessDied:
        self._process.join()
        return SolverProcessDied(f'the solver process ended without an answer (exit code '
                                 f'{self._process.exitcode})')

    def plan(self, problem: TrajectoryProblem, *, initial=None,
             feedback: Callable[[Progress], None] | None = None,
             cancel: Callable[[], bool] | None = None,
             start: int | None = None) -> PlanResult | Stopped:
        """``optimizer.plan`` in the child, or Stopped when it had to be ended (the
        process is then gone). Raises what plan raised, or SolverProcessDied."""
        self._canceled.value = 0
        best, last = None, None
        started = time.monotonic()
        self._conn.send((problem, initial, start))
        stop_at = started + hard_stop_s(problem.options.time_budget_s)
        while True:
            if self._conn.poll(POLL_S):
                try:
                    kind, payload = self._conn.recv()
                except (EOFError, OSError):
                    kind, payload = 'died', None
                if kind == 'best':
                    best = payload
                    continue
                if kind == 'progress':
                    last = payload
                    if feedback is not None:
                        feedback(payload)
                    continue
                if kind == 'result':
                    return payload
                if kind == 'error':
                    raise payload
                raise self._died()
            if not self._process.is_alive() and not self._conn.poll():
                raise self._died()
            now = time.monotonic()
            if cancel is not None and not self._canceled.value and cancel():
                self._canceled.value = 1
                stop_at = min(stop_at, now + CANCEL_GRACE_S)
            if now >= stop_at:
                self.stop()
                return Stopped(best, last)


class SolverPool:
    """``size`` solver processes for as many threads planning at once.

    ``plan`` blocks while every process is busy. A process that had to be stopped or
    died is replaced at once. After ``close`` (or the end of a ``with`` block) every plan
    raises RuntimeError.
    """

    def __init__(self, size: int):
        if size < 1:
            raise ValueError('a solver pool needs at least one process')
        self.size = size
        self._idle: queue.Queue[SolverProcess | None] = queue.Queue()
        self._all: list[SolverProcess] = []
        self._lock = threading.Lock()
        self._closed = False
        for _ in range(size):
            self._add()

    @property
    def pids(self) -> list[int]:
        """The process ids of the pool's solver processes (to watch them, as a benchmark
        does their CPU time)."""
        with self._lock:
            return [process.pid for process in self._all]

    def _add(self) -> None:
        process = SolverProcess()
        self._all.append(process)
        self._idle.put(process)

    def _give_back(self, process: SolverProcess) -> None:
        with self._lock:
            if self._closed:
                return
            if process.alive:
                self._idle.put(process)
            else:
                self._all.remove(process)
                self._add()

    def plan(self, problem: TrajectoryProblem, *, initial=None,
             feedback: Callable[[Progress], None] | None = None,
             cancel: Callable[[], bool] | None = None) -> PlanResult:
        """``optimizer.plan``, answered within ``hard_stop_s`` of the budget (or
        CANCEL_GRACE_S of a cancel) plus the time to pass the result back; several given
        starts at once where the pool has more than one process (module docstring)."""
        n_starts = independent_starts(problem, initial)
        if self.size > 1 and n_starts > 1:
            return self._plan_starts(problem, initial, n_starts, feedback, cancel)
        return self._plan_one(problem, initial, feedback, cancel)

    def _plan_starts(self, problem, initial, n_starts, feedback, cancel) -> PlanResult:
        """The plan from the ``n_starts`` starts of ``optimizer.plan`` (each alone, at
        once, in the plan's budget, the cheapest kept), refined along the ladder of
        ``problem``."""
        budget = _SharedBudget(problem.options.time_budget_s)
        relay = _Relay(feedback, n_starts)
        alone = resolution.unrefined(problem)
        with ThreadPoolExecutor(n_starts, thread_name_prefix='plan-start') as threads:
            futures = [threads.submit(self._plan_one, alone, initial,
                                      relay.of(i) if feedback else None, cancel, budget, i)
                       for i in range(n_starts)]
            results = [future.result() for future in futures]
        tried = [r for r in results if r is not None]
        if not tried:           # canceled before any start had a process
            return _without_plan(problem, Status.CANCELED, 'canceled before the solve began',
                                 'canceled', 0.0, 0)
        return resolution.refined(
            problem, _cheapest(tried),
            lambda rung, x: self._plan_one(resolution.unrefined(rung), x, feedback, cancel),
            budget.started)

    def _plan_one(self, problem, initial, feedback, cancel,
                  shared: '_SharedBudget | None' = None,
                  start: int | None = None) -> PlanResult | None:
        """``optimizer.plan`` (from ``start`` alone) on one process of the pool; with a
        ``shared`` budget, in what is left of it, or None where it was spent (or the plan
        canceled) before a process was free."""
        process = self._take(shared, cancel)
        if process is None:
            return None
        if shared is not None:
            left = shared.left_s()
            if left is None:
                self._give_back(process)
                return None
            problem = dataclasses.replace(problem, options=dataclasses.replace(
                problem.options, time_budget_s=left))
        started = time.monotonic()
        try:
            result = process.plan(problem, initial=initial, feedback=feedback, cancel=cancel,
                                  start=start)
        except SolverProcessDied:
            process.stop()
            raise
        finally:
            self._give_back(process)
        if not isinstance(result, Stopped):
            return result
        budget = problem.options.time_budget_s
        elapsed = time.monotonic() - started
        canceled = cancel is not None and cancel()
        iterations = result.last.iteration if result.last is not None else 0
        if canceled:
            status, message = Status.CANCELED, (f'canceled; the solver did not stop within '
                                                f'{CANCEL_GRACE_S:g} s and was ended')
        elif result.best_x is not None:
            return result_at(problem, result.best_x,
                             f'time budget reached (the solver was ended '
                             f'{hard_stop_s(budget) - budget:.3g} s after it, at the best '
                             f'feasible point it had reported)', elapsed, iterations)
        else:
            status, message = Status.TIMEOUT, (
                f'no answer within {hard_stop_s(budget) - budget:.3g} s after the time budget '
                f'of {budget:g} s (one solver iteration of this problem takes longer); the '
                f'solve was ended without a feasible point')
        return _without_plan(problem, status, message, 'stopped by the solver pool', elapsed,
                             iterations)

    def _take(self, shared: '_SharedBudget | None', cancel) -> SolverProcess | None:
        """An idle process, waited for; None where the ``shared`` budget is spent, or the
        plan canceled, first."""
        while True:
            try:
                process = self._idle.get(timeout=None if shared is None else POLL_S)
            except queue.Empty:
                if shared.spent() or (cancel is not None and cancel()):
                    return None
                continue
            if process is None:
                self._idle.put(None)            # for the next waiting thread
                raise RuntimeError('the solver pool is closed')
            return process

    def __enter__(self) -> 'SolverPool':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop every process; a plan running meanwhile raises."""
        with self._lock:
            self._closed = True
            for process in self._all:
                process.stop()
            self._all.clear()
        self._idle.put(None)


def _without_plan(problem: TrajectoryProblem, status: Status, message: str, termination: str,
                  elapsed_s: float, iterations: int) -> PlanResult:
    """A result without a trajectory."""
    return PlanResult(status=status, message=message, trajectory=None, cost=math.nan,
                      objective=problem.objective, solve_time_s=elapsed_s,
                      iterations=iterations, termination=termination, limits=None,
                      boundary_error=math.nan, robot=problem.robot)


def _cheapest(results: list[PlanResult]) -> PlanResult:
    """What ``optimizer.plan`` keeps of the plans of its starts: the cheapest successful
    one (the first of equals), else the last; with the evaluations of all."""
    succeeded = [r for r in results if r.success]
    best = min(succeeded, key=lambda r: r.cost) if succeeded else results[-1]
    return dataclasses.replace(best, iterations=sum(r.iterations for r in results))


class _SharedBudget:
    """The budget of one plan whose starts run at once (module docstring)."""

    def __init__(self, budget_s: float):
        self.budget_s = budget_s
        self.started: float | None = None     # when the first start was handed over
        self._lock = threading.Lock()

    def left_s(self) -> float | None:
        """The budget of a start handed over now (the whole of it for the first); None
        where it is spent."""
        with self._lock:
            now = time.monotonic()
            if self.started is None:
                self.started = now
            left = self.started + self.budget_s - now
            return left if left > 0.0 else None

    def spent(self) -> bool:
        with self._lock:
            return self.started is not None and \
                time.monotonic() >= self.started + self.budget_s


class _Relay:
    """The progress of starts solved at once as one plan reports it: the evaluations of
    all starts so far, the rest of the start that reported."""

    def __init__(self, feedback: Callable[[Progress], None], n_starts: int):
        self._feedback = feedback
        self._iterations = [0] * n_starts
        self._lock = threading.Lock()

    def of(self, start: int) -> Callable[[Progress], None]:
        def relayed(progress: Progress) -> None:
            with self._lock:
                self._iterations[start] = progress.iteration
                self._feedback(dataclasses.replace(progress,
                                                   iteration=sum(self._iterations)))
        return relayed
