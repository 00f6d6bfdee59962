"""The one place that knows both the ROS messages and the core's types.

Message → core conversions validate as they go and raise the core's errors with the
field path of the message (``problem.waypoints[1].positions``); core → message
conversions never fail.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pinocchio as pin
from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from energy_planner_msgs.action import BuildCostModel
from energy_planner_msgs.msg import ArrivalError as ArrivalErrorMsg
from energy_planner_msgs.msg import ObjectArrival as ObjectArrivalMsg
from energy_planner_msgs.msg import Schedule as ScheduleMsg
from energy_planner_msgs.msg import ScheduledTask as ScheduledTaskMsg
from energy_planner_msgs.msg import (BaselineReport, ConstraintReport, CostModel as CostModelMsg,
                                     ErrorCode, Obstacle as ObstacleMsg, Payload as PayloadMsg,
                                     TrajectoryPlan, Waypoint as WaypointMsg)
from energy_planner_msgs.msg import PlanOptions as PlanOptionsMsg
from energy_planner_msgs.msg import TrajectoryProblem as ProblemMsg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from energy_planner.cell import Cell, ObjectArrival
from energy_planner.errors import (EnergyPlannerError, InfeasibleError, InvalidRequestError,
                                   UnknownRobotError)
from energy_planner.geometry import BOX, CYLINDER, Capsule, CollisionModel, Obstacle
from energy_planner.robot import Payload, Robot
from energy_planner.scheduling.build import Solve
from energy_planner.scheduling.cell_plan import CellSchedule
from energy_planner.scheduling.cost_model import CostModel, CostSample, ModelForm
from energy_planner.scheduling.planning import Motion
from energy_planner.trajectory import evaluate, ik
from energy_planner.trajectory.base_placement import (BasePlacementProblem,
                                                      BasePlacementResult, PlacementOptions)
from energy_planner.trajectory.base_placement import Motion as BaseMotion
from energy_planner.trajectory.comparison import BaselineComparison
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.problem import (Duration, SolverOptions, TaskSpaceWaypoint,
                                               TrajectoryProblem, Waypoint, resolve_task_space)
from energy_planner.trajectory.result import PlanResult, Status

OBJECTIVES = {
    ProblemMsg.EFFORT: Objective.EFFORT,
    ProblemMsg.ENERGY_LOSS: Objective.ENERGY_LOSS,
    ProblemMsg.ENERGY_LOSS_SHARED_BUS: Objective.ENERGY_LOSS_SHARED_BUS,
    ProblemMsg.TIME: Objective.TIME,
}
OBJECTIVE_CODES = {objective: code for code, objective in OBJECTIVES.items()}

STATUS_CODES = {
    Status.SUCCESS: ErrorCode.SUCCESS,
    Status.INFEASIBLE: ErrorCode.INFEASIBLE,
    Status.TIMEOUT: ErrorCode.TIMEOUT,
    Status.NOT_CONVERGED: ErrorCode.NOT_CONVERGED,
    Status.CANCELED: ErrorCode.CANCELED,
}

# Above this many output samples a request is refused rather than building a huge message.
MAX_OUTPUT_SAMPLES = 200_000


def error_code(error: Exception) -> int:
    """The ErrorCode value of a core error (INTERNAL for anything unexpected)."""
    if isinstance(error, UnknownRobotError):
        return ErrorCode.UNKNOWN_ROBOT
    if isinstance(error, InfeasibleError):
        return ErrorCode.INFEASIBLE
    if isinstance(error, InvalidRequestError):
        return ErrorCode.INVALID_REQUEST
    return ErrorCode.INTERNAL


@dataclass(frozen=True)
class PlanRequest:
    """A planning request in core terms, with the node-level output settings.

    Attributes:
        initial: Decision vectors to start from (a warm start; None in the list: the
            default guess, solved cold), or None.
    """

    problem: TrajectoryProblem
    sample_period_s: float
    with_baseline: bool
    with_duration_slope: bool = False
    initial: list | None = None


@dataclass(frozen=True)
class RequestDefaults:
    """What a zero option in a request stands for (the node's parameters)."""

    options: SolverOptions = SolverOptions()
    sample_period_s: float = 0.01


@contextlib.contextmanager
def _prefixed(prefix: str):
    """Re-raise core errors with the message path ``prefix`` in front of their field."""
    try:
        yield
    except EnergyPlannerError as error:
        if error.field.startswith(prefix):
            raise
        raise type(error)(f'{prefix}.{error.field}' if error.field else prefix,
                          error.reason) from None


def plan_request_from_msg(msg: ProblemMsg, robots: Mapping[str, Robot],
                          defaults: RequestDefaults, prefix: str = 'problem') -> PlanRequest:
    """Validate a TrajectoryProblem message and build the core problem.

    Raises:
        UnknownRobotError, InvalidRequestError, InfeasibleError (an unreachable pose),
        each naming the message field.
    """
    with _prefixed(prefix):
        robot = robots.get(msg.robot_id)
        if robot is None:
            raise UnknownRobotError('robot_id', f'{msg.robot_id!r} is not loaded; loaded: '
                                                f'{sorted(robots)}')
        if msg.objective not in OBJECTIVES:
            raise InvalidRequestError('objective', f'unknown objective {msg.objective}')
        obstacles = obstacles_from_msg(msg.obstacles)
        robot = with_payload_shape(robot.with_payload(payload_from_msg(msg.payload)),
                                   msg.payload, obstacles)
        waypoints = [waypoint_from_msg(wp, robot, f'waypoints[{i}]')
                     for i, wp in enumerate(msg.waypoints)]
        waypoints = resolve_task_space(robot, waypoints)
        options, sample_period = _options_from_msg(msg.options, defaults)
        problem = TrajectoryProblem(robot, tuple(waypoints), OBJECTIVES[msg.objective],
                                    duration_from_msg(msg), options, obstacles)
        if problem.duration.value is not None:
            check_output_samples(problem.duration.value, sample_period, '')
        initial = _warm_start_from_msg(msg.options, problem)
        return PlanRequest(problem, sample_period, not msg.options.skip_baseline,
                           msg.options.compute_duration_slope and
                           problem.duration.value is not None, initial)


def check_output_samples(duration_s: float, sample_period_s: float,
                         prefix: str = 'problem') -> None:
    """Raises InvalidRequestError naming ``options.sample_period_s`` if a trajectory of
    ``duration_s`` would have more than MAX_OUTPUT_SAMPLES output samples (for a free
    duration only the plan knows; its caller checks then)."""
    if duration_s / sample_period_s > MAX_OUTPUT_SAMPLES:
        raise InvalidRequestError(f'{prefix}.options.sample_period_s'.lstrip('.'),
                                  f'gives more than {MAX_OUTPUT_SAMPLES} output samples for '
                                  f'a duration of {duration_s:.6g} s')


def _warm_start_from_msg(options, problem: TrajectoryProblem):
    """[warm start, None: the default guess solved cold], or None without a warm start."""
    coordinates = np.asarray(options.warm_start_spline_coordinates, dtype=float)
    if coordinates.size == 0:
        return None
    field = 'options.warm_start_spline_coordinates'
    durations = np.asarray(options.warm_start_sector_durations_s, dtype=float)
    rows = options.warm_start_interior_control_points + 6
    dof, sectors = problem.robot.dof, problem.n_sectors
    if durations.shape != (sectors,) or not np.all(np.isfinite(durations)) or \
            np.any(durations <= 0):
        raise InvalidRequestError('options.warm_start_sector_durations_s',
                                  f'needs {sectors} positive durations')
    if coordinates.size != sectors * rows * dof or not np.all(np.isfinite(coordinates)):
        raise InvalidRequestError(field, f'needs {sectors} x {rows} x {dof} finite values')
    reduced = list(coordinates.reshape(sectors, rows, dof))
    return [problem.layout.warm_start(reduced, durations), None]


def payload_from_msg(msg: PayloadMsg) -> Payload | None:
    inertia = np.array([[msg.ixx, msg.ixy, msg.ixz],
                        [msg.ixy, msg.iyy, msg.iyz],
                        [msg.ixz, msg.iyz, msg.izz]])
    com = [msg.center_of_mass.x, msg.center_of_mass.y, msg.center_of_mass.z]
    with _prefixed('payload'):
        payload = Payload(msg.mass, com, inertia)
    return None if payload.is_empty else payload


def with_payload_shape(robot: Robot, msg: PayloadMsg, obstacles) -> Robot:
    """``robot`` with the payload capsule of ``msg`` in its collision model (none for a
    zero radius, or a robot without a collision model).

    Raises:
        InvalidRequestError: naming ``payload.radius``, ``.a``, ``.b`` or ``.touches[i]``.
    """
    if not math.isfinite(msg.radius) or msg.radius < 0.0:
        raise InvalidRequestError('payload.radius', f'must be finite and >= 0, got '
                                                    f'{msg.radius!r}')
    ends = []
    for name in ('a', 'b'):
        point = getattr(msg, name)
        ends.append(np.array([point.x, point.y, point.z]))
        if not np.all(np.isfinite(ends[-1])):
            raise InvalidRequestError(f'payload.{name}', 'must be finite')
    names = {o.name for o in obstacles}
    for i, name in enumerate(msg.touches):
        if name not in names:
            raise InvalidRequestError(f'payload.touches[{i}]',
                                      f'no obstacle {name!r} in the problem\'s obstacles')
    if msg.radius == 0.0 or robot.collision is None:
        return robot
    return robot.with_collision(robot.collision.with_payload(
        Capsule('payload', robot.tool_frame, *ends, float(msg.radius)), tuple(msg.touches)))


def payload_to_msg(payload: Payload | None, shape: CollisionModel | None = None) -> PayloadMsg:
    """The payload message of ``payload``, with the payload capsule of ``shape`` (a
    collision model) where it has one."""
    msg = PayloadMsg()
    if shape is not None and shape.payload is not None:
        capsule = shape.payload
        msg.radius = float(capsule.radius)
        msg.a.x, msg.a.y, msg.a.z = map(float, capsule.a)
        msg.b.x, msg.b.y, msg.b.z = map(float, capsule.b)
        msg.touches = list(shape.payload_contacts)
    if payload is not None:
        msg.mass = float(payload.mass)
        msg.center_of_mass.x, msg.center_of_mass.y, msg.center_of_mass.z = \
            map(float, payload.center_of_mass)
        i = payload.inertia
        msg.ixx, msg.ixy, msg.ixz = float(i[0, 0]), float(i[0, 1]), float(i[0, 2])
        msg.iyy, msg.iyz, msg.izz = float(i[1, 1]), float(i[1, 2]), float(i[2, 2])
    return msg


def _joint_values(values, robot: Robot, field: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return np.zeros(robot.dof)
    if values.shape != (robot.dof,):
        raise InvalidRequestError(field, f'has {values.size} values, the robot has '
                                         f'{robot.dof} joints')
    return values


def waypoint_from_msg(msg: WaypointMsg, robot: Robot, field: str):
    """A core Waypoint or TaskSpaceWaypoint (resolved later by IK)."""
    time = float(msg.time_s) if msg.time_given else None
    if msg.space == WaypointMsg.JOINT_SPACE:
        positions = np.asarray(msg.positions, dtype=float)
        if not msg.position_free and positions.size == 0:
            raise InvalidRequestError(f'{field}.positions', 'is empty (a joint-space '
                                      'waypoint needs its positions unless position_free)')
        if positions.size:
            # Checked here, under the message's name: they also seed the IK of a
            # neighbouring task-space waypoint, before the core would check them.
            positions = robot.check_configuration(positions, f'{field}.positions')
        if msg.position_free:
            position, guess = None, (positions if positions.size else None)
        else:
            position, guess = positions, None
        velocity = None if msg.velocity_free else \
            _joint_values(msg.velocities, robot, f'{field}.velocities')
        acceleration = None if msg.acceleration_free else \
            _joint_values(msg.accelerations, robot, f'{field}.accelerations')
        return Waypoint(position, velocity, acceleration, time, guess)
    if msg.space == WaypointMsg.TASK_SPACE:
        if msg.position_free:
            raise InvalidRequestError(f'{field}.position_free',
                                      'a task-space waypoint is its pose; it cannot be free')
        if len(msg.positions) or len(msg.velocities) or len(msg.accelerations):
            raise InvalidRequestError(f'{field}.positions',
                                      'joint values given for a task-space waypoint')
        p, o = msg.pose.position, msg.pose.orientation
        pose = ik.pose_from_position_quaternion([p.x, p.y, p.z], [o.x, o.y, o.z, o.w],
                                                field=f'{field}.pose')
        twist = None if msg.velocity_free else np.array(
            [msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z,
             msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z])
        accel = None if msg.acceleration_free else np.array(
            [msg.accel.linear.x, msg.accel.linear.y, msg.accel.linear.z,
             msg.accel.angular.x, msg.accel.angular.y, msg.accel.angular.z])
        for name, value in (('twist', twist), ('accel', accel)):
            if value is not None and not np.all(np.isfinite(value)):
                raise InvalidRequestError(f'{field}.{name}', 'contains NaN or inf')
        return TaskSpaceWaypoint(pose, twist, accel, time)
    raise InvalidRequestError(f'{field}.space', f'unknown space {msg.space}')


_SHAPES = {ObstacleMsg.BOX: (BOX, 3), ObstacleMsg.CYLINDER: (CYLINDER, 2)}


def obstacles_from_msg(msgs) -> tuple[Obstacle, ...]:
    """Obstacle messages as core obstacles (world frame).

    Raises:
        InvalidRequestError: naming ``obstacles[i]`` and the field.
    """
    out = []
    for i, msg in enumerate(msgs):
        field = f'obstacles[{i}]'
        if msg.shape not in _SHAPES:
            raise InvalidRequestError(f'{field}.shape', f'unknown shape {msg.shape}')
        kind, n = _SHAPES[msg.shape]
        size = np.asarray(msg.dimensions, dtype=float)
        if size.shape != (n,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise InvalidRequestError(f'{field}.dimensions',
                                      f'a {kind} takes {n} finite sizes > 0, got {list(size)}')
        p, o = msg.pose.position, msg.pose.orientation
        pose = ik.pose_from_position_quaternion([p.x, p.y, p.z], [o.x, o.y, o.z, o.w],
                                                field=f'{field}.pose')
        out.append(Obstacle(msg.name or f'obstacle{i}', kind, pose, tuple(size.tolist())))
    return tuple(out)


def obstacle_to_msg(obstacle: Obstacle) -> ObstacleMsg:
    msg = ObstacleMsg(name=obstacle.name, dimensions=[float(v) for v in obstacle.size])
    msg.shape = ObstacleMsg.BOX if obstacle.kind == BOX else ObstacleMsg.CYLINDER
    x, y, z, w = pin.Quaternion(obstacle.pose.rotation).coeffs()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = \
        (float(v) for v in obstacle.pose.translation)
    msg.pose.orientation.x, msg.pose.orientation.y = float(x), float(y)
    msg.pose.orientation.z, msg.pose.orientation.w = float(z), float(w)
    return msg


def duration_from_msg(msg: ProblemMsg) -> Duration:
    if msg.duration_mode == ProblemMsg.DURATION_GIVEN:
        return Duration.given(_positive(msg.duration_s, 'duration_s'))
    if msg.duration_mode == ProblemMsg.DURATION_FREE:
        return Duration.free()
    if msg.duration_mode == ProblemMsg.DURATION_BOUNDED:
        return Duration.bounded(_positive(msg.duration_min_s, 'duration_min_s'),
                                _positive(msg.duration_max_s, 'duration_max_s'))
    raise InvalidRequestError('duration_mode', f'unknown duration mode {msg.duration_mode}')


def _positive(value: float, field: str) -> float:
    if not math.isfinite(value) or value <= 0:
        raise InvalidRequestError(field, f'must be finite and > 0, got {value}')
    return float(value)


def _options_from_msg(msg, defaults: RequestDefaults) -> tuple[SolverOptions, float]:
    base = defaults.options
    for field in ('sample_period_s', 'time_budget_s', 'collision_margin_m',
                  'refinement_tolerance', 'smoothing_w'):
        value = getattr(msg, field)
        if not math.isfinite(value) or value < 0:
            raise InvalidRequestError(f'options.{field}', f'must be finite and >= 0, got {value}')
    if msg.collisions not in _COLLISIONS:
        raise InvalidRequestError('options.collisions', f'unknown value {msg.collisions}')
    interior = msg.interior_control_points or base.interior_control_points
    with _prefixed('options'):
        options = dataclasses.replace(
            base,
            interior_control_points=interior,
            quadrature_points=msg.quadrature_points or base.quadrature_points,
            hull_refinement=msg.hull_refinement or base.hull_refinement,
            max_interior_control_points=_refinement(msg.max_interior_control_points,
                                                    base.max_interior_control_points,
                                                    interior),
            refinement_tolerance=msg.refinement_tolerance or base.refinement_tolerance,
            starts=msg.starts or base.starts,
            solver=msg.solver or base.solver,
            knot_placement=msg.knot_placement or base.knot_placement,
            smoothing_w=msg.smoothing_w or None,      # 0: the objective's own ε
            time_budget_s=msg.time_budget_s or base.time_budget_s,
            check_collisions=_COLLISIONS[msg.collisions]
            if msg.collisions != PlanOptionsMsg.COLLISIONS_DEFAULT else base.check_collisions,
            collision_margin_m=msg.collision_margin_m or base.collision_margin_m)
    return options, msg.sample_period_s or defaults.sample_period_s


_COLLISIONS = {PlanOptionsMsg.COLLISIONS_DEFAULT: None, PlanOptionsMsg.COLLISIONS_ON: True,
               PlanOptionsMsg.COLLISIONS_OFF: False}


def _refinement(requested: int, default: int, interior: int) -> int:
    """``SolverOptions.max_interior_control_points`` of a request with ``interior``
    control points: the message's ``requested`` (0: the node's ``default``), 0 (none)
    where that is ``interior`` itself, or where the default does not exceed it (the
    default refines plans up to a resolution this one already has). A value below
    ``interior`` that the message gives is left for ``SolverOptions`` to refuse."""
    if requested == 0:
        return default if default > interior else 0
    return 0 if requested == interior else requested


def problem_to_msg(problem: TrajectoryProblem, robot_id: str | None = None) -> ProblemMsg:
    """A joint-space TrajectoryProblem message of a core problem (for clients and tests).

    The service plans for its own model of the robot, standing at the origin and without
    a cell: the message's obstacles are the problem's and those of the robot's cell
    (``CollisionModel.obstacles``), relative to the robot's base."""
    msg = ProblemMsg()
    msg.robot_id = robot_id or problem.robot.robot_id
    msg.objective = OBJECTIVE_CODES[problem.objective]
    duration = problem.duration
    if duration.value is not None:
        msg.duration_mode, msg.duration_s = ProblemMsg.DURATION_GIVEN, float(duration.value)
    elif duration.minimum is None and duration.maximum is None:
        msg.duration_mode = ProblemMsg.DURATION_FREE
    else:
        msg.duration_mode = ProblemMsg.DURATION_BOUNDED
        msg.duration_min_s = float(duration.minimum or 0.0)
        msg.duration_max_s = float(duration.maximum or 0.0)
    msg.payload = payload_to_msg(problem.robot.payload, problem.robot.collision)
    for wp in problem.waypoints:
        w = WaypointMsg(space=WaypointMsg.JOINT_SPACE)
        w.position_free = wp.position is None
        position = wp.position if wp.position is not None else wp.position_guess
        w.positions = [] if position is None else [float(v) for v in position]
        w.velocity_free = wp.velocity is None
        w.velocities = [] if wp.velocity is None else [float(v) for v in wp.velocity]
        w.acceleration_free = wp.acceleration is None
        w.accelerations = [] if wp.acceleration is None else [float(v) for v in wp.acceleration]
        w.time_given = wp.time is not None
        w.time_s = float(wp.time or 0.0)
        msg.waypoints.append(w)
    _write_plan_options(msg.options, problem.options)
    msg.options.time_budget_s = float(problem.options.time_budget_s)
    robot = problem.robot
    to_base = robot.base_pose.inverse()
    cell = robot.collision.obstacles if robot.collision is not None else ()
    msg.obstacles = [obstacle_to_msg(dataclasses.replace(o, pose=to_base * o.pose))
                     for o in tuple(cell) + tuple(problem.obstacles)]
    return msg


def _write_plan_options(msg: PlanOptionsMsg, options: SolverOptions) -> None:
    """Write the options that shape a plan (those of ``scheduling.task.cache_key``)
    into ``msg``, none left at 0 for a receiving node's default (a smoothing ε of 0 is
    the objective's own, as in ``SolverOptions``)."""
    msg.interior_control_points = options.interior_control_points
    msg.quadrature_points = options.quadrature_points
    msg.hull_refinement = options.hull_refinement
    # No refinement as the message says it (0 there is the node's default).
    msg.max_interior_control_points = options.max_interior_control_points or \
        options.interior_control_points
    msg.refinement_tolerance = float(options.refinement_tolerance)
    msg.starts = options.starts
    msg.solver = options.solver
    msg.knot_placement = options.knot_placement
    msg.smoothing_w = float(options.smoothing_w or 0.0)
    msg.collisions = PlanOptionsMsg.COLLISIONS_ON if options.check_collisions else \
        PlanOptionsMsg.COLLISIONS_OFF
    msg.collision_margin_m = float(options.collision_margin_m)


def with_plan_options(msg: ProblemMsg, options: SolverOptions) -> ProblemMsg:
    """A copy of the problem message ``msg`` with the plan-shaping ``options`` written
    out (``_write_plan_options``): the cost_model node keys a model by the options it
    read the goal with, its own defaults for the zeros, and sends its workers this, so
    that they plan what the key says whatever their own defaults."""
    out = copy.deepcopy(msg)
    _write_plan_options(out.options, options)
    return out


def duration_msg(seconds: float) -> DurationMsg:
    nanoseconds = int(round(seconds * 1e9))
    return DurationMsg(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def joint_trajectory_msg(robot: Robot, samples: evaluate.SampledTrajectory,
                         tau: np.ndarray) -> JointTrajectory:
    """JointTrajectory with positions, velocities, accelerations and effort = τ."""
    msg = JointTrajectory()
    msg.joint_names = list(robot.joint_names)
    for k, t in enumerate(samples.t):
        msg.points.append(JointTrajectoryPoint(
            positions=samples.q[k].tolist(), velocities=samples.qd[k].tolist(),
            accelerations=samples.qdd[k].tolist(), effort=tau[k].tolist(),
            time_from_start=duration_msg(float(t))))
    return msg


def plan_to_msg(result: PlanResult, sample_period_s: float,
                comparison: BaselineComparison | None,
                duration_slope: float = math.nan) -> TrajectoryPlan:
    msg = TrajectoryPlan()
    msg.duration_slope = float(duration_slope)
    msg.objective = OBJECTIVE_CODES[result.objective]
    msg.solve_time_s = float(result.solve_time_s)
    msg.iterations = int(result.iterations)
    msg.termination = result.termination
    msg.start = result.start
    msg.cost = float(result.cost)
    msg.duration_s = float(result.duration)
    if result.trajectory is not None:
        trajectory = result.trajectory
        samples = trajectory.sample(evaluate.periodic_grid(trajectory.duration, sample_period_s))
        tau = evaluate.joint_torques(result.robot, samples.q, samples.qd, samples.qdd)
        msg.trajectory = joint_trajectory_msg(result.robot, samples, tau)
        msg.waypoint_times_s = trajectory.waypoint_times.tolist()
        msg.interior_control_points = trajectory.spline.n_interior
        msg.spline_coordinates = np.concatenate([z.ravel() for z in trajectory.reduced]).tolist()
        msg.knots = trajectory.spline.knots.tolist()
        msg.sector_durations_s = trajectory.durations.tolist()
    if result.limits is not None:
        msg.constraints = ConstraintReport(
            max_torque_ratio=float(result.limits.torque),
            max_velocity_ratio=float(result.limits.velocity),
            max_acceleration_ratio=float(result.limits.acceleration),
            max_position_ratio=float(result.limits.position),
            max_boundary_error=float(result.boundary_error),
            min_clearance_m=float(result.clearance.distance) if result.clearance is not None
            else math.nan)
    if comparison is not None:
        msg.baseline = BaselineReport(
            available=comparison.available, message=comparison.message,
            time_optimal_duration_s=float(comparison.time_optimal_duration_s),
            time_optimal_cost=float(comparison.time_optimal_cost),
            equal_duration_cost=float(comparison.equal_duration_cost),
            max_torque_ratio=float(comparison.time_optimal_torque_ratio))
    return msg


def samples_from_joint_trajectory(msg: JointTrajectory) -> tuple[evaluate.SampledTrajectory,
                                                                  np.ndarray]:
    """The samples and torques (effort) of a JointTrajectory with all four fields."""
    t = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
    q, qd, qdd, tau = (np.array([getattr(p, name) for p in msg.points], dtype=float)
                       for name in ('positions', 'velocities', 'accelerations', 'effort'))
    return evaluate.SampledTrajectory(t, q, qd, qdd), tau


FORM_CODES = {ModelForm.EFFORT: CostModelMsg.EFFORT_FORM,
              ModelForm.ENERGY_LOSS: CostModelMsg.ENERGY_LOSS_FORM}


def cost_model_to_msg(model: CostModel, *, robot_id: str, task_id: str, key: str,
                      objective: Objective, built_at_ns: int) -> CostModelMsg:
    msg = CostModelMsg(robot_id=robot_id, task_id=task_id, key=key,
                       objective=OBJECTIVE_CODES[objective], form=FORM_CODES[model.form])
    msg.coefficients = [float(c) for c in model.coefficients]
    msg.t_min_s, msg.t_opt_s, msg.t_max_s = model.t_min_s, model.t_opt_s, model.t_max_s
    msg.sample_times_s = [s.time_s for s in model.samples]
    msg.sample_costs = [s.cost for s in model.samples]
    msg.sample_slopes = [s.slope for s in model.samples]
    msg.max_relative_error = float(model.max_relative_error)
    msg.built_at.sec, msg.built_at.nanosec = divmod(int(built_at_ns), 1_000_000_000)
    return msg


def cost_model_from_msg(msg: CostModelMsg) -> CostModel:
    forms = {code: form for form, code in FORM_CODES.items()}
    if msg.form not in forms:
        raise InvalidRequestError('model.form', f'unknown form {msg.form}')
    samples = tuple(CostSample(float(t), float(c), float(d)) for t, c, d in
                    zip(msg.sample_times_s, msg.sample_costs, msg.sample_slopes))
    return CostModel(forms[msg.form], np.asarray(msg.coefficients, dtype=float), msg.t_min_s,
                     msg.t_opt_s, msg.t_max_s, samples, msg.max_relative_error)


def base_placement_from_msg(msg, robots: Mapping[str, Robot],
                            defaults: RequestDefaults) -> tuple[BasePlacementProblem, float]:
    """A PlanBasePlacement request as a core problem and the output sample period.

    Raises:
        UnknownRobotError, InvalidRequestError, each naming the request field.
    """
    robot = robots.get(msg.robot_id)
    if robot is None:
        raise UnknownRobotError('robot_id', f'{msg.robot_id!r} is not loaded; loaded: '
                                            f'{sorted(robots)}')
    objective = OBJECTIVES.get(msg.objective)
    if objective is None or objective is Objective.TIME:
        raise InvalidRequestError('objective', f'must be an energy objective, got '
                                               f'{msg.objective}')
    p, o = msg.base_pose.position, msg.base_pose.orientation
    start = ik.pose_from_position_quaternion([p.x, p.y, p.z], [o.x, o.y, o.z, o.w],
                                             field='base_pose')
    motions = []
    for i, motion in enumerate(msg.motions):
        with _prefixed(f'motions[{i}]'):
            waypoints = [waypoint_from_msg(wp, robot, f'waypoints[{j}]')
                         for j, wp in enumerate(motion.waypoints)]
            for j, wp in enumerate(waypoints):
                if not isinstance(wp, TaskSpaceWaypoint):
                    raise InvalidRequestError(f'waypoints[{j}].space', 'must be TASK_SPACE '
                                              '(tool poses fixed in the world)')
            motions.append(BaseMotion(tuple(waypoints), duration_from_msg(motion),
                                      payload_from_msg(motion.payload)))
    free = tuple(msg.free) or PlacementOptions.free
    if len(msg.lower) != len(msg.upper) or len(msg.lower) not in (0, len(free)):
        raise InvalidRequestError('lower', f'lower and upper need one value per free '
                                           f'coordinate ({len(free)}) or none')
    with _prefixed('options'):
        options, sample_period = _options_from_msg(msg.options, defaults)
    placement = dataclasses.replace(
        PlacementOptions(free=free, bounds={name: (lo, hi) for name, lo, hi
                                            in zip(free, msg.lower, msg.upper)}),
        **({'max_evaluations': int(msg.max_evaluations)} if msg.max_evaluations else {}),
        **({'time_budget_s': float(msg.time_budget_s)} if msg.time_budget_s else {}))
    problem = BasePlacementProblem(robot.with_base_pose(start), tuple(motions), objective,
                                   options, placement)
    return problem, sample_period


def base_placement_to_msg(result: BasePlacementResult, response, sample_period_s: float):
    """Fill a PlanBasePlacement response from a core result (not success, code, message)."""
    position, quaternion = result.pose.translation, pin.Quaternion(result.pose.rotation)
    response.base_pose.position.x, response.base_pose.position.y, \
        response.base_pose.position.z = (float(v) for v in position)
    response.base_pose.orientation.x, response.base_pose.orientation.y, \
        response.base_pose.orientation.z, response.base_pose.orientation.w = \
        (float(v) for v in (quaternion.x, quaternion.y, quaternion.z, quaternion.w))
    response.start_coordinates = [float(v) for v in result.start_coordinates]
    response.coordinates = [float(v) for v in result.coordinates]
    response.start_cost, response.cost = float(result.start_cost), float(result.cost)
    response.plans = [plan_to_msg(plan, sample_period_s, None) for plan in result.plans]
    response.evaluations = int(result.evaluations)
    response.solve_time_s = float(result.solve_time_s)
    return response


def plan_warm_start(plan: TrajectoryPlan) -> tuple:
    """What a neighbouring request needs to start from ``plan``: (k, spline coordinates,
    sector durations), for ``set_warm_start``."""
    return (plan.interior_control_points, list(plan.spline_coordinates),
            list(plan.sector_durations_s))


def set_warm_start(options: PlanOptionsMsg, warm_start: tuple | None) -> None:
    """Let a request start from an earlier plan's ``plan_warm_start`` (None: no warm
    start)."""
    if warm_start is not None:
        (options.warm_start_interior_control_points, options.warm_start_spline_coordinates,
         options.warm_start_sector_durations_s) = warm_start


# --- cost-model builds (cost_model node) ------------------------------------------------------

# A sample period longer than any trajectory: only its two ends are sampled.
ONE_SAMPLE_PERIOD_S = 1e9


def cost_model_task_from_msg(msg: ProblemMsg, robots: Mapping[str, Robot],
                             defaults: RequestDefaults, prefix: str) -> TrajectoryProblem:
    """The task of a cost model: the problem of ``msg`` with its duration ignored (a
    build chooses every duration itself).

    Raises:
        InvalidRequestError, UnknownRobotError, InfeasibleError: naming the field, under
            ``prefix``.
    """
    msg = copy.deepcopy(msg)
    msg.duration_mode = ProblemMsg.DURATION_FREE
    return plan_request_from_msg(msg, robots, defaults, prefix).problem


def build_solve_msg(task: ProblemMsg, objective: Objective, duration_s: float | None,
                    warm_start: tuple | None) -> ProblemMsg:
    """One solve of a cost-model build (``scheduling.build.TaskSolver``): the task's
    message for ``objective`` at ``duration_s`` (None: free), without the baseline, with
    dC*/dT where the duration is given, started from ``warm_start``
    (``plan_warm_start``). A build uses the cost, slope and spline of a solve, not its
    samples: two of them (also for a long T4, which would exceed the output-sample limit
    at the default period)."""
    msg = copy.deepcopy(task)
    msg.objective = OBJECTIVE_CODES[objective]
    if duration_s is None:
        msg.duration_mode, msg.duration_s = ProblemMsg.DURATION_FREE, 0.0
    else:
        msg.duration_mode, msg.duration_s = ProblemMsg.DURATION_GIVEN, float(duration_s)
    msg.options.skip_baseline = True
    msg.options.compute_duration_slope = duration_s is not None
    msg.options.sample_period_s = ONE_SAMPLE_PERIOD_S
    set_warm_start(msg.options, warm_start)
    return msg


def message_key(msg) -> str:
    """A digest of a message's fields, equal for messages of equal fields (the serialized
    bytes are not: their alignment padding is not zeroed). Floats by their exact repr."""
    def fields(value):
        if hasattr(value, 'get_fields_and_field_types'):
            return tuple((name, fields(getattr(value, name)))
                         for name in value.get_fields_and_field_types())
        if isinstance(value, (str, bytes, int, float, bool)):
            return value
        return tuple(fields(v) for v in value)           # sequences and arrays
    return hashlib.sha256(repr((type(msg).__name__, fields(msg))).encode()).hexdigest()


def solve_from_plan(plan: TrajectoryPlan) -> Solve:
    """The builder's view of a plan: duration, cost, slope, sector durations, warm start."""
    return Solve(plan.duration_s, plan.cost, plan.duration_slope,
                 tuple(plan.sector_durations_s), plan_warm_start(plan))


# --- the cell (scheduler node) ----------------------------------------------------------------

def cost_model_goal(problem: TrajectoryProblem, task_id: str) -> BuildCostModel.Goal:
    """The BuildCostModel goal of a cell task's cost model."""
    return BuildCostModel.Goal(task_id=task_id, problem=problem_to_msg(problem))


def task_plan_msg(problem: TrajectoryProblem, sample_period_s: float,
                  warm_start: tuple | None) -> ProblemMsg:
    """A cell task's PlanTrajectory problem: sampled at the cell's period, without the
    baseline (the cell report computes its own), started from ``warm_start``."""
    msg = problem_to_msg(problem)
    msg.options.sample_period_s = sample_period_s
    msg.options.skip_baseline = True
    set_warm_start(msg.options, warm_start)
    return msg


def motion_from_plan(plan: TrajectoryPlan) -> Motion:
    """The scheduler's motion of a plan: its samples and torques, cost, waypoint times and
    warm start."""
    samples, tau = samples_from_joint_trajectory(plan.trajectory)
    return Motion(samples, tau, plan.cost, list(plan.waypoint_times_s), plan_warm_start(plan))


def arrival_error_msg(sequence: int, object_id: str, code: int, field: str, message: str,
                      stamp: TimeMsg) -> ArrivalErrorMsg:
    """The ArrivalError of a refused arrival."""
    msg = ArrivalErrorMsg(sequence=sequence, object_id=object_id, field=field,
                          message=message)
    msg.header.stamp = stamp
    msg.error_code.value = code
    return msg


def seconds_from_time(stamp: TimeMsg) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def time_msg(seconds: float) -> TimeMsg:
    """Seconds as a ``builtin_interfaces/Time``, rounded to the nanosecond."""
    nanoseconds = int(round(seconds * 1e9))
    return TimeMsg(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def arrival_from_msg(msg: ObjectArrivalMsg, cell: Cell, now_s: float) -> ObjectArrival:
    """The core's arrival of ``msg`` (a mass of 0: the cell's object), checked by
    ``cell.check_arrival`` at cell time ``now_s``, and for what the core does not keep:
    ``reference_time.nanosec`` < 1e9, and ``position.z`` = 0 within the gripper's capture
    range (``pick_tolerance_m``), since the cell grasps every object at conveyor 1's
    grasp height.

    Raises:
        InvalidRequestError, InfeasibleError: naming the field of ``msg``.
    """
    nanosec = msg.reference_time.nanosec
    if nanosec >= 1_000_000_000:
        raise InvalidRequestError('reference_time.nanosec', f'must be < 1e9, got {nanosec}')
    z = msg.position.z
    if not math.isfinite(z):
        raise InvalidRequestError('position.z', f'must be finite, got {z}')
    if abs(z) > cell.pick_tolerance_m:
        raise InvalidRequestError('position.z', f'{z:.6g} m: the cell grasps every object at '
                                                f'the belt\'s grasp height, z = 0 within the '
                                                f'gripper\'s capture range '
                                                f'(pick_tolerance_m = '
                                                f'{cell.pick_tolerance_m:g} m)')
    arrival = ObjectArrival(msg.object_id, int(msg.sequence),
                            seconds_from_time(msg.reference_time),
                            (msg.position.x, msg.position.y), msg.mass or None)
    cell.check_arrival(arrival, now_s)
    return arrival


def arrival_to_msg(arrival: ObjectArrival, stamp: TimeMsg | None = None) -> ObjectArrivalMsg:
    """The ObjectArrival message of a core arrival, as a PLC bridge would send it (a mass
    of None: 0, the cell's object); ``arrival_from_msg`` inverts it."""
    msg = ObjectArrivalMsg(object_id=arrival.object_id, sequence=arrival.sequence,
                           reference_time=time_msg(arrival.reference_time),
                           mass=float(arrival.mass or 0.0))
    if stamp is not None:
        msg.header.stamp = stamp
    msg.position.x, msg.position.y = (float(v) for v in arrival.position)
    return msg


def schedule_to_msg(result: CellSchedule, cell: Cell, now_s: float) -> ScheduleMsg:
    """The Schedule message of ``result`` at cell time ``now_s``: a task is DONE once it
    finished, STARTED once it began; each robot's timeline is stamped with its absolute
    start, its points relative to it."""
    msg = ScheduleMsg()
    msg.header.stamp = time_msg(now_s)
    msg.objective = OBJECTIVE_CODES[result.objective]
    for task in result.tasks:
        status = ScheduledTaskMsg.SCHEDULED
        if task.finish_s <= now_s:
            status = ScheduledTaskMsg.DONE
        elif task.start_s <= now_s:
            status = ScheduledTaskMsg.STARTED
        msg.tasks.append(ScheduledTaskMsg(
            object_id=task.object_id, sequence=task.arrival.sequence,
            robot_id=cell.robots[task.robot].name, status=status,
            start=time_msg(task.start_s), finish=time_msg(task.finish_s),
            pick_time=time_msg(task.pick_time_s),
            execution_time_s=task.duration_s, predicted_energy=task.predicted_energy,
            realized_energy=task.realized_energy))
    for dropped in result.unscheduled:
        msg.tasks.append(ScheduledTaskMsg(object_id=dropped.arrival.object_id,
                                          sequence=dropped.arrival.sequence,
                                          status=ScheduledTaskMsg.UNSCHEDULABLE,
                                          reason=dropped.reason))
    for r in cell.robots:
        timeline = result.timelines.get(r.name)
        if timeline is None:
            continue
        samples = timeline.samples
        relative = evaluate.SampledTrajectory(samples.t - samples.t[0], samples.q, samples.qd,
                                              samples.qdd)
        trajectory = joint_trajectory_msg(r.robot, relative, timeline.torques)
        trajectory.header.stamp = time_msg(float(samples.t[0]))
        msg.robot_ids.append(r.name)
        msg.timelines.append(trajectory)
    msg.predicted_energy = result.predicted_energy
    msg.realized_energy = result.realized_energy
    msg.idle_energy = result.idle_energy
    msg.baseline_energy = result.baseline_energy
    msg.baseline_idle_energy = result.baseline_idle_energy
    msg.min_robot_clearance_m = min((c.distance for c in result.robot_clearance),
                                    default=math.inf)
    msg.conflicts = [f'{c.robots[0]} {c.pair[0]} and {c.robots[1]} {c.pair[1]}: '
                     f'{c.distance:.3f} m < margin {c.margin:.3f} m at {c.time:.2f} s'
                     for c in result.conflicts]
    msg.missing_sequences = list(result.missing_sequences)
    msg.duplicate_sequences = list(result.duplicate_sequences)
    return msg
