"""Task-space waypoints → joint space (thesis 2.2.2 and 3.1).

A task-space waypoint gives the tool pose T ∈ SE(3), and optionally its twist V and the
time derivative V̇ of that twist. They map to joint space through

    T(q) = 𝒯                      inverse kinematics, Algorithm 1
    J(q) q̇ = V                    (3.1)
    J̇(q, q̇) q̇ + J(q) q̈ = V̇        (3.1)

Every twist here is the body twist of the tool frame: V = T⁻¹Ṫ as the 6-vector
(v, ω) of Pinocchio's ``Motion`` (linear first, then angular; the thesis writes (ω, v)),
expressed in the tool frame, and J is the tool frame's ``LOCAL`` Jacobian. V̇ is the plain
time derivative of those six numbers (Pinocchio's LOCAL spatial acceleration), not the
"classical" acceleration: its linear part is Rᵀp̈ − ω × v.
"""
import logging

import numpy as np
import pinocchio as pin

from energy_planner.errors import InfeasibleError, InvalidRequestError
from energy_planner.robot import Robot

logger = logging.getLogger(__name__)

# Largest joint step of one Newton iteration [rad or m]: a full Newton step from a far
# seed can jump to another IK branch, or out of the region where the linearization holds.
MAX_STEP = 0.5
# Damped least squares with λ = DAMPING ‖S‖ (Levenberg–Marquardt with error-proportional
# damping, Sugihara 2011): Δq stays bounded near singularities, and since λ → 0 as the
# error vanishes the iteration keeps Newton's fast convergence even at a solution close
# to a singular configuration.
DAMPING = 0.1
# An attempt has stalled when its best error has not dropped by PROGRESS within
# STALL_ITERATIONS iterations (pinned at a joint limit, or stretched towards a pose
# outside the workspace).
STALL_ITERATIONS = 10
PROGRESS = 0.99
# Number of fixed configurations, spread over the limits, tried when the seed stalls.
FIXED_STARTS = 8
# Above this condition number J(q) is treated as singular: q̇ = J⁻¹V would amplify
# rounding errors and yield joint rates no drive can follow.
MAX_CONDITION = 1e6
UNIT_NORM_TOLERANCE = 1e-6

_TWO_PI = 2.0 * np.pi


def pose_from_position_quaternion(position, quaternion, *, field: str = 'pose') -> pin.SE3:
    """The pose with translation ``position`` and rotation ``quaternion``.

    Args:
        position: Shape (3,) [m].
        quaternion: Shape (4,), (x, y, z, w) as in geometry_msgs; its norm must be within
            1e-6 of 1 and it is normalized.
        field: Named in the errors.

    Raises:
        InvalidRequestError: a wrong shape, NaN/inf, or a quaternion that is not unit.
    """
    position = _vector(position, 3, field, 'position')
    quaternion = _vector(quaternion, 4, field, 'quaternion')
    norm = np.linalg.norm(quaternion)
    if abs(norm - 1.0) > UNIT_NORM_TOLERANCE:
        raise InvalidRequestError(field, f'orientation is not a unit quaternion (norm {norm:.9g})')
    rotation = pin.Quaternion(quaternion / norm).toRotationMatrix()
    return pin.SE3(rotation, position)


def solve_ik(robot: Robot, target: pin.SE3, seed: np.ndarray, *, field: str = 'pose',
             tolerance: float = 1e-10, max_iterations: int = 200) -> np.ndarray:
    """Joint positions q, within the position limits, with T(q) = 𝒯 (thesis Algorithm 1).

    Newton–Raphson on SE(3): with the error S = log(T(q)⁻¹ 𝒯) ∈ se(3) in the tool frame,
    solve J(q) Δq = S for the LOCAL Jacobian J (damped least squares, so that singular
    configurations do no harm; each step at most ``MAX_STEP`` per joint) and set
    q ← q + Δq until ‖S‖ ≤ ``tolerance``. A joint leaving its limits is wrapped by ±2π if
    revolute and that brings it inside, else clamped. If the iteration from ``seed``
    stalls (no progress, e.g. pinned at a limit), it is restarted from ``FIXED_STARTS``
    fixed configurations.

    Of the solutions found, and their revolute joints' 2π equivalents within limits,
    the one closest to ``seed`` is returned: the seed is normally the neighbouring
    waypoint, and staying on its IK branch keeps the motion between them short.

    Args:
        robot: The manipulator; the pose is that of ``robot.tool_frame`` in the base frame.
        target: 𝒯, the wanted tool pose.
        seed: Shape (dof,); clamped into the position limits before use.
        field: Named in the errors.
        tolerance: On ‖S‖ = ‖(v, ω)‖ of the 6-vector error [m, rad].
        max_iterations: Per attempt.

    Returns:
        q, shape (dof,).

    Raises:
        InvalidRequestError: ``target`` is not a finite rigid transform, or ``seed`` has
            the wrong shape or is not finite.
        InfeasibleError: no attempt reaches the tolerance; the pose is unreachable.
    """
    _check_pose(target, field)
    limits = robot.limits
    seed = np.clip(_vector(seed, robot.dof, 'seed', 'seed'), limits.position_min,
                   limits.position_max)
    data = robot.model.createData()
    q, error, converged = _newton(robot, data, target, seed, tolerance, max_iterations)
    if converged:
        return _nearest_equivalent(robot, q, seed)
    logger.debug('%s: IK from the seed stalled at error %.3g; retrying', field, error)
    best_q, best_error = q, error
    solutions = []
    for start in _fixed_starts(robot):
        q, error, converged = _newton(robot, data, target, start, tolerance, max_iterations)
        if converged:
            solutions.append(_nearest_equivalent(robot, q, seed))
        elif error < best_error:
            best_q, best_error = q, error
    if solutions:
        return min(solutions, key=lambda q: np.linalg.norm(q - seed))
    reached = robot.tool_pose(best_q)
    position_error = np.linalg.norm(reached.translation - target.translation)
    orientation_error = np.linalg.norm(pin.log3(reached.rotation.T @ target.rotation))
    raise InfeasibleError(
        field, f'pose is unreachable: the best configuration found leaves a position '
               f'error of {position_error:.3g} m and an orientation error of '
               f'{orientation_error:.3g} rad')


def joint_velocity(robot: Robot, q: np.ndarray, twist: np.ndarray, *,
                   field: str = 'twist') -> np.ndarray:
    """Joint velocity q̇ with J(q) q̇ = V (thesis 3.1).

    Args:
        robot: The manipulator.
        q: Shape (dof,), within the position limits.
        twist: V, shape (6,): the tool frame's body twist (v [m/s], ω [rad/s]) in the
            tool frame.
        field: Named in the errors.

    Returns:
        q̇, shape (dof,); the least-norm solution if the robot is redundant.

    Raises:
        InvalidRequestError: wrong shapes, NaN/inf, or q outside its limits.
        InfeasibleError: V ≠ 0 and J(q) is singular or cannot produce it.
    """
    q = robot.check_configuration(q, 'q')
    twist = _vector(twist, 6, field, 'twist')
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, q)
    jacobian = pin.getFrameJacobian(robot.model, data, robot.tool_frame_id, pin.LOCAL)
    return _solve_task_equation(jacobian, twist, field, 'twist')


def joint_acceleration(robot: Robot, q: np.ndarray, qd: np.ndarray, accel: np.ndarray, *,
                       field: str = 'accel') -> np.ndarray:
    """Joint acceleration q̈ with J(q) q̈ = V̇ − J̇(q, q̇) q̇ (thesis 3.1).

    J̇ is the time derivative of the LOCAL Jacobian, so J̇ q̇ + J q̈ = d/dt (J q̇) is the
    derivative of the body twist of ``joint_velocity``.

    Args:
        robot: The manipulator.
        q: Shape (dof,), within the position limits.
        qd: q̇, shape (dof,).
        accel: V̇, shape (6,): the time derivative of the body twist (v, ω) in the tool
            frame [m/s², rad/s²].
        field: Named in the errors.

    Returns:
        q̈, shape (dof,); the least-norm solution if the robot is redundant.

    Raises:
        InvalidRequestError: wrong shapes, NaN/inf, or q outside its limits.
        InfeasibleError: V̇ − J̇ q̇ ≠ 0 and J(q) is singular or cannot produce it.
    """
    q = robot.check_configuration(q, 'q')
    qd = _vector(qd, robot.dof, 'qd', 'joint velocity')
    accel = _vector(accel, 6, field, 'acceleration')
    model, frame_id = robot.model, robot.tool_frame_id
    data = model.createData()
    pin.computeJointJacobiansTimeVariation(model, data, q, qd)
    pin.updateFramePlacements(model, data)
    jacobian = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL)
    jacobian_dot = pin.getFrameJacobianTimeVariation(model, data, frame_id, pin.LOCAL)
    return _solve_task_equation(jacobian, accel - jacobian_dot @ qd, field, 'acceleration')


def _newton(robot, data, target, q, tolerance, max_iterations):
    """One Newton–Raphson attempt from q: (best q, its ‖S‖, whether ‖S‖ ≤ tolerance)."""
    model, frame_id = robot.model, robot.tool_frame_id
    best_q, best_error = q, np.inf
    reference_error, reference_iteration = np.inf, 0
    for iteration in range(max_iterations + 1):
        pin.computeJointJacobians(model, data, q)
        pose = pin.updateFramePlacement(model, data, frame_id)
        error = pin.log6(pose.actInv(target)).vector
        error_norm = np.linalg.norm(error)
        if error_norm < best_error:
            best_q, best_error = q, error_norm
        if error_norm <= tolerance:
            return q, error_norm, True
        if error_norm < PROGRESS * reference_error:
            reference_error, reference_iteration = error_norm, iteration
        elif iteration - reference_iteration >= STALL_ITERATIONS:
            break
        if iteration < max_iterations:
            jacobian = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL)
            q = _into_limits(robot, q + _damped_step(jacobian, error))
    return best_q, best_error, False


def _into_limits(robot, q):
    """q inside the position limits: revolute joints are first wrapped by ±2π (the same
    pose, so the iteration continues undisturbed), what is still outside is clamped."""
    low, high = robot.limits.position_min, robot.limits.position_max
    revolute = _revolute_joints(robot)
    for shift in (_TWO_PI, -_TWO_PI):
        shifted = q + shift
        q = np.where(revolute & ((q < low) | (q > high)) & (shifted >= low) & (shifted <= high),
                     shifted, q)
    return np.clip(q, low, high)


def _damped_step(jacobian, error):
    """Δq ≈ J⁺ S by damped least squares, Σ_i σ_i / (σ_i² + λ²) (u_iᵀ S) v_i with
    λ = DAMPING ‖S‖ and J = Σ_i σ_i u_i v_iᵀ, scaled down to at most ``MAX_STEP`` per joint."""
    u, sigma, vt = np.linalg.svd(jacobian, full_matrices=False)
    damping2 = (DAMPING * np.linalg.norm(error)) ** 2
    step = vt.T @ (sigma / (sigma ** 2 + damping2) * (u.T @ error))
    largest = np.max(np.abs(step))
    return step * (MAX_STEP / largest) if largest > MAX_STEP else step


def _fixed_starts(robot):
    """Restarts after the seed stalls, shape (FIXED_STARTS, dof): the middle of the
    position limits and configurations spread over them."""
    low, high = robot.limits.position_min, robot.limits.position_max
    # A fixed generator seed: the same request always gets the same answer. Starts keep
    # clear of the limits, where the first steps would only be clamped.
    fractions = np.random.default_rng(0).uniform(0.1, 0.9, (FIXED_STARTS - 1, robot.dof))
    return np.vstack([0.5 * (low + high), low + fractions * (high - low)])


def _nearest_equivalent(robot, q, seed):
    """q with each revolute joint moved by a multiple of 2π (same pose) to lie closest to
    the seed, where that stays within limits."""
    shifted = q + _TWO_PI * np.round((seed - q) / _TWO_PI) * _revolute_joints(robot)
    inside = (shifted >= robot.limits.position_min) & (shifted <= robot.limits.position_max)
    return np.where(inside, shifted, q)


def _revolute_joints(robot):
    """Mask of shape (dof,): joints whose forward kinematics is 2π-periodic."""
    # Pinocchio names revolute joints JointModelR* (RX, RY, RZ, RevoluteUnaligned).
    return np.array([joint.shortname().startswith('JointModelR')
                     for joint in robot.model.joints[1:]])


def _solve_task_equation(jacobian, rhs, field, what):
    """x with J x = rhs, shape (dof,), or InfeasibleError if J is singular or rhs is
    outside its range (fewer than 6 joints)."""
    if not np.any(rhs):
        # At rest no inversion is needed: x = 0 holds even where J is singular.
        return np.zeros(jacobian.shape[1])
    u, sigma, vt = np.linalg.svd(jacobian, full_matrices=False)
    condition = sigma[0] / sigma[-1] if sigma[-1] > 0.0 else np.inf
    if condition > MAX_CONDITION:
        raise InfeasibleError(field, f'the tool Jacobian is singular at this configuration '
                                     f'(condition number {condition:.3g}); no joint motion '
                                     f'gives the requested {what}')
    solution = vt.T @ ((u.T @ rhs) / sigma)
    residual = np.linalg.norm(jacobian @ solution - rhs)
    if residual > 1e-9 * (1.0 + np.linalg.norm(rhs)):
        raise InfeasibleError(field, f'the robot cannot produce the requested {what} '
                                     f'(residual {residual:.3g})')
    return solution


def _check_pose(target, field):
    """InvalidRequestError naming field unless target is a finite rigid transform."""
    if not isinstance(target, pin.SE3):
        raise InvalidRequestError(field, f'must be an SE3 pose, got {type(target).__name__}')
    if not np.all(np.isfinite(target.homogeneous)):
        raise InvalidRequestError(field, 'contains NaN or inf')
    rotation = target.rotation
    if (np.abs(rotation.T @ rotation - np.eye(3)).max() > UNIT_NORM_TOLERANCE
            or np.linalg.det(rotation) < 0.0):
        raise InvalidRequestError(field, 'rotation is not orthonormal')


def _vector(values, n, field, name):
    """``values`` as a finite array of shape (n,), or InvalidRequestError naming field."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InvalidRequestError(field, f'{name} must be a list of numbers') from None
    if array.shape != (n,):
        raise InvalidRequestError(field, f'{name} has {array.size} values, expected {n}')
    if not np.all(np.isfinite(array)):
        raise InvalidRequestError(field, f'{name} contains NaN or inf')
    return array
