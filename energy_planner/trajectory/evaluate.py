"""The referee: exact costs and limit ratios of a sampled trajectory.

The optimizer integrates its objective with its own quadrature; the figures the project
reports are measured here instead, independently of it (``bench/problems.yaml``): joint
torques from Pinocchio's RNEA at every sample, motor currents and voltages of the
energy-loss model (thesis 3.1), and the trapezoid rule over the samples' times.

Every array is indexed [sample, joint]: N samples of a robot with dof joints.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from energy_planner.robot import Robot
from energy_planner.trajectory.objective import Objective

REFEREE_SAMPLES = 2001


@dataclass(frozen=True)
class SampledTrajectory:
    """Joint positions, velocities and accelerations at increasing times.

    Attributes:
        t: Shape (N,), strictly increasing [s], N ≥ 2.
        q: Shape (N, dof) [rad].
        qd: Shape (N, dof) [rad/s].
        qdd: Shape (N, dof) [rad/s²].

    Raises:
        ValueError: if the shapes disagree or a value is not finite.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    def __post_init__(self):
        for name in ('t', 'q', 'qd', 'qdd'):
            array = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(array)):
                raise ValueError(f'{name} contains NaN or inf')
            object.__setattr__(self, name, array)
        if self.t.ndim != 1 or self.t.size < 2:
            raise ValueError(f't must have shape (N,) with N >= 2, got {self.t.shape}')
        if np.any(np.diff(self.t) <= 0):
            raise ValueError('t must be strictly increasing')
        for name in ('q', 'qd', 'qdd'):
            shape = getattr(self, name).shape
            if len(shape) != 2 or shape[0] != self.t.size:
                raise ValueError(f'{name} must have shape ({self.t.size}, dof), got {shape}')
        if not self.q.shape == self.qd.shape == self.qdd.shape:
            raise ValueError(f'q, qd and qdd must have the same shape, got '
                             f'{self.q.shape}, {self.qd.shape} and {self.qdd.shape}')

    @property
    def dof(self) -> int:
        return self.q.shape[1]


@dataclass(frozen=True)
class LimitRatios:
    """The largest |value| / limit over all samples and joints; 1.0 means on a limit.

    ``position`` is the largest |q - mid| / half_range, with mid and half_range from
    position_min and position_max, so that it, too, is 1.0 on a bound.
    """

    torque: float
    velocity: float
    acceleration: float
    position: float

    def worst(self) -> float:
        """The largest of the four ratios."""
        return max(self.torque, self.velocity, self.acceleration, self.position)

    def within(self, tolerance: float = 1e-3) -> bool:
        """Whether every ratio is at most 1 + ``tolerance``."""
        return self.worst() <= 1.0 + tolerance


def uniform_grid(duration: float, n: int = REFEREE_SAMPLES) -> np.ndarray:
    """``n`` equally spaced times from 0 to ``duration`` inclusive, shape (n,).

    Raises:
        ValueError: if ``duration`` is not positive and finite or ``n`` < 2.
    """
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f'duration must be positive and finite, got {duration}')
    if n < 2:
        raise ValueError(f'n must be at least 2, got {n}')
    return np.linspace(0.0, float(duration), int(n))


def periodic_grid(duration: float, period: float) -> np.ndarray:
    """t_i = i · period while t_i < duration, then ``duration`` itself, shape (N,), N ≥ 2.

    A last step shorter than a billionth of the period is merged into the one before it
    (so that t stays strictly increasing despite rounding).
    """
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f'duration must be finite and > 0, got {duration}')
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f'period must be finite and > 0, got {period}')
    n = max(int(np.ceil(duration / period - 1e-9)), 1)   # steps, the last one possibly short
    t = np.arange(n + 1) * period
    t[-1] = duration
    return t


def positions_at(t: np.ndarray, sample_t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Positions ``q`` (N, dof), sampled at ``sample_t``, at the times ``t``: linear
    between samples, held before the first and after the last; shape (len(t), dof)."""
    return np.column_stack([np.interp(t, sample_t, q[:, j]) for j in range(q.shape[1])])


def joint_torques(robot: Robot, q: np.ndarray, qd: np.ndarray,
                  qdd: np.ndarray) -> np.ndarray:
    """Inverse dynamics τ = M(q) q̈ + C(q, q̇) q̇ + g(q) at every sample, shape (N, dof).

    Args:
        q, qd, qdd: Shape (N, dof). Gravity and the payload are those of ``robot.model``.
    """
    q, qd, qdd = (_samples(robot, a, name) for a, name in ((q, 'q'), (qd, 'qd'), (qdd, 'qdd')))
    if not q.shape == qd.shape == qdd.shape:
        raise ValueError(f'q, qd and qdd must have the same shape, got '
                         f'{q.shape}, {qd.shape} and {qdd.shape}')
    # Pinocchio's RNEA over the batch in one call, on one thread (a single joint's
    # torques come back as a vector).
    tau = pin.rneaInParallel(1, pin.ModelPool(robot.model, 1), q.T, qd.T, qdd.T)
    return tau.reshape(robot.model.nv, len(q)).T


def motor_currents(robot: Robot, qdd: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Motor currents i = (τ / G + Jm G q̈) / km (thesis 3.1), shape (N, dof) [A].

    The motor supplies the joint torque through the gear and also accelerates its own
    rotor, which turns G times faster than the joint.

    Args:
        qdd: Shape (N, dof) [rad/s²].
        tau: Shape (N, dof), joint torques [N m].
    """
    qdd = _samples(robot, qdd, 'qdd')
    tau = _samples(robot, tau, 'tau')
    _same_shape(qdd, tau, 'qdd', 'tau')
    m = robot.motors
    return (tau / m.gear_ratio + m.rotor_inertia * m.gear_ratio * qdd) / m.torque_constant


def motor_voltages(robot: Robot, t: np.ndarray, qd: np.ndarray,
                   current: np.ndarray) -> np.ndarray:
    """Motor voltages v = r i + l di/dt + kg G q̇ (thesis 3.1), shape (N, dof) [V].

    The referee only sees samples, so di/dt is ``np.gradient`` over ``t``: second-order
    central differences inside, one-sided differences at the two ends.

    Args:
        t: Shape (N,) [s], strictly increasing.
        qd: Shape (N, dof) [rad/s].
        current: Shape (N, dof) [A], from :func:`motor_currents`.
    """
    t = np.asarray(t, dtype=float)
    qd = _samples(robot, qd, 'qd')
    current = _samples(robot, current, 'current')
    _same_shape(qd, current, 'qd', 'current')
    if t.shape != (qd.shape[0],) or t.size < 2:
        raise ValueError(f't must have shape ({qd.shape[0]},) with at least 2 samples, '
                         f'got {t.shape}')
    m = robot.motors
    di_dt = np.gradient(current, t, axis=0)
    return (m.resistance * current + m.inductance * di_dt
            + m.back_emf_constant * m.gear_ratio * qd)


def cost(robot: Robot, objective: Objective, traj: SampledTrajectory,
         tau: np.ndarray | None = None) -> float:
    """The energy a trajectory consumes, integrated by the trapezoid rule over ``traj.t``.

    EFFORT:                 ∫ τᵀτ dt                   [N² m² s]
    ENERGY_LOSS:            ∫ Σ_j max(i_j v_j, 0) dt   [J]
    ENERGY_LOSS_SHARED_BUS: ∫ max(Σ_j i_j v_j, 0) dt   [J]
    TIME:                   the duration              [s]

    Args:
        tau: Shape (N, dof), the joint torques if already computed; by default from
            :func:`joint_torques`.
    """
    if objective is Objective.TIME:
        return float(traj.t[-1] - traj.t[0])
    tau = _torques(robot, traj, tau)
    if objective is Objective.EFFORT:
        power = np.sum(tau * tau, axis=1)
    else:
        current = motor_currents(robot, traj.qdd, tau)
        joint_power = current * motor_voltages(robot, traj.t, traj.qd, current)
        if objective is Objective.ENERGY_LOSS:
            power = np.sum(np.maximum(joint_power, 0.0), axis=1)
        elif objective is Objective.ENERGY_LOSS_SHARED_BUS:
            power = np.maximum(np.sum(joint_power, axis=1), 0.0)
        else:
            raise ValueError(f'unknown objective {objective!r}')
    return float(np.trapezoid(power, traj.t))


def limit_ratios(robot: Robot, traj: SampledTrajectory,
                 tau: np.ndarray | None = None) -> LimitRatios:
    """How close a trajectory comes to the robot's limits (see :class:`LimitRatios`).

    Args:
        tau: Shape (N, dof), the joint torques if already computed; by default from
            :func:`joint_torques`.
    """
    tau = _torques(robot, traj, tau)
    lim = robot.limits
    mid = 0.5 * (lim.position_max + lim.position_min)
    half_range = 0.5 * (lim.position_max - lim.position_min)
    return LimitRatios(
        torque=float(np.max(np.abs(tau) / lim.torque)),
        velocity=float(np.max(np.abs(traj.qd) / lim.velocity)),
        acceleration=float(np.max(np.abs(traj.qdd) / lim.acceleration)),
        position=float(np.max(np.abs(traj.q - mid) / half_range)))


def idle_energy(robot: Robot, q: np.ndarray, duration: float, objective: Objective) -> float:
    """The energy of holding still at configuration ``q`` (shape (dof,)) for ``duration`` s.

    At rest τ = τ_g(q) and v = r i, so
        EFFORT: |τ_g|² T;    ENERGY_LOSS(_SHARED_BUS): Σ_j r_j i_j² T, i = τ_g / (G km).
    Both loss variants coincide because every joint's power r i² is ≥ 0.

    Raises:
        ValueError: if ``q`` has the wrong shape or ``duration`` is negative.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (robot.dof,) or not np.all(np.isfinite(q)):
        raise ValueError(f'q must be {robot.dof} finite numbers, got shape {q.shape}')
    if not np.isfinite(duration) or duration < 0:
        raise ValueError(f'duration must be finite and >= 0, got {duration}')
    tau = robot.gravity_torque(q)
    if objective is Objective.EFFORT:
        return float(tau @ tau * duration)
    if objective in (Objective.ENERGY_LOSS, Objective.ENERGY_LOSS_SHARED_BUS):
        m = robot.motors
        current = tau / (m.gear_ratio * m.torque_constant)
        return float(np.sum(m.resistance * current ** 2) * duration)
    raise ValueError(f'unknown objective {objective!r}')


def _samples(robot: Robot, values: np.ndarray, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 2 or array.shape[1] != robot.dof:
        raise ValueError(f'{name} must have shape (N, {robot.dof}), got {array.shape}')
    return array


def _same_shape(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    if a.shape != b.shape:
        raise ValueError(f'{name_a} and {name_b} must have the same shape, '
                         f'got {a.shape} and {b.shape}')


def _torques(robot: Robot, traj: SampledTrajectory, tau: np.ndarray | None) -> np.ndarray:
    if traj.dof != robot.dof:
        raise ValueError(f'the trajectory has {traj.dof} joints, the robot has {robot.dof}')
    if tau is None:
        return joint_torques(robot, traj.q, traj.qd, traj.qdd)
    tau = np.asarray(tau, dtype=float)
    if tau.shape != traj.q.shape:
        raise ValueError(f'tau must have shape {traj.q.shape}, got {tau.shape}')
    return tau
