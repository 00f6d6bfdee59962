"""Base-link placement (thesis 3.5.3): where to mount the robot so that a task whose tool
poses are fixed in the world costs the least energy, for the same traveling time.

The base pose is a product of exponentials of six screws (thesis 3.5.3),

    T_base(θ) = e^{[s_x] x} e^{[s_y] y} e^{[s_z] z} e^{[s_yaw] yaw} e^{[s_pitch] pitch}
                e^{[s_roll] roll}  =  Trans(x, y, z) · Rz(yaw) Ry(pitch) Rx(roll),

θ = (x, y, z, roll, pitch, yaw) in the world frame; which coordinates are free, and the
box on their displacement from the start pose, are options (default: a floor-mounted
robot with x, y and yaw free, z and the tilt fixed). The tool pose of a waypoint is
T_ee(θ, q) = T_base(θ) T_robot(q) = 𝒯 (fixed), so its joint position moves with the base:

    J_θ dθ + J_q dq = 0   →   dq/dθ = −J_q⁻¹ J_θ,

with the body Jacobians J_q (the tool frame's LOCAL Jacobian) and
J_θ = Ad(T_robot⁻¹) J_base (J_base's columns the body twists T_base⁻¹ ∂T_base/∂θ_i).
Waypoint velocities and accelerations are zero or free (thesis: zero at start and end),
so dq̇/dθ = dq̈/dθ = 0 for the given ones. The orientation turns gravity in the base
frame, g_b = R_baseᵀ g_world, ∂g_b/∂θ_i = −ω_i × g_b (ω_i the angular part of column i
of J_base): the thesis's ∂τ/∂V̇ ∂V̇/∂θ term.

The optimization is bilevel. For a base pose θ, every motion of the task is planned by
``optimizer.plan`` (joint waypoints by ``ik``); its optimal cost C*_m(θ) has, by the
envelope theorem, the gradient

    dC*_m/dθ = ∂L/∂θ = (∂J/∂p + λᵀ ∂c_A/∂p) ∂p/∂θ,     p = (q_0 … q_{W−1}, g_b),

with the multipliers λ of the binding rows c_A of the solution
(``sensitivity.lagrange_multipliers``) and the partial derivatives at fixed decision
vector (``TrajectoryOptimizer.parameter_jacobian``): no re-solve. SLSQP minimizes
Σ_m C*_m(θ) over the free coordinates within their box.

The IK branch is the one of the start pose: the joint waypoints at θ are followed from
θ₀ along the straight segment in steps of at most ``CONTINUATION_STEP``, each IK seeded
by the linear prediction q + dq/dθ Δθ. A base pose where a waypoint leaves the workspace,
the branch jumps (a singularity is crossed) or a plan fails is infeasible: the outer
solver backtracks from it; the result says why the last such pose was rejected.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import Mapping

import nlopt
import numpy as np
import pinocchio as pin

from energy_planner.errors import InfeasibleError, InvalidRequestError
from energy_planner.robot import Payload, Robot
from energy_planner.trajectory import ik, resolution
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import TrajectoryOptimizer, plan
from energy_planner.trajectory.problem import (Duration, SolverOptions, TaskSpaceWaypoint,
                                               TrajectoryProblem, Waypoint)
from energy_planner.trajectory.result import PlanResult, Status
from energy_planner.trajectory.sensitivity import lagrange_multipliers

log = logging.getLogger(__name__)

COORDINATES = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')
# Displacement bounds [m, rad] of the free coordinates unless given: small displacements,
# as in the thesis's Table 3.6.
DEFAULT_BOUNDS = {'x': (-0.3, 0.3), 'y': (-0.3, 0.3), 'z': (-0.1, 0.1),
                  'roll': (-0.1, 0.1), 'pitch': (-0.1, 0.1), 'yaw': (-0.5, 0.5)}
# The factors of T_base(θ) in product order: (index into θ, screw (v, ω)).
_FACTORS = ((0, (1, 0, 0, 0, 0, 0)), (1, (0, 1, 0, 0, 0, 0)), (2, (0, 0, 1, 0, 0, 0)),
            (5, (0, 0, 0, 0, 0, 1)), (4, (0, 0, 0, 0, 1, 0)), (3, (0, 0, 0, 1, 0, 0)))
# Largest step of the IK continuation from θ₀ [m or rad], and the largest deviation of a
# step's IK solution from its linear prediction [rad] before it counts as a branch jump.
CONTINUATION_STEP = 0.05
BRANCH_TOLERANCE = 0.1
IK_TOLERANCE = 1e-12
# Outer SLSQP: relative tolerance on Σ C*, and on the step in θ.
FTOL_REL = 1e-5
XTOL_ABS = 1e-5


@dataclass(frozen=True)
class Motion:
    """One motion of the task, with tool poses fixed in the world frame.

    Attributes:
        waypoints: ``TaskSpaceWaypoint``s whose ``pose`` is the tool pose in the world
            frame; ``twist`` and ``accel`` zero (at rest) or None (free): the base moves
            the joint positions only.
        duration: Of the motion; given keeps the traveling time (thesis 3.5.3).
        payload: Carried during this motion, or None.
    """

    waypoints: tuple
    duration: Duration
    payload: Payload | None = None


@dataclass(frozen=True)
class PlacementOptions:
    """Which base coordinates are free and how far they may move.

    Attributes:
        free: Names from ``COORDINATES``.
        bounds: name → (lower, upper) displacement from the start pose [m or rad],
            lower ≤ 0 ≤ upper; a free coordinate without an entry takes
            ``DEFAULT_BOUNDS``.
        max_evaluations: Base poses the outer solver may evaluate (each plans every motion).
        time_budget_s: Wall-clock limit of the whole placement.
    """

    free: tuple[str, ...] = ('x', 'y', 'yaw')
    bounds: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    max_evaluations: int = 40
    time_budget_s: float = 300.0

    def __post_init__(self):
        free = tuple(self.free)
        object.__setattr__(self, 'free', free)
        unknown = [name for name in free if name not in COORDINATES]
        if unknown or not free or len(set(free)) != len(free):
            raise InvalidRequestError('placement.free', f'must be distinct names from '
                                                        f'{list(COORDINATES)}, got {list(free)}')
        if not isinstance(self.bounds, Mapping):
            raise InvalidRequestError('placement.bounds', 'must map coordinate names to '
                                                          '(lower, upper)')
        for name, pair in self.bounds.items():
            field = f'placement.bounds.{name}'
            if name not in free:
                raise InvalidRequestError(field, f'{name!r} is not a free coordinate '
                                                 f'(free: {list(free)})')
            try:
                lower, upper = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise InvalidRequestError(field, 'must be two numbers (lower, upper)') from None
            if not (math.isfinite(lower) and math.isfinite(upper) and lower <= 0.0 <= upper):
                raise InvalidRequestError(field, f'must be finite with lower <= 0 <= upper '
                                                 f'(a displacement from the start), got '
                                                 f'({lower:g}, {upper:g})')
        if not (isinstance(self.max_evaluations, int) and self.max_evaluations >= 1):
            raise InvalidRequestError('placement.max_evaluations', 'must be an integer >= 1')
        if not (math.isfinite(self.time_budget_s) and self.time_budget_s > 0):
            raise InvalidRequestError('placement.time_budget_s', 'must be > 0')

    @property
    def indices(self) -> np.ndarray:
        """Positions of the free coordinates in θ, shape (F,)."""
        return np.array([COORDINATES.index(name) for name in self.free])

    def displacement_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper displacement of each free coordinate, shape (F,) each."""
        pairs = [tuple(map(float, self.bounds.get(name, DEFAULT_BOUNDS[name])))
                 for name in self.free]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


@dataclass(frozen=True)
class BasePlacementProblem:
    """A task (motions with world-fixed tool poses) and the base coordinates to choose.

    Attributes:
        robot: Without payload; ``robot.base_pose`` is the start placement and
            ``robot.world_gravity`` gravity in the world frame.
        motions: Planned one after the other from the same base.
        objective: Minimized by every motion and summed.
        options: Of every trajectory plan.
        placement: Free coordinates and their bounds.
        seed: Joint positions near the IK solution of the first waypoint at the start
            placement (picks the IK branch); later waypoints are seeded from the one
            before. Default the middle of the position limits.
    """

    robot: Robot
    motions: tuple[Motion, ...]
    objective: Objective = Objective.EFFORT
    options: SolverOptions = SolverOptions()
    placement: PlacementOptions = PlacementOptions()
    seed: np.ndarray | None = None

    def __post_init__(self):
        motions = tuple(self.motions)
        object.__setattr__(self, 'motions', motions)
        if not motions:
            raise InvalidRequestError('motions', 'needs at least one motion')
        for i, motion in enumerate(motions):
            if not isinstance(motion, Motion):
                raise InvalidRequestError(f'motions[{i}]', 'must be a Motion')
            if len(motion.waypoints) < 2:
                raise InvalidRequestError(f'motions[{i}].waypoints', 'needs at least 2')
            for j, wp in enumerate(motion.waypoints):
                field = f'motions[{i}].waypoints[{j}]'
                if not isinstance(wp, TaskSpaceWaypoint):
                    raise InvalidRequestError(field, 'must be a TaskSpaceWaypoint (tool pose '
                                                     'in the world frame)')
                for name in ('twist', 'accel'):
                    value = getattr(wp, name)
                    if value is not None and np.any(np.asarray(value, dtype=float) != 0.0):
                        raise InvalidRequestError(
                            f'{field}.{name}', 'must be zero or free: a moving base changes '
                                               'the joint velocity a given twist needs')
        if not isinstance(self.objective, Objective):
            raise InvalidRequestError('objective', f'unknown objective {self.objective!r}')
        if self.seed is not None:
            object.__setattr__(self, 'seed', self.robot.check_configuration(self.seed, 'seed'))

    @property
    def start(self) -> np.ndarray:
        """θ₀ of ``robot.base_pose``, shape (6,)."""
        return coordinates(self.robot.base_pose)


@dataclass(frozen=True)
class BasePlacementResult:
    """The outcome of :func:`place_base`.

    Attributes:
        status: SUCCESS when the start and the returned placement are planned
            successfully (every limit held by the referee).
        message: Why the outer solver stopped, and the reason the last rejected base pose
            was infeasible, if any.
        start_pose, pose: The base in the world frame at the start and as optimized.
        start_coordinates, coordinates: θ of those poses, shape (6,).
        start_plans, plans: Per motion, its plan there (costs by the referee).
        start_cost, cost: Σ of the motions' referee costs.
        gradient: dΣC*/dθ at ``pose`` by the envelope theorem, shape (6,) (zero for fixed
            coordinates).
        evaluations: Base poses evaluated; solve_time_s: wall-clock time.
    """

    status: Status
    message: str
    start_pose: pin.SE3
    pose: pin.SE3
    start_coordinates: np.ndarray
    coordinates: np.ndarray
    start_plans: tuple[PlanResult, ...]
    plans: tuple[PlanResult, ...]
    start_cost: float
    cost: float
    gradient: np.ndarray
    evaluations: int
    solve_time_s: float

    @property
    def success(self) -> bool:
        return self.status is Status.SUCCESS


def motion_from_waypoints(robot: Robot, waypoints, duration: Duration) -> Motion:
    """The motion through the tool poses that ``waypoints`` reach from the robot's
    current base, fixed in the world: a joint waypoint q gives T_base T_robot(q) (its
    velocity and acceleration, zero or free, become the twist's and accel's), a
    task-space waypoint T_base 𝒯. The payload is ``robot.payload``.

    Raises:
        InvalidRequestError: a waypoint with a nonzero velocity or acceleration.
    """
    out = []
    for j, wp in enumerate(waypoints):
        if isinstance(wp, TaskSpaceWaypoint):
            out.append(dataclasses.replace(wp, pose=robot.base_pose * wp.pose))
            continue
        for name in ('velocity', 'acceleration'):
            value = getattr(wp, name)
            if value is not None and np.any(np.asarray(value, dtype=float) != 0.0):
                raise InvalidRequestError(f'waypoints[{j}].{name}',
                                          'must be zero or free for a base placement')
        out.append(TaskSpaceWaypoint(robot.base_pose * robot.tool_pose(wp.position),
                                     None if wp.velocity is None else np.zeros(6),
                                     None if wp.acceleration is None else np.zeros(6),
                                     wp.time))
    return Motion(tuple(out), duration, robot.payload)


# --- the base pose T_base(θ) --------------------------------------------------------------

def base_pose(theta: np.ndarray) -> pin.SE3:
    """T_base(θ) = Π_i e^{[s_i] θ_i}, θ = (x, y, z, roll, pitch, yaw), shape (6,)."""
    pose = pin.SE3.Identity()
    for index, screw in _FACTORS:
        pose = pose * pin.exp6(pin.Motion(np.asarray(screw, dtype=float) * theta[index]))
    return pose


def base_jacobian(theta: np.ndarray) -> np.ndarray:
    """J_base, shape (6, 6): column i the body twist (v, ω) T_base⁻¹ ∂T_base/∂θ_i
    = Ad((Π_{factors after i})⁻¹) s_i."""
    jacobian = np.zeros((6, 6))
    after = pin.SE3.Identity()
    for index, screw in reversed(_FACTORS):
        jacobian[:, index] = after.inverse().action @ np.asarray(screw, dtype=float)
        after = pin.exp6(pin.Motion(np.asarray(screw, dtype=float) * theta[index])) * after
    return jacobian


def coordinates(pose: pin.SE3) -> np.ndarray:
    """θ with T_base(θ) = pose, shape (6,) (roll, pitch, yaw by ``pin.rpy``)."""
    return np.concatenate([pose.translation, pin.rpy.matrixToRpy(pose.rotation)])


# --- one motion at one base pose ------------------------------------------------------------

@dataclass(frozen=True)
class MotionAtBase:
    """A motion as a joint-space problem for the base at θ.

    Attributes:
        problem: The trajectory problem (robot with payload and base pose, joint
            waypoints by IK).
        parameter_jacobian: ∂p/∂θ, shape (W·dof + 3, 6), p = (q_0 … q_{W−1}, g_b):
            dq_w/dθ = −J_q⁻¹ J_θ per waypoint, then ∂g_b/∂θ.
    """

    problem: TrajectoryProblem
    parameter_jacobian: np.ndarray


class Rejected(Exception):
    """A base pose at which the task cannot be done (the reason in words)."""


def _joint_sensitivities(robot: Robot, targets: list[pin.SE3], q: list[np.ndarray],
                         theta: np.ndarray, m: int) -> list[np.ndarray]:
    """dq_w/dθ = −J_q⁻¹ J_θ of each waypoint, shape (dof, 6), J_θ = Ad(T_robot(q_w)⁻¹)
    J_base (T_robot(q_w) = the target in the base frame)."""
    j_base = base_jacobian(theta)
    data = robot.model.createData()
    out = []
    for j, (target, q_j) in enumerate(zip(targets, q)):
        pin.computeJointJacobians(robot.model, data, q_j)
        pin.updateFramePlacements(robot.model, data)
        j_q = pin.getFrameJacobian(robot.model, data, robot.tool_frame_id, pin.LOCAL)
        condition = np.linalg.cond(j_q)
        if condition > ik.MAX_CONDITION:
            raise Rejected(f'motions[{m}].waypoints[{j}]: the tool Jacobian is singular '
                            f'(condition number {condition:.3g}); the joint positions do '
                            f'not follow the base')
        out.append(-np.linalg.solve(j_q, target.inverse().action @ j_base))
    return out


def _targets(motion: Motion, pose: pin.SE3) -> list[pin.SE3]:
    """The waypoints' tool poses in the base frame, T_base⁻¹ 𝒯."""
    inverse = pose.inverse()
    return [inverse * wp.pose for wp in motion.waypoints]


def _motion_at(problem: BasePlacementProblem, m: int, theta: np.ndarray,
               q: list[np.ndarray]) -> MotionAtBase:
    """Motion m at θ with joint waypoints q (IK solutions there)."""
    motion = problem.motions[m]
    pose = base_pose(theta)
    robot = problem.robot.with_payload(motion.payload).with_base_pose(pose)
    rows = _joint_sensitivities(robot, _targets(motion, pose), q, theta, m)
    g_b = robot.model.gravity.linear
    rows.append(-np.cross(base_jacobian(theta)[3:].T, g_b).T)   # ∂g_b/∂θ_i = −ω_i × g_b
    waypoints = tuple(Waypoint(q[j], velocity=None if wp.twist is None else 0.0,
                               acceleration=None if wp.accel is None else 0.0, time=wp.time)
                      for j, wp in enumerate(motion.waypoints))
    trajectory = TrajectoryProblem(robot, waypoints, problem.objective, motion.duration,
                                   problem.options)
    return MotionAtBase(trajectory, np.vstack(rows))


class IKBranch:
    """The joint waypoints of every motion as functions of θ on the start pose's IK branch.

    At θ₀ each waypoint's IK is seeded from the waypoint before it (the first from
    ``problem.seed``), so that consecutive waypoints stay on one branch.

    Raises:
        InfeasibleError: a waypoint is unreachable from the start placement.
    """

    def __init__(self, problem: BasePlacementProblem):
        self.problem = problem
        self.theta0 = problem.start
        robot = problem.robot
        limits = robot.limits
        seed = problem.seed if problem.seed is not None else \
            (limits.position_min + limits.position_max) / 2.0
        self.q0 = []
        for m, motion in enumerate(problem.motions):
            q = []
            for j, target in enumerate(_targets(motion, base_pose(self.theta0))):
                seed = ik.solve_ik(robot, target, seed, field=f'motions[{m}].waypoints[{j}].pose',
                                   tolerance=IK_TOLERANCE)
                q.append(seed)
            self.q0.append(q)

    def at(self, theta: np.ndarray) -> list[MotionAtBase]:
        """Every motion at θ, followed from θ₀ in continuation steps.

        Raises:
            Rejected: a waypoint leaves the workspace or the IK branch jumps.
        """
        steps = max(1, int(np.ceil(np.abs(theta - self.theta0).max() / CONTINUATION_STEP)))
        delta = (theta - self.theta0) / steps
        robot = self.problem.robot
        out = []
        for m, motion in enumerate(self.problem.motions):
            q = [q_j.copy() for q_j in self.q0[m]]
            for k in range(steps):
                previous = self.theta0 + k * delta
                slopes = _joint_sensitivities(robot, _targets(motion, base_pose(previous)), q,
                                              previous, m)
                targets = _targets(motion, base_pose(previous + delta))
                for j, target in enumerate(targets):
                    field = f'motions[{m}].waypoints[{j}].pose'
                    predicted = q[j] + slopes[j] @ delta
                    try:
                        q[j] = ik.solve_ik(robot, target, predicted, field=field,
                                           tolerance=IK_TOLERANCE)
                    except InfeasibleError as error:
                        raise Rejected(str(error)) from None
                    jump = np.abs(q[j] - predicted).max()
                    if jump > BRANCH_TOLERANCE:
                        raise Rejected(f'{field}: the IK branch of the start placement ends '
                                        f'here (the solution jumps by {jump:.3g} rad)')
            out.append(_motion_at(self.problem, m, theta, q))
        return out


def sensitivity(at: MotionAtBase, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The optimizer's cost J at decision x and, at fixed x, its partial derivatives in θ:
    (J, ∂J/∂θ shape (6,), ∂c/∂θ of every inequality row shape (n_rows, 6))."""
    optimizer = TrajectoryOptimizer(at.problem)
    d_cost, d_rows = optimizer.parameter_jacobian(x)
    return (optimizer.evaluate(x).cost, d_cost @ at.parameter_jacobian,
            d_rows @ at.parameter_jacobian)


def envelope_gradient(at: MotionAtBase, x: np.ndarray) -> tuple[float, np.ndarray, float]:
    """dC*/dθ at the solution x of ``at.problem`` by the envelope theorem,
    ∂L/∂θ = (∂J/∂p + λᵀ ∂c_A/∂p) ∂p/∂θ. Returns (J(x), gradient shape (6,), the
    multipliers' stationarity residual ‖∇L‖/‖∇J‖)."""
    optimizer = TrajectoryOptimizer(at.problem)
    multipliers = lagrange_multipliers(optimizer, x)
    d_cost, d_rows = optimizer.parameter_jacobian(x)
    d_lagrangian = d_cost + multipliers.inequality @ d_rows[multipliers.active]
    return (optimizer.evaluate(x).cost, d_lagrangian @ at.parameter_jacobian,
            multipliers.residual)


# --- the placement ---------------------------------------------------------------------------

def place_base(problem: BasePlacementProblem) -> BasePlacementResult:
    """Minimize Σ_m C*_m(θ) over the free base coordinates within their bounds.

    Raises:
        InfeasibleError: a waypoint is unreachable from the start placement (naming it).
    """
    started = time.monotonic()
    deadline = started + problem.placement.time_budget_s
    branch = IKBranch(problem)
    free = problem.placement.indices
    theta0 = branch.theta0
    lower, upper = problem.placement.displacement_bounds()
    state = {'decisions': [None] * len(problem.motions), 'best': None, 'rejected': '',
             'evaluations': 0}
    seen = {}                 # θ → evaluation: SLSQP asks for its start point again

    def evaluate(theta):
        key = theta.tobytes()
        if key not in seen:
            seen[key] = evaluate_new(theta)
        return seen[key]

    def evaluate_new(theta):
        """(Σ J, Σ gradient, plans) at θ, or None with the reason kept in ``state``."""
        state['evaluations'] += 1
        try:
            motions = branch.at(theta)
        except Rejected as error:
            state['rejected'] = str(error)
            return None
        plans, total, gradient = [], 0.0, np.zeros(6)
        for m, at in enumerate(motions):
            result = plan(at.problem, initial=state['decisions'][m])
            if not result.success:
                state['rejected'] = f'motions[{m}]: {result.status.value}: {result.message}'
                return None
            cost, grad, _ = envelope_gradient(dataclasses.replace(
                at, problem=resolution.solved_problem(at.problem, result)), result.decision)
            plans.append(result)
            total += cost
            gradient += grad
        state['decisions'] = [resolution.start_from(at.problem, result)
                              for at, result in zip(motions, plans)]
        log.debug('base %s: cost %.6g', np.round(theta, 5), total)
        if state['best'] is None or total < state['best'][0]:
            state['best'] = (total, theta.copy(), gradient, tuple(plans))
        return total, gradient, tuple(plans)

    first = evaluate(theta0.copy())
    if first is None:
        return _result(problem, Status.INFEASIBLE, f'the start placement is infeasible: '
                       f'{state["rejected"]}', theta0, None, None, state, started)
    scale = first[0] if first[0] > 0 else 1.0
    start_plans = first[2]

    def objective(y, grad):
        theta = theta0.copy()
        theta[free] = y
        if time.monotonic() > deadline:
            raise nlopt.ForcedStop()
        evaluated = evaluate(theta)
        if evaluated is None:
            return math.inf          # SLSQP's line search backtracks from it
        if grad.size:
            grad[:] = evaluated[1][free] / scale
        return evaluated[0] / scale

    opt = nlopt.opt(nlopt.LD_SLSQP, len(free))
    opt.set_min_objective(objective)
    opt.set_lower_bounds(theta0[free] + lower)
    opt.set_upper_bounds(theta0[free] + upper)
    opt.set_ftol_rel(FTOL_REL)
    opt.set_xtol_abs(XTOL_ABS)
    opt.set_maxeval(problem.placement.max_evaluations - 1)
    opt.set_maxtime(max(deadline - time.monotonic(), 1e-3))
    try:
        opt.optimize(theta0[free].copy())
        termination = _TERMINATION.get(opt.last_optimize_result(), 'stopped')
    except nlopt.ForcedStop:
        termination = 'time budget reached'
    except nlopt.RoundoffLimited:
        termination = 'roundoff-limited'
    except Exception as error:    # NLopt's failure types do not share a base class
        termination = f'solver failure ({type(error).__name__}: {error})'
    message = termination
    if state['rejected']:
        message += f'; base poses were rejected, the last because {state["rejected"]}'
    return _result(problem, Status.SUCCESS, message, theta0, start_plans, state['best'],
                   state, started)


_TERMINATION = {
    nlopt.SUCCESS: 'converged',
    nlopt.FTOL_REACHED: 'converged (relative change of the cost below tolerance)',
    nlopt.XTOL_REACHED: 'converged (step below tolerance)',
    nlopt.MAXEVAL_REACHED: 'evaluation limit reached',
    nlopt.MAXTIME_REACHED: 'time budget reached',
}


def _result(problem, status, message, theta0, start_plans, best, state, started):
    start = base_pose(theta0)
    if best is None:
        return BasePlacementResult(status, message, start, start, theta0, theta0, (), (),
                                   math.nan, math.nan, np.zeros(6), state['evaluations'],
                                   time.monotonic() - started)
    _, theta, gradient, plans = best
    mask = np.zeros(6, bool)
    mask[problem.placement.indices] = True
    return BasePlacementResult(
        status, message, start, base_pose(theta), theta0, theta, tuple(start_plans),
        plans, float(sum(p.cost for p in start_plans)), float(sum(p.cost for p in plans)),
        np.where(mask, gradient, 0.0), state['evaluations'], time.monotonic() - started)
