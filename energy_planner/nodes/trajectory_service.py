"""trajectory_service: answers energy-optimal planning requests.

Serves ``plan_trajectory`` both as a service (PlanTrajectory.srv, quick answers) and as an
action (PlanTrajectory.action: feedback per iteration, cancelable). Requests run side by
side on a pool of solver threads (one per CPU), each planning in a solver process of its
own (``solver_process.SolverPool``: an answer comes within a bound of the request's
budget, or of its cancel, however long one solver iteration takes), the others waiting;
where ``solver_processes`` is 2 or more, a request solves its starts at once, each on a
process (a warm start and the default guess; ``SolverPool``), with the same answer as one
after the other. Beyond ``max_pending_requests`` (planned or
waiting) requests are refused with BUSY at once instead of piling up. A callback never raises: every failure becomes a response
with success = false, an error code and a message naming the field.

Serves ``plan_base_placement`` (PlanBasePlacement.srv): the base pose that minimizes the
energy of motions fixed in the world (``trajectory.base_placement``, thesis 3.5.3), on the
same solver threads and under the same ``max_pending_requests``.
"""
from __future__ import annotations

import math
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

from energy_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from energy_planner_msgs.msg import ErrorCode, TrajectoryPlan
from energy_planner_msgs.srv import PlanBasePlacement, PlanTrajectory
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from energy_planner.errors import EnergyPlannerError
from energy_planner.nodes import conversions, runtime
from energy_planner.trajectory import comparison, resolution, sensitivity
from energy_planner.trajectory.base_placement import place_base
from energy_planner.trajectory.problem import SolverOptions
from energy_planner.trajectory.solver_process import SolverPool

FEEDBACK_PERIOD_S = 0.1
# Requests the middleware holds until the executor takes them. rclpy's default (10)
# silently drops the oldest of a larger burst; taking a request is quick (it is refused
# with BUSY or handed to a solver thread), so this only has to hold one burst.
REQUEST_QUEUE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE,
                           history=HistoryPolicy.KEEP_LAST, depth=1000)
SOLVER_THREADS = len(os.sched_getaffinity(0))


class TrajectoryServiceNode(Node):
    """Plans energy-optimal trajectories for the robots it loads."""

    def __init__(self, **kwargs):
        super().__init__('trajectory_service', **kwargs)
        defaults = SolverOptions()
        self.declare_parameter('robots', ['ur10'], ParameterDescriptor(
            description='Robots to load: ids of shipped configurations (config/robots/<id>.yaml) '
                        'or paths to robot YAML files'))
        self.declare_parameter('interior_control_points', defaults.interior_control_points,
                               ParameterDescriptor(description='Default free control points '
                                                               'per sector and joint'))
        self.declare_parameter('max_interior_control_points',
                               defaults.max_interior_control_points, ParameterDescriptor(
                                   description='Default refinement: up to this many control '
                                               'points while the cost falls (0: none)'))
        self.declare_parameter('quadrature_points', defaults.quadrature_points,
                               ParameterDescriptor(description='Default Gauss-Legendre points '
                                                               'per sector'))
        self.declare_parameter('time_budget_s', defaults.time_budget_s,
                               ParameterDescriptor(description='Default wall-clock budget of '
                                                               'a plan [s]'))
        self.declare_parameter('starts', defaults.starts, ParameterDescriptor(
            description='Initial guesses tried per plan while the budget lasts'))
        self.declare_parameter('check_collisions', defaults.check_collisions,
                               ParameterDescriptor(description='Default collision clearance '
                                                               'for robots with a collision '
                                                               'model'))
        self.declare_parameter('collision_margin_m', defaults.collision_margin_m,
                               ParameterDescriptor(description='Default clearance margin [m]'))
        self.declare_parameter('solver', defaults.solver, ParameterDescriptor(
            description='Trajectory solver: sqp (energy_planner\'s own) or slsqp (NLopt\'s, '
                        'the thesis\'s method)'))
        self.declare_parameter('sample_period_s', 0.01, ParameterDescriptor(
            description='Default period of the returned trajectory points [s]'))
        self.declare_parameter('max_pending_requests', 16, ParameterDescriptor(
            description='Requests planned or waiting at once; more are refused with BUSY'))
        self.declare_parameter('solver_processes', SOLVER_THREADS, ParameterDescriptor(
            description='Plans solved at once, each in a solver process of its own '
                        '(default: the CPUs this process may use)'))

        self.robots = runtime.load_robots(self.get_parameter('robots').value)
        with runtime.parameters():
            options = SolverOptions(
                interior_control_points=self.get_parameter('interior_control_points').value,
                max_interior_control_points=self.get_parameter(
                    'max_interior_control_points').value,
                quadrature_points=self.get_parameter('quadrature_points').value,
                time_budget_s=self.get_parameter('time_budget_s').value,
                starts=self.get_parameter('starts').value,
                check_collisions=self.get_parameter('check_collisions').value,
                collision_margin_m=self.get_parameter('collision_margin_m').value,
                solver=self.get_parameter('solver').value)
        self.defaults = conversions.RequestDefaults(
            options=options, sample_period_s=self.get_parameter('sample_period_s').value)
        self.max_pending = self.get_parameter('max_pending_requests').value
        runtime.check_parameter('sample_period_s', self.defaults.sample_period_s,
                                0 < self.defaults.sample_period_s < math.inf,
                                'must be finite and > 0')
        runtime.check_parameter('max_pending_requests', self.max_pending,
                                self.max_pending >= 1, 'must be >= 1')
        solver_processes = self.get_parameter('solver_processes').value
        runtime.check_parameter('solver_processes', solver_processes,
                                isinstance(solver_processes, int) and solver_processes >= 1,
                                'must be an integer >= 1')
        self._pending = 0
        self._lock = threading.Lock()
        self._solvers = ThreadPoolExecutor(solver_processes, thread_name_prefix='plan')
        self._processes = SolverPool(solver_processes)

        group = ReentrantCallbackGroup()
        self.create_service(PlanTrajectory, 'plan_trajectory', self._on_service,
                            qos_profile=REQUEST_QUEUE, callback_group=group)
        self._action = ActionServer(
            self, PlanTrajectoryAction, 'plan_trajectory', execute_callback=self._on_goal,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal: CancelResponse.ACCEPT, callback_group=group,
            goal_service_qos_profile=REQUEST_QUEUE, result_service_qos_profile=REQUEST_QUEUE,
            cancel_service_qos_profile=REQUEST_QUEUE)
        self.create_service(PlanBasePlacement, 'plan_base_placement', self._on_base_placement,
                            qos_profile=REQUEST_QUEUE, callback_group=group)
        self.get_logger().info(f'serving plan_trajectory and plan_base_placement for robots '
                               f'{sorted(self.robots)}')

    def destroy_node(self):
        self._action.destroy()
        self._solvers.shutdown(wait=False, cancel_futures=True)
        self._processes.close()
        return super().destroy_node()

    # --- requests ------------------------------------------------------------------------

    async def _answer(self, problem_msg, feedback=None, cancel=None):
        """``solve`` on a solver thread, or BUSY when ``max_pending_requests`` are planned
        or waiting already; never raises."""
        with self._lock:
            if self._pending >= self.max_pending:
                return (False, ErrorCode.BUSY,
                        f'{self._pending} requests pending (max_pending_requests); retry later',
                        TrajectoryPlan())
            self._pending += 1
        try:
            return await runtime.in_thread(self, self.solve, problem_msg, feedback, cancel,
                                           start=self._solvers.submit)
        except Exception as error:  # e.g. the solver threads shut down with the node
            self.get_logger().error(f'plan_trajectory failed: {error!r}')
            return False, ErrorCode.INTERNAL, f'internal error: {error!r}', TrajectoryPlan()
        finally:
            with self._lock:
                self._pending -= 1

    def solve(self, problem_msg, feedback=None, cancel=None):
        """(success, error code, message, TrajectoryPlan) of one request; never raises."""
        try:
            if cancel is not None and cancel():     # canceled while it waited
                return False, ErrorCode.CANCELED, 'canceled', TrajectoryPlan()
            request = conversions.plan_request_from_msg(problem_msg, self.robots, self.defaults)
            result = self._processes.plan(request.problem, initial=request.initial,
                                          feedback=feedback, cancel=cancel)
            if result.trajectory is not None:    # a free duration's samples
                conversions.check_output_samples(result.duration, request.sample_period_s)
            report = comparison.compare(request.problem, result) \
                if request.with_baseline and result.trajectory is not None else None
            slope = math.nan
            if request.with_duration_slope and result.success:
                slope = sensitivity.duration_slope(
                    resolution.solved_problem(request.problem, result), result.decision).slope
            code = conversions.STATUS_CODES[result.status]
            message = result.message if result.success else \
                f'{result.status.value}: {result.message}'
            return (result.success, code, message,
                    conversions.plan_to_msg(result, request.sample_period_s, report, slope))
        except EnergyPlannerError as error:
            return False, conversions.error_code(error), str(error), TrajectoryPlan()
        except Exception as error:  # a bug must not take the node down
            self.get_logger().error(f'plan_trajectory failed: {error!r}')
            return False, ErrorCode.INTERNAL, f'internal error: {error!r}', TrajectoryPlan()

    def place(self, request, response):
        """A PlanBasePlacement response (``base_placement.place_base``); never raises."""
        try:
            problem, sample_period = conversions.base_placement_from_msg(
                request, self.robots, self.defaults)
            result = place_base(problem)
            conversions.base_placement_to_msg(result, response, sample_period)
            code = conversions.STATUS_CODES[result.status]
            message = result.message if result.success else \
                f'{result.status.value}: {result.message}'
            response.success, response.message = result.success, message
        except EnergyPlannerError as error:
            code, response.success, response.message = \
                conversions.error_code(error), False, str(error)
        except Exception as error:  # a bug must not take the node down
            self.get_logger().error(f'plan_base_placement failed: {error!r}')
            code, response.success = ErrorCode.INTERNAL, False
            response.message = f'internal error: {error!r}'
        response.error_code = ErrorCode(value=code)
        return response

    async def _on_base_placement(self, request, response):
        with self._lock:
            if self._pending >= self.max_pending:
                response.success, response.error_code = False, ErrorCode(value=ErrorCode.BUSY)
                response.message = (f'{self._pending} requests pending '
                                    f'(max_pending_requests); retry later')
                return response
            self._pending += 1
        try:
            response = await runtime.in_thread(self, self.place, request, response,
                                               start=self._solvers.submit)
        except Exception as error:  # e.g. the solver threads shut down with the node
            response.success, response.error_code = False, ErrorCode(value=ErrorCode.INTERNAL)
            response.message = f'internal error: {error!r}'
        finally:
            with self._lock:
                self._pending -= 1
        if response.success:
            self.get_logger().info(f'base placement: cost {response.start_cost:.6g} -> '
                                   f'{response.cost:.6g} in {response.solve_time_s:.1f} s')
        else:
            self.get_logger().warning(f'base placement: error {response.error_code.value}: '
                                      f'{response.message}')
        return response

    def _log(self, kind, success, code, message, plan_msg):
        if success:
            self.get_logger().info(
                f'{kind}: cost {plan_msg.cost:.6g}, duration {plan_msg.duration_s:.4g} s, '
                f'{plan_msg.solve_time_s * 1e3:.1f} ms')
        else:
            self.get_logger().warning(f'{kind}: error {code}: {message}')

    async def _on_service(self, request, response):
        success, code, message, plan_msg = await self._answer(request.problem)
        self._log('service', success, code, message, plan_msg)
        response.success, response.message, response.plan = success, message, plan_msg
        response.error_code = ErrorCode(value=code)
        return response

    async def _on_goal(self, goal_handle):
        last = [0.0]

        def feedback(progress):
            now = time.monotonic()
            if now - last[0] >= FEEDBACK_PERIOD_S:
                last[0] = now
                goal_handle.publish_feedback(PlanTrajectoryAction.Feedback(
                    iteration=progress.iteration, cost=float(progress.cost),
                    max_violation=float(progress.max_violation),
                    elapsed_s=float(progress.elapsed_s)))

        success, code, message, plan_msg = await self._answer(
            goal_handle.request.problem, feedback=feedback,
            cancel=lambda: goal_handle.is_cancel_requested)
        self._log('action', success, code, message, plan_msg)
        result = PlanTrajectoryAction.Result(success=success, message=message, plan=plan_msg,
                                             error_code=ErrorCode(value=code))
        if goal_handle.is_cancel_requested:
            result.success = False
            result.error_code = ErrorCode(value=ErrorCode.CANCELED)
            goal_handle.canceled()
        elif success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result


def main(args=None):
    runtime.main(TrajectoryServiceNode, 'trajectory_service', args)


if __name__ == '__main__':
    main()
