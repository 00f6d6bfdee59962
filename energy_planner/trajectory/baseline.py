"""The time-optimal reference: jerk-limited trajectories from Ruckig.

The thesis compares its energy-optimal trajectories with the time-optimal ones of
Reflexxes; Ruckig is its successor. Each segment between consecutive waypoints is a
jerk-limited profile within the robot's velocity, acceleration and jerk limits (and
checked against its position limits), time-synchronized so that all joints arrive together.

The community edition of Ruckig cannot pass an intermediate waypoint with a nonzero
velocity, so with more than two waypoints the robot comes to rest at each interior one.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import ruckig

from energy_planner.errors import InfeasibleError, InvalidRequestError
from energy_planner.robot import Robot
from energy_planner.trajectory.evaluate import SampledTrajectory

logger = logging.getLogger(__name__)

# Ruckig meets a requested minimum duration to about machine precision; anything further
# off means it had to choose a longer profile than asked.
DURATION_TOLERANCE = 1e-9


@dataclass(frozen=True)
class BaselineTrajectory:
    """A sequence of Ruckig segments, one per pair of consecutive waypoints.

    Attributes:
        duration: Total duration [s].
        waypoint_times: Shape (W,), when each waypoint is reached [s]; starts at 0 and
            ends at ``duration``.
        stops_at_waypoints: Whether the robot comes to rest at the interior waypoints.
        message: How the trajectory was made, for a person.
        segments: The W - 1 Ruckig trajectories, each on its own local time from 0.
    """

    duration: float
    waypoint_times: np.ndarray
    stops_at_waypoints: bool
    message: str
    segments: tuple[ruckig.Trajectory, ...] = field(repr=False)

    def sample(self, t: np.ndarray) -> SampledTrajectory:
        """Positions, velocities and accelerations at times ``t``, shape (N,).

        Times before 0 hold the initial state and times after ``duration`` the final one
        (Ruckig itself would extrapolate at constant acceleration).

        Raises:
            ValueError: if ``t`` is not a strictly increasing array of shape (N,), N ≥ 2.
        """
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f't must have shape (N,), got {t.shape}')
        clamped = np.clip(t, 0.0, self.duration)
        # A time on a waypoint belongs to the segment that starts there; the end of the
        # last segment belongs to the last segment.
        index = np.clip(np.searchsorted(self.waypoint_times, clamped, side='right') - 1,
                        0, len(self.segments) - 1)
        dof = self.segments[0].degrees_of_freedom
        q, qd, qdd = (np.empty((t.size, dof)) for _ in range(3))
        for k, (i, local) in enumerate(zip(index, clamped - self.waypoint_times[index])):
            segment = self.segments[i]
            q[k], qd[k], qdd[k] = segment.at_time(min(local, segment.duration))
        return SampledTrajectory(t=t, q=q, qd=qd, qdd=qdd)


def time_optimal(robot: Robot, waypoints: np.ndarray, *,
                 start_velocity: np.ndarray | None = None,
                 start_acceleration: np.ndarray | None = None,
                 goal_velocity: np.ndarray | None = None,
                 goal_acceleration: np.ndarray | None = None,
                 duration: float | None = None) -> BaselineTrajectory:
    """The fastest jerk-limited trajectory through ``waypoints``, or one stretched to last
    ``duration`` seconds.

    Args:
        waypoints: Shape (W, dof), W ≥ 2, joint positions within the position limits.
        start_velocity, start_acceleration, goal_velocity, goal_acceleration: Shape
            (dof,), within the velocity and acceleration limits; zero by default.
            Interior waypoints are passed at rest.
        duration: None for the time-optimal trajectory. Otherwise the total duration T
            [s]: segment k gets T_k = T t*_k / Σ t*, in proportion to its time-optimal
            duration t*_k, as Ruckig's minimum duration.

    Raises:
        InvalidRequestError: for malformed waypoints or boundary states, naming the field.
        InfeasibleError: if ``duration`` is shorter than the time-optimal duration or
            cannot be met, or if Ruckig reports an error (named in the reason).
    """
    waypoints = _check_waypoints(robot, waypoints)
    zero = np.zeros(robot.dof)
    start = (_boundary(robot, start_velocity, 'start_velocity', robot.limits.velocity),
             _boundary(robot, start_acceleration, 'start_acceleration',
                       robot.limits.acceleration))
    goal = (_boundary(robot, goal_velocity, 'goal_velocity', robot.limits.velocity),
            _boundary(robot, goal_acceleration, 'goal_acceleration',
                      robot.limits.acceleration))
    n_segments = len(waypoints) - 1
    ends = [(waypoints[k], *(start if k == 0 else (zero, zero)),
             waypoints[k + 1], *(goal if k == n_segments - 1 else (zero, zero)))
            for k in range(n_segments)]
    otg = ruckig.Ruckig(robot.dof)
    segments = [_segment(robot, otg, k, *end) for k, end in enumerate(ends)]
    fastest = sum(segment.duration for segment in segments)

    if duration is not None:
        if not np.isfinite(duration) or duration <= 0:
            raise InvalidRequestError('duration', f'must be positive and finite, got {duration}')
        if duration < fastest - DURATION_TOLERANCE:
            raise InfeasibleError('duration', f'{duration:.6g} s is shorter than the '
                                              f'time-optimal {fastest:.6g} s')
        shares = ([segment.duration / fastest for segment in segments] if fastest > 0
                  else [1.0 / n_segments] * n_segments)
        segments = [_segment(robot, otg, k, *end, minimum_duration=duration * share)
                    for k, (end, share) in enumerate(zip(ends, shares))]
        achieved = sum(segment.duration for segment in segments)
        if abs(achieved - duration) > DURATION_TOLERANCE * max(1.0, duration):
            # Nonzero boundary states can rule out some longer profiles.
            raise InfeasibleError('duration', f'no jerk-limited profile lasts {duration:.6g} s; '
                                              f'the nearest lasts {achieved:.6g} s')

    waypoint_times = np.concatenate(([0.0], np.cumsum([s.duration for s in segments])))
    stops = len(waypoints) > 2
    message = 'Ruckig jerk-limited, ' + (
        'time-optimal' if duration is None
        else f'stretched to {duration:.6g} s (time-optimal {fastest:.6g} s)')
    if stops:
        message += ('; comes to rest at every interior waypoint (the Ruckig community '
                    'edition cannot pass waypoints with nonzero velocity)')
    logger.debug('%s: %.6g s over %d segments', message, waypoint_times[-1], n_segments)
    return BaselineTrajectory(duration=float(waypoint_times[-1]),
                              waypoint_times=waypoint_times, stops_at_waypoints=stops,
                              message=message, segments=tuple(segments))


def _segment(robot: Robot, otg: ruckig.Ruckig, index: int,
             q0: np.ndarray, v0: np.ndarray, a0: np.ndarray,
             q1: np.ndarray, v1: np.ndarray, a1: np.ndarray,
             minimum_duration: float | None = None) -> ruckig.Trajectory:
    """One Ruckig segment from state (q0, v0, a0) to (q1, v1, a1), each shape (dof,)."""
    lim = robot.limits
    inp = ruckig.InputParameter(robot.dof)
    inp.current_position, inp.current_velocity, inp.current_acceleration = q0, v0, a0
    inp.target_position, inp.target_velocity, inp.target_acceleration = q1, v1, a1
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = \
        lim.velocity, lim.acceleration, lim.jerk
    inp.synchronization = ruckig.Synchronization.Time
    inp.minimum_duration = minimum_duration
    trajectory = ruckig.Trajectory(robot.dof)
    where = f'the segment from waypoints[{index}] to waypoints[{index + 1}]'
    try:
        result = otg.calculate(inp, trajectory)
    except ruckig.RuckigError as error:
        # Ruckig raises on input it rejects instead of returning ErrorInvalidInput.
        raise InfeasibleError('waypoints', f'Ruckig {ruckig.Result.ErrorInvalidInput.name} '
                                           f'on {where}: {str(error).strip()}') from None
    # The offline calculation reports success as Working: the trajectory is complete.
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise InfeasibleError('waypoints', f'Ruckig {result.name} on {where}')
    # Only Ruckig Pro honours position limits, so check the community edition's profile
    # (it overshoots only when a boundary velocity or acceleration points outward).
    low = np.array([extremum.min for extremum in trajectory.position_extrema])
    high = np.array([extremum.max for extremum in trajectory.position_extrema])
    outside = (low < lim.position_min - 1e-9) | (high > lim.position_max + 1e-9)
    if np.any(outside):
        j = int(np.flatnonzero(outside)[0])
        raise InfeasibleError('waypoints', f'Ruckig {ruckig.Result.ErrorPositionalLimits.name} '
                                           f'on {where}: joint {robot.joint_names[j]} reaches '
                                           f'[{low[j]:.6g}, {high[j]:.6g}] rad, outside its '
                                           f'limits [{lim.position_min[j]:.6g}, '
                                           f'{lim.position_max[j]:.6g}]')
    return trajectory


def _check_waypoints(robot: Robot, waypoints) -> np.ndarray:
    try:
        array = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise InvalidRequestError('waypoints', 'must be an array of numbers') from None
    if array.ndim != 2 or array.shape[0] < 2:
        raise InvalidRequestError('waypoints', f'must have shape (W, {robot.dof}) with W >= 2, '
                                               f'got {array.shape}')
    return np.array([robot.check_configuration(q, f'waypoints[{i}]')
                     for i, q in enumerate(array)])


def _boundary(robot: Robot, values, name: str, limit: np.ndarray) -> np.ndarray:
    if values is None:
        return np.zeros(robot.dof)
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InvalidRequestError(name, 'must be a list of numbers') from None
    if array.shape != (robot.dof,) or not np.all(np.isfinite(array)):
        raise InvalidRequestError(name, f'must be {robot.dof} finite numbers')
    if np.any(np.abs(array) > limit):
        j = int(np.flatnonzero(np.abs(array) > limit)[0])
        raise InvalidRequestError(name, f'joint {robot.joint_names[j]}: {array[j]:.6g} '
                                        f'exceeds the limit {limit[j]:.6g}')
    return array
