"""cost_model: builds and caches each robot-task pair's optimal energy C*(T).

Action ``build_cost_model`` (BuildCostModel) runs the four-point build of thesis 4.3.3
(``scheduling.build``) with feedback after each solve; service ``get_cost_model``
(GetCostModel) answers from the cache or with NOT_BUILT; every newly built model is
published on ``cost_models`` (reliable, transient_local). Models persist in an SQLite
cache (``scheduling.cache``).

The solves come from trajectory_service processes over ROS (their PlanTrajectory
actions, listed in the ``workers`` parameter), not from an optimizer in this process:
builds of different tasks run in parallel on different workers, on this host or on
others of the same ROS domain. A worker that fails or vanishes mid-solve is replaced by
the next one; if none can do a solve, the build fails naming that solve, and nothing is
cached.

A solve that several builds ask for alike (the same message) runs once
(``SharedSolves``): the builds of one task for energy loss and for the shared DC bus both
start with its minimum-time solve, and the shared bus also checks its T₁ against the
per-joint energy-loss optimum at T₁, the other build's T₁ sample.
"""
from __future__ import annotations

import collections
import dataclasses
import threading
import time

import numpy as np
from energy_planner_msgs.action import BuildCostModel
from energy_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from energy_planner_msgs.msg import CostModel as CostModelMsg, ErrorCode
from energy_planner_msgs.srv import GetCostModel
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from energy_planner.errors import EnergyPlannerError, InvalidRequestError
from energy_planner.nodes import conversions, qos, runtime
from energy_planner.nodes.action_client import ActionClient
from energy_planner.scheduling.build import (DEFAULT_INTERMEDIATE_SAMPLES,
                                             DEFAULT_LONG_TIME_FACTOR, MAX_INTERMEDIATE,
                                             BuildProgress, Solve, SolveFailed,
                                             build_cost_model)
from energy_planner.scheduling.cache import CostModelCache, default_cache_path
from energy_planner.scheduling.cost_model import DEFAULT_VALUE_WEIGHT
from energy_planner.scheduling.task import cache_key
from energy_planner.trajectory import resolution
from energy_planner.trajectory.objective import Objective



class Canceled(Exception):
    pass


# A worker that failed to answer is tried after the others for this long: a killed
# process stays discovered for a while, and each try would wait ``solve_timeout_s``.
FAILED_WORKER_LAST_S = 60.0
# How long a solve waits for a worker's action server to be discovered [s]: each worker
# first this briefly, so that a dead one is passed over at once; where none was found,
# each again this long (discovery of a node just started can take longer than the first
# wait when the machine is loaded).
FIRST_DISCOVERY_WAIT_S = 2.0
DISCOVERY_WAIT_S = 20.0
# Solves ``SharedSolves`` keeps (a few kB each: a solve's spline).
SHARED_SOLVES = 256


class WorkerPool:
    """PlanTrajectory action clients of the trajectory_service workers. A solve goes to a
    free worker; if it fails to answer, to the next."""

    def __init__(self, node: Node, names, timeout_s: float, group):
        self.clients = [ActionClient(node, PlanTrajectoryAction, name, callback_group=group)
                        for name in names]
        self.names = list(names)
        self.timeout_s = timeout_s
        self._context = node.context
        self._busy = [0] * len(self.clients)
        self._failed_at = [-np.inf] * len(self.clients)
        self._turn = 0
        self._lock = threading.Lock()

    def destroy(self):
        for client in self.clients:
            client.destroy()

    def _order(self):
        """Workers that have not failed lately first, then the least busy; ties in turn,
        so that several pools (nodes) on the same workers spread their solves."""
        now = time.monotonic()
        with self._lock:
            self._turn += 1
            n = len(self.clients)
            return sorted(range(n), key=lambda i: (
                now - self._failed_at[i] < FAILED_WORKER_LAST_S, self._busy[i],
                (i - self._turn) % n))

    def solve(self, problem_msg, what: str, cancel) -> object:
        """The PlanTrajectory result of ``problem_msg`` from the first worker that
        answers; raises SolveFailed naming ``what`` if the plan fails or no worker
        answers."""
        # A shutdown ends the waits as a cancel does, so that the process can exit.
        stop = lambda: cancel() or not self._context.ok()   # noqa: E731
        for discovery_s in (FIRST_DISCOVERY_WAIT_S, DISCOVERY_WAIT_S):
            failures, undiscovered = [], True
            for i in self._order():
                with self._lock:
                    self._busy[i] += 1
                try:
                    result = self._solve_on(i, problem_msg, stop, discovery_s)
                except _WorkerUnavailable as error:
                    failures.append(f'{self.names[i]}: {error}')
                    undiscovered &= isinstance(error, _WorkerUndiscovered)
                    with self._lock:
                        self._failed_at[i] = time.monotonic()
                    continue
                finally:
                    with self._lock:
                        self._busy[i] -= 1
                if not result.success:
                    raise SolveFailed(f'{what}: {result.message}')
                return result
            if not undiscovered or stop():
                break
        raise SolveFailed(f'{what}: no worker answered ({"; ".join(failures)})')

    def _solve_on(self, i, problem_msg, cancel, discovery_s):
        client = self.clients[i]
        if not client.wait_for_server(timeout_sec=discovery_s):
            raise _WorkerUndiscovered(f'action server not available within {discovery_s:g} s')
        goal_future = client.send_goal_async(PlanTrajectoryAction.Goal(problem=problem_msg))
        handle = _wait(goal_future, self.timeout_s, cancel)
        if handle is None or not handle.accepted:
            raise _WorkerUnavailable('goal not accepted')
        result_future = handle.get_result_async()
        try:
            response = _wait(result_future, self.timeout_s, cancel)
        except Canceled:
            handle.cancel_goal_async()
            raise
        if response is None:
            handle.cancel_goal_async()
            raise _WorkerUnavailable(f'no result within {self.timeout_s:g} s')
        return response.result


class SharedSolves:
    """Solves shared by the builds of this node: a solve asked for again while it runs
    waits for its result, and one asked for after it succeeded takes its result (the
    solver is deterministic: the same message gives the same plan). Keyed by
    ``conversions.message_key`` of the solve's message; the last SHARED_SOLVES kept. A
    solve that fails is not kept: whoever waited for it solves it again (its build may
    have been canceled)."""

    def __init__(self, capacity: int = SHARED_SOLVES):
        self.capacity = capacity
        self._done = collections.OrderedDict()
        self._running = {}
        self._lock = threading.Lock()

    def solve(self, key: str, compute, cancel, reuse: bool = True) -> Solve:
        """compute() once for ``key``; ``cancel()`` ends a wait for another build's solve
        (raising Canceled); ``reuse`` False computes anew (and keeps the result)."""
        while True:
            with self._lock:
                if reuse and key in self._done:
                    self._done.move_to_end(key)
                    return self._done[key]
                running = self._running.get(key)
                if running is None:
                    running = self._running[key] = threading.Event()
                    break
            while not running.wait(0.05):
                if cancel():
                    raise Canceled()
            reuse = True
        try:
            result = compute()
            with self._lock:
                self._done[key] = result
                self._done.move_to_end(key)
                while len(self._done) > self.capacity:
                    self._done.popitem(last=False)
            return result
        finally:
            with self._lock:
                del self._running[key]
            running.set()


class _WorkerUnavailable(Exception):
    pass


class _WorkerUndiscovered(_WorkerUnavailable):
    """Its action server was not discovered."""


def _wait(future, timeout_s, cancel):
    """The future's result, None after ``timeout_s``; raises Canceled when ``cancel()``."""
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    deadline = time.monotonic() + timeout_s
    while not done.wait(0.05):
        if cancel():
            raise Canceled()
        if time.monotonic() > deadline:
            return None
    return future.result()


class RosSolver:
    """``scheduling.build.TaskSolver`` over the workers' PlanTrajectory actions: each
    request is the task's message with the call's objective and duration, solved once
    for all builds alike (``shared``; ``reuse`` False: solved anew, as for a rebuild)."""

    def __init__(self, pool: WorkerPool, problem_msg, cancel, shared: SharedSolves,
                 reuse: bool = True):
        self.pool = pool
        self.problem_msg = problem_msg
        self.cancel = cancel
        self.shared = shared
        self.reuse = reuse

    def _solve(self, objective, duration_s, warm, what, task=None) -> Solve:
        """The solve of the task's message (``task``, default its own) for ``objective``
        at ``duration_s`` (None: free) from ``warm``."""
        msg = conversions.build_solve_msg(self.problem_msg if task is None else task,
                                          objective, duration_s,
                                          None if warm is None else warm.warm_start)
        return self.shared.solve(
            conversions.message_key(msg),
            lambda: conversions.solve_from_plan(self.pool.solve(msg, what, self.cancel).plan),
            self.cancel, self.reuse)

    def minimum_time(self, problem):
        unrefined = conversions.with_plan_options(self.problem_msg,
                                                  resolution.unrefined(problem).options)
        return self._solve(Objective.TIME, None, None, 'minimum time (T1)', unrefined)

    def free_time(self, problem, warm=None):
        return self._solve(problem.objective, None, warm, 'free time (T2)')

    def at_duration(self, problem, duration_s, warm):
        return self._solve(problem.objective, duration_s, warm, f'duration {duration_s:.4g} s')


class CostModelNode(Node):
    """Builds, caches and serves cost models."""

    def __init__(self, **kwargs):
        super().__init__('cost_model', **kwargs)
        self.declare_parameter('robots', ['ur10'], ParameterDescriptor(
            description='Robots the tasks may name (as for trajectory_service)'))
        self.declare_parameter('workers', ['plan_trajectory'], ParameterDescriptor(
            description='PlanTrajectory action names of the trajectory_service workers'))
        self.declare_parameter('cache_path', '', ParameterDescriptor(
            description='SQLite file of built models; empty: '
                        '$ROS_HOME/energy_planner/cost_models.sqlite'))
        self.declare_parameter('long_time_factor', DEFAULT_LONG_TIME_FACTOR,
                               ParameterDescriptor(description='T4 = this x T2 when a goal '
                                                               'gives no t_max_s'))
        self.declare_parameter('value_weight', DEFAULT_VALUE_WEIGHT, ParameterDescriptor(
            description='omega of the weighted least squares (values vs slopes)'))
        self.declare_parameter('intermediate_samples', DEFAULT_INTERMEDIATE_SAMPLES,
                               ParameterDescriptor(description=f'Solves between T1..T4 (0 to '
                                                               f'{MAX_INTERMEDIATE}; 0: only '
                                                               f'the four)'))
        self.declare_parameter('solve_timeout_s', 300.0, ParameterDescriptor(
            description='How long one solve may take on a worker before the next is tried'))

        self.long_time_factor = self.get_parameter('long_time_factor').value
        self.value_weight = self.get_parameter('value_weight').value
        self.intermediate_samples = self.get_parameter('intermediate_samples').value
        solve_timeout_s = self.get_parameter('solve_timeout_s').value
        runtime.check_parameter('long_time_factor', self.long_time_factor,
                                1 < self.long_time_factor < np.inf, 'must be finite and > 1')
        runtime.check_parameter('value_weight', self.value_weight,
                                0 <= self.value_weight <= 1, 'must be in [0, 1]')
        runtime.check_parameter('intermediate_samples', self.intermediate_samples,
                                0 <= self.intermediate_samples <= MAX_INTERMEDIATE,
                                f'must be in 0..{MAX_INTERMEDIATE}')
        runtime.check_parameter('solve_timeout_s', solve_timeout_s,
                                0 < solve_timeout_s < np.inf, 'must be finite and > 0')
        self.robots = runtime.load_robots(self.get_parameter('robots').value)
        cache_path = self.get_parameter('cache_path').value or str(default_cache_path())
        self.cache = CostModelCache(cache_path)
        self.defaults = conversions.RequestDefaults()

        group = ReentrantCallbackGroup()
        self.pool = WorkerPool(self, self.get_parameter('workers').value, solve_timeout_s,
                               group)
        self.shared = SharedSolves()
        self.publisher = self.create_publisher(CostModelMsg, 'cost_models', qos.COST_MODELS)
        self.create_service(GetCostModel, 'get_cost_model', self._on_get, callback_group=group)
        self._action = ActionServer(
            self, BuildCostModel, 'build_cost_model', execute_callback=self._on_build,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal: CancelResponse.ACCEPT, callback_group=group)
        self.get_logger().info(f'cost models in {cache_path}; workers '
                               f'{self.get_parameter("workers").value}')

    def destroy_node(self):
        self._action.destroy()
        self.pool.destroy()
        self.cache.close()
        return super().destroy_node()

    def _task(self, problem_msg, prefix='problem'):
        """The core problem of a task message (its duration ignored) and its cache key."""
        problem = conversions.cost_model_task_from_msg(problem_msg, self.robots,
                                                       self.defaults, prefix)
        if problem.objective is Objective.TIME:
            raise InvalidRequestError(f'{prefix}.objective',
                                                  'a cost model needs an energy objective')
        return problem, cache_key(problem)

    def _model_msg(self, key, model, metadata, task_id=''):
        """The CostModel message, with the task id it was asked for (default: the one it
        was built for)."""
        return conversions.cost_model_to_msg(
            model, robot_id=metadata['robot_id'], task_id=task_id or metadata['task_id'],
            key=key, objective=Objective(metadata['objective']),
            built_at_ns=metadata['built_at_ns'])

    # --- service -------------------------------------------------------------------------

    def _on_get(self, request, response):
        try:
            if request.problem.waypoints:
                _, key = self._task(request.problem)
            else:
                keys = self.cache.find_task(request.task_id) if request.task_id else []
                key = keys[0] if keys else None
            model = self.cache.get(key) if key else None
            if model is None:
                response.error_code = ErrorCode(value=ErrorCode.NOT_BUILT)
                response.message = (f'no cost model built for task {request.task_id!r}'
                                    if not request.problem.waypoints else
                                    f'no cost model built for this task (key {key})')
                return response
            response.model = self._model_msg(key, model, self.cache.get_metadata(key),
                                             request.task_id)
            response.success = True
            response.error_code = ErrorCode(value=ErrorCode.SUCCESS)
            response.message = 'from cache'
        except EnergyPlannerError as error:
            response.error_code = ErrorCode(value=conversions.error_code(error))
            response.message = str(error)
        except Exception as error:  # the node keeps serving
            self.get_logger().error(f'get_cost_model failed: {error!r}')
            response.error_code = ErrorCode(value=ErrorCode.INTERNAL)
            response.message = f'internal error: {error!r}'
        return response

    # --- action --------------------------------------------------------------------------

    async def _on_build(self, goal_handle):
        """Runs the build on a thread of its own: a build blocks on its workers' replies,
        which this node's executor has to process (``runtime.in_thread``)."""
        return await runtime.in_thread(self, self._build, goal_handle,
                                       name=f'build {goal_handle.request.task_id}')

    def _build(self, goal_handle):
        goal = goal_handle.request
        result = BuildCostModel.Result()

        def finish(code, message):
            result.error_code = ErrorCode(value=code)
            result.message = message
            result.success = code == ErrorCode.SUCCESS
            if goal_handle.is_cancel_requested:
                result.success = False
                result.error_code = ErrorCode(value=ErrorCode.CANCELED)
                goal_handle.canceled()
            elif result.success:
                goal_handle.succeed()
            else:
                goal_handle.abort()
                self.get_logger().warning(f'build_cost_model {goal.task_id!r}: {message}')
            return result

        try:
            problem, key = self._task(goal.problem)
            for name, value in (('t_max_s', goal.t_max_s), ('value_weight', goal.value_weight)):
                if not np.isfinite(value) or value < 0:
                    raise InvalidRequestError(name, f'must be >= 0, got {value}')
            if goal.value_weight > 1:
                raise InvalidRequestError('value_weight', 'must be in [0, 1]')
            cached = None if goal.rebuild else self.cache.get(key)
            if cached is not None:
                if goal.task_id:
                    self.cache.name_task(key, goal.task_id)     # get_cost_model finds it
                result.model = self._model_msg(key, cached, self.cache.get_metadata(key),
                                               goal.task_id)
                result.from_cache = True
                return finish(ErrorCode.SUCCESS, 'from cache')

            def progress(p: BuildProgress):
                goal_handle.publish_feedback(BuildCostModel.Feedback(
                    stage=p.stage, execution_time_s=float(p.execution_time_s),
                    cost=float(p.cost), progress=p.fraction))

            started = time.monotonic()
            solver = RosSolver(self.pool, conversions.with_plan_options(goal.problem,
                                                                        problem.options),
                               lambda: goal_handle.is_cancel_requested, self.shared,
                               reuse=not goal.rebuild)
            model = build_cost_model(problem, solver, t_max_s=goal.t_max_s or None,
                                     long_time_factor=self.long_time_factor,
                                     value_weight=goal.value_weight or self.value_weight,
                                     intermediate_samples=self.intermediate_samples,
                                     progress=progress)
            metadata = {'robot_id': problem.robot.robot_id, 'task_id': goal.task_id,
                        'objective': problem.objective.value, 'built_at_ns': time.time_ns(),
                        'build_time_s': time.monotonic() - started,
                        'options': dataclasses.asdict(problem.options)}
            self.cache.put(key, model, metadata)
            result.model = self._model_msg(key, model, metadata)
            self.publisher.publish(result.model)
            self.get_logger().info(
                f'built cost model {goal.task_id!r} in {metadata["build_time_s"]:.1f} s: '
                f'T in [{model.t_min_s:.3f}, {model.t_max_s:.3f}] s, optimum at '
                f'{model.t_opt_s:.3f} s, {len(model.samples)} samples, form error '
                f'{model.max_relative_error:.2%}')
            return finish(ErrorCode.SUCCESS, 'built')
        except Canceled:
            return finish(ErrorCode.CANCELED, 'canceled')
        except SolveFailed as error:
            return finish(ErrorCode.INFEASIBLE if 'infeasible' in str(error) else
                          ErrorCode.NOT_CONVERGED, f'build failed: {error}')
        except EnergyPlannerError as error:
            return finish(conversions.error_code(error), str(error))
        except Exception as error:  # the node keeps serving
            self.get_logger().error(f'build_cost_model failed: {error!r}')
            return finish(ErrorCode.INTERNAL, f'internal error: {error!r}')


def main(args=None):
    runtime.main(CostModelNode, 'cost_model', args)


if __name__ == '__main__':
    main()
