"""Planning problems: waypoints, sectors, given/free conditions, and the decision vector
(thesis 3.1 and 3.4).

W waypoints split the motion into W − 1 sectors (eq. 3.1.3). At each waypoint the
position q, velocity q̇, acceleration q̈ and passing time t are given or free; free ones
are decision variables. Sector s runs from waypoint s to s + 1 for T_s = t_{s+1} − t_s
and is a B-spline with k free interior control points per joint (``spline``).

The decision vector x holds, in this order:

    for each sector s:     its interior control points, k × dof
    for each waypoint w:   q_w, q̇_w, q̈_w where free, dof each
    for each sector s:     T_s where it is not fixed by given passing times

A sector's duration is fixed when the passing times of both its ends are given. A run of
sectors between two given times is free inside, with the linear equality Σ T_s equal to
the time between them; a trailing run after the last given time is free, with optional
bounds on the total duration.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from energy_planner.errors import InvalidRequestError
from energy_planner.geometry import Obstacle
from energy_planner.robot import Robot
from energy_planner.trajectory import ik
from energy_planner.trajectory.energy import DEFAULT_SMOOTHING_W
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.quadrature import DEFAULT_POINTS
from energy_planner.trajectory.spline import (BOUNDARY_ROWS, DEFAULT_KNOT_PLACEMENT,
                                              KNOT_PLACEMENTS, SectorSpline)

# Free interior control points per sector and joint; chosen by the study in
# docs/BENCHMARKS.md ("control points").
DEFAULT_INTERIOR_CONTROL_POINTS = 5
# A rung that still improves the cost by 0.5 % has not settled (P3 of the reference
# problems: 28.14, 27.62, 27.48, 26.88 at k = 5, 8, 12, 16); measured against 0.01 on the
# optimality benchmark, where 0.01 stopped P3 at k = 12, 5.0 % above its best known optimum,
# and 0.003 reaches k = 16 within 2.7 % (docs/BENCHMARKS.md, "Plan quality").
DEFAULT_REFINEMENT_TOLERANCE = 0.003
DEFAULT_HULL_REFINEMENT = 2
MIN_SECTOR_DURATION_S = 0.01
MAX_SECTOR_DURATION_S = 1000.0
DEFAULT_COLLISION_MARGIN_M = 0.02
# The trajectory solvers: the product's SQP, and NLopt's SLSQP (``optimizer``).
SOLVERS = ('sqp', 'slsqp')
DEFAULT_SOLVER = 'sqp'


@dataclass(frozen=True)
class Waypoint:
    """A joint-space waypoint. ``None`` marks a free condition.

    Attributes:
        position: q, shape (dof,); None (free) is allowed at interior waypoints only.
        velocity: q̇, shape (dof,) or a scalar that broadcasts; default 0 (given).
        acceleration: q̈, likewise.
        time: Passing time [s] of an interior waypoint; None (free) by default. The first
            waypoint passes at 0 and the last at the problem's duration.
        position_guess: Initial guess for a free position.
    """

    position: np.ndarray | None
    velocity: np.ndarray | float | None = 0.0
    acceleration: np.ndarray | float | None = 0.0
    time: float | None = None
    position_guess: np.ndarray | None = None


@dataclass(frozen=True)
class TaskSpaceWaypoint:
    """A waypoint given as the tool frame's pose in the base frame (thesis Fig. 3.2).

    Attributes:
        pose: The tool pose.
        twist: Tool-frame twist (linear, angular), shape (6,); None = free; default 0.
        accel: Tool-frame spatial acceleration, shape (6,); None = free; default 0. Given
            only together with a given twist (thesis 3.1).
        time: As for :class:`Waypoint`.
    """

    pose: pin.SE3
    twist: np.ndarray | None = dataclasses.field(default_factory=lambda: np.zeros(6))
    accel: np.ndarray | None = dataclasses.field(default_factory=lambda: np.zeros(6))
    time: float | None = None


@dataclass(frozen=True)
class Duration:
    """The motion's total duration: given (``value``), free, or free within bounds."""

    value: float | None = None
    minimum: float | None = None
    maximum: float | None = None

    @classmethod
    def given(cls, value: float) -> 'Duration':
        return cls(value=value)

    @classmethod
    def free(cls) -> 'Duration':
        return cls()

    @classmethod
    def bounded(cls, minimum: float, maximum: float) -> 'Duration':
        return cls(minimum=minimum, maximum=maximum)


@dataclass(frozen=True)
class SolverOptions:
    """Discretization and solver settings.

    Attributes:
        interior_control_points: k, free control points per sector and joint.
        quadrature_points: Gauss–Legendre points per sector.
        time_budget_s: Wall-clock limit of one plan.
        smoothing_w: ε of the smooth max(·, 0) in the energy-loss integrands [W], or None
            for the objective's own (``TrajectoryProblem.smoothing_w``).
        starts: Number of initial guesses tried while the budget lasts (the cost landscape
            has several basins; ``trajectory.starts``); the best feasible result wins.
        hull_refinement: Knots inserted per knot span, plus one, before the convex-hull
            bounds on position and velocity are taken (``SectorSpline.hull_matrix``); 1 is
            the plain control polygon of thesis eq. 3.2.9.
        check_collisions: Keep every checked pair of the robot's collision model (and
            the problem's obstacles) at least ``collision_margin_m`` apart
            (``trajectory.collision``); without effect for a robot without a model (e.g.
            one built from the limits and motors of a problem file), so on by default
            for every robot that ships one: a plan that collides is worse than none.
        collision_margin_m: The clearance margin m [m], in (0, 1].
        solver: ``sqp``, the product's sequential quadratic programming (``sqp``; the
            duration objective, linear, ends by SLSQP from the SQP's point), or
            ``slsqp``, NLopt's SLSQP (the thesis's method).
        knot_placement: ``chebyshev-lobatto``, knots dense at each sector's ends, or
            ``uniform``, the thesis's (``spline.clamped_knots``).
        max_interior_control_points: Refine the plan's splines up to this many interior
            control points while the cost improves by ``refinement_tolerance`` or more
            per rung (``resolution``); 0 (the default) or k: no refinement.
        refinement_tolerance: Relative cost improvement of a rung below which the
            refinement stops, in (0, 1).
    """

    interior_control_points: int = DEFAULT_INTERIOR_CONTROL_POINTS
    quadrature_points: int = DEFAULT_POINTS
    time_budget_s: float = 10.0
    smoothing_w: float | None = None
    starts: int = 1
    hull_refinement: int = DEFAULT_HULL_REFINEMENT
    check_collisions: bool = True
    collision_margin_m: float = DEFAULT_COLLISION_MARGIN_M
    solver: str = DEFAULT_SOLVER
    knot_placement: str = DEFAULT_KNOT_PLACEMENT
    max_interior_control_points: int = 0
    refinement_tolerance: float = DEFAULT_REFINEMENT_TOLERANCE

    def __post_init__(self):
        if not 1 <= self.interior_control_points <= 64:
            raise InvalidRequestError('options.interior_control_points', 'must be in 1..64')
        if not 2 <= self.quadrature_points <= 200:
            raise InvalidRequestError('options.quadrature_points', 'must be in 2..200')
        if not (np.isfinite(self.time_budget_s) and self.time_budget_s > 0):
            raise InvalidRequestError('options.time_budget_s', 'must be > 0')
        if self.smoothing_w is not None and not (np.isfinite(self.smoothing_w) and
                                                 self.smoothing_w > 0):
            raise InvalidRequestError('options.smoothing_w', 'must be > 0')
        if not 1 <= self.starts <= 64:
            raise InvalidRequestError('options.starts', 'must be in 1..64')
        if not 1 <= self.hull_refinement <= 32:
            raise InvalidRequestError('options.hull_refinement', 'must be in 1..32')
        if not isinstance(self.check_collisions, bool):
            raise InvalidRequestError('options.check_collisions', 'must be true or false')
        if not (isinstance(self.collision_margin_m, (int, float)) and
                0.0 < self.collision_margin_m <= 1.0):
            raise InvalidRequestError('options.collision_margin_m', 'must be in (0, 1] m')
        if self.solver not in SOLVERS:
            raise InvalidRequestError('options.solver', f'must be one of {", ".join(SOLVERS)}, '
                                                        f'got {self.solver!r}')
        if not (self.max_interior_control_points == 0 or
                self.interior_control_points <= self.max_interior_control_points <= 64):
            raise InvalidRequestError('options.max_interior_control_points',
                                      'must be 0 (no refinement) or in '
                                      f'{self.interior_control_points}..64 (at least '
                                      f'interior_control_points)')
        if not (np.isfinite(self.refinement_tolerance) and
                0.0 < self.refinement_tolerance < 1.0):
            raise InvalidRequestError('options.refinement_tolerance', 'must be in (0, 1)')
        if self.knot_placement not in KNOT_PLACEMENTS:
            raise InvalidRequestError('options.knot_placement',
                                      f'must be one of {", ".join(KNOT_PLACEMENTS)}, '
                                      f'got {self.knot_placement!r}')


@dataclass(frozen=True)
class TrajectoryProblem:
    """A validated energy-optimal point-to-point problem in joint space.

    Construction checks every field and raises InvalidRequestError naming the field.
    ``robot`` already carries the payload (``Robot.with_payload``). ``obstacles`` are
    static boxes and cylinders in the world frame that this motion avoids in addition to
    those of the robot's collision model (which it needs).
    """

    robot: Robot
    waypoints: tuple[Waypoint, ...]
    objective: Objective = Objective.EFFORT
    duration: Duration = Duration.free()
    options: SolverOptions = SolverOptions()
    obstacles: tuple[Obstacle, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, 'waypoints', tuple(_validate_waypoints(self.robot,
                                                                         self.waypoints)))
        _validate_duration(self.duration, self.waypoints)
        if not isinstance(self.objective, Objective):
            raise InvalidRequestError('objective', f'unknown objective {self.objective!r}')
        if self.objective is Objective.TIME and self.duration.value is not None:
            raise InvalidRequestError('objective', 'minimizing time needs a free or bounded '
                                                   'duration')
        object.__setattr__(self, 'obstacles', tuple(self.obstacles))
        for i, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, Obstacle):
                raise InvalidRequestError(f'obstacles[{i}]', 'must be a geometry.Obstacle')
        if self.obstacles and self.robot.collision is None:
            raise InvalidRequestError('obstacles', f'robot {self.robot.robot_id!r} has no '
                                                   f'collision model to check them against')

    @property
    def checks_collisions(self) -> bool:
        """Whether plans keep the collision margin (a model and the option on)."""
        return self.options.check_collisions and self.robot.collision is not None

    @property
    def n_sectors(self) -> int:
        return len(self.waypoints) - 1

    @property
    def smoothing_w(self) -> float:
        """ε of the energy-loss integrands [W]: ``options.smoothing_w``, or the objective's
        default (``energy.DEFAULT_SMOOTHING_W``; the per-joint one for the objectives
        without σ)."""
        if self.options.smoothing_w is not None:
            return self.options.smoothing_w
        return DEFAULT_SMOOTHING_W.get(self.objective, DEFAULT_SMOOTHING_W[Objective.ENERGY_LOSS])

    @cached_property
    def spline(self) -> SectorSpline:
        return SectorSpline(self.options.interior_control_points, self.options.knot_placement)

    @cached_property
    def layout(self) -> 'DecisionLayout':
        return DecisionLayout(self)

    def with_duration(self, duration: Duration) -> 'TrajectoryProblem':
        return dataclasses.replace(self, duration=duration)


def _vector(value, dof: int, field: str) -> np.ndarray:
    try:
        array = np.broadcast_to(np.asarray(value, dtype=float), (dof,)).copy()
    except (TypeError, ValueError):
        raise InvalidRequestError(field, f'must be {dof} numbers') from None
    if not np.all(np.isfinite(array)):
        raise InvalidRequestError(field, 'contains NaN or inf')
    return array


def _validate_waypoints(robot: Robot, waypoints) -> list[Waypoint]:
    waypoints = list(waypoints)
    if len(waypoints) < 2:
        raise InvalidRequestError('waypoints', f'needs at least 2, got {len(waypoints)}')
    limits, dof = robot.limits, robot.dof
    out = []
    for w, wp in enumerate(waypoints):
        name = f'waypoints[{w}]'
        if not isinstance(wp, Waypoint):
            raise InvalidRequestError(name, 'must be a joint-space Waypoint (resolve task-space '
                                            'waypoints first)')
        interior = 0 < w < len(waypoints) - 1
        if wp.position is None:
            if not interior:
                raise InvalidRequestError(f'{name}.position',
                                          'the first and last positions must be given')
            position = None
        else:
            position = robot.check_configuration(wp.position, f'{name}.position')
        guess = None
        if wp.position_guess is not None:
            guess = robot.check_configuration(wp.position_guess, f'{name}.position_guess')
        velocity = acceleration = None
        if wp.velocity is not None:
            velocity = _vector(wp.velocity, dof, f'{name}.velocity')
            j = np.flatnonzero(np.abs(velocity) > limits.velocity)
            if j.size:
                raise InvalidRequestError(f'{name}.velocity',
                                          f'{robot.joint_names[j[0]]} exceeds its velocity limit')
        if wp.acceleration is not None:
            acceleration = _vector(wp.acceleration, dof, f'{name}.acceleration')
            j = np.flatnonzero(np.abs(acceleration) > limits.acceleration)
            if j.size:
                raise InvalidRequestError(
                    f'{name}.acceleration',
                    f'{robot.joint_names[j[0]]} exceeds its acceleration limit')
        time = wp.time
        if time is not None:
            if not interior:
                raise InvalidRequestError(
                    f'{name}.time', 'only interior waypoints take a passing time; the first '
                                    'passes at 0 and the last at the duration')
            if not np.isfinite(time) or time <= 0:
                raise InvalidRequestError(f'{name}.time', f'must be finite and > 0, got {time}')
            time = float(time)
        out.append(Waypoint(position, velocity, acceleration, time, guess))
    times = [wp.time for wp in out if wp.time is not None]
    if any(b <= a for a, b in zip(times, times[1:])):
        raise InvalidRequestError('waypoints', 'given passing times must increase')
    return out


def _validate_duration(duration: Duration, waypoints) -> None:
    last_given = max((wp.time for wp in waypoints if wp.time is not None), default=0.0)
    for field in ('value', 'minimum', 'maximum'):
        value = getattr(duration, field)
        if value is not None and (not np.isfinite(value) or value <= 0):
            raise InvalidRequestError(f'duration.{field}', f'must be finite and > 0, got {value}')
    if duration.value is not None:
        if duration.minimum is not None or duration.maximum is not None:
            raise InvalidRequestError('duration', 'a given duration takes no bounds')
        if duration.value <= last_given:
            raise InvalidRequestError('duration.value', 'must exceed every given passing time')
    if duration.minimum is not None and duration.maximum is not None and \
            duration.minimum > duration.maximum:
        raise InvalidRequestError('duration.minimum', 'must not exceed duration.maximum')
    if duration.maximum is not None and duration.maximum <= last_given:
        raise InvalidRequestError('duration.maximum', 'must exceed every given passing time')


def resolve_task_space(robot: Robot, waypoints) -> list[Waypoint]:
    """Joint-space waypoints for a mix of :class:`Waypoint` and :class:`TaskSpaceWaypoint`.

    Each task-space pose goes through inverse kinematics seeded from the neighbouring
    waypoint (the previous one once resolved, else the next joint-space one), so that
    consecutive waypoints stay on one IK branch; then q̇ = J⁻¹ V and q̈ = J⁻¹ (V̇ − J̇ q̇)
    (thesis 3.1).

    Raises:
        InfeasibleError: an unreachable pose.
        InvalidRequestError: a given acceleration with a free twist.
    """
    waypoints = list(waypoints)
    if not waypoints:
        return []
    joint = [wp.position if isinstance(wp, Waypoint) else None for wp in waypoints]
    fallback = next((q for q in joint if q is not None), None)
    mid = (robot.limits.position_min + robot.limits.position_max) / 2.0
    out = []
    for w, wp in enumerate(waypoints):
        name = f'waypoints[{w}]'
        if isinstance(wp, Waypoint):
            out.append(wp)
            continue
        if wp.accel is not None and wp.twist is None:
            raise InvalidRequestError(f'{name}.accel',
                                      'a given acceleration needs a given twist (thesis 3.1)')
        previous = out[-1].position if out and out[-1].position is not None else None
        following = next((q for q in joint[w + 1:] if q is not None), None)
        seed = next((q for q in (previous, following, fallback) if q is not None), mid)
        q = ik.solve_ik(robot, wp.pose, np.asarray(seed, dtype=float), field=f'{name}.pose')
        qd = None if wp.twist is None else ik.joint_velocity(robot, q, np.asarray(wp.twist),
                                                             field=f'{name}.twist')
        qdd = None
        if wp.accel is not None:
            qdd = ik.joint_acceleration(robot, q, qd, np.asarray(wp.accel),
                                        field=f'{name}.accel')
        out.append(Waypoint(q, qd, qdd, wp.time))
    return out


def rest_to_rest_time(robot: Robot, q0: np.ndarray, q1: np.ndarray) -> float:
    """Lower bound on the duration of a rest-to-rest move under the velocity and
    acceleration limits: per joint, the bang-bang profile's time
    max(2√(Δq/a), Δq/v + v/a) where the velocity limit is reached."""
    dq = np.abs(q1 - q0)
    v, a = robot.limits.velocity, robot.limits.acceleration
    per_joint = np.where(dq * a <= v * v, 2.0 * np.sqrt(dq / a), dq / v + v / a)
    return float(per_joint.max())


class DecisionLayout:
    """Where each condition lives in the decision vector x, and the map from x to each
    sector's reduced coordinates (``spline``) y_s = (vec z_s, T_s) with its Jacobian.
    """

    def __init__(self, problem: TrajectoryProblem):
        self.problem = problem
        dof, k = problem.robot.dof, problem.options.interior_control_points
        self.dof = dof
        self.n_interior = k
        self.n_reduced = k + 2 * BOUNDARY_ROWS
        waypoints = problem.waypoints
        n_sectors = problem.n_sectors
        index = 0

        def take(size):
            nonlocal index
            block = slice(index, index + size)
            index += size
            return block

        self.interior = [take(k * dof) for _ in range(n_sectors)]
        self.position = [take(dof) if wp.position is None else None for wp in waypoints]
        self.velocity = [take(dof) if wp.velocity is None else None for wp in waypoints]
        self.acceleration = [take(dof) if wp.acceleration is None else None for wp in waypoints]

        # Passing times: t_0 = 0, interior ones as given, the last = the given duration.
        times = [0.0] + [wp.time for wp in waypoints[1:-1]] + [problem.duration.value]
        self.given_times = times
        self.fixed_duration = [
            times[s + 1] - times[s] if times[s] is not None and times[s + 1] is not None
            else None for s in range(n_sectors)]
        self.duration = [take(1).start if fixed is None else None
                         for fixed in self.fixed_duration]
        self.size = index

        # Runs of free durations between two given times: Σ T_s = t_b − t_a.
        self.time_equalities = []          # (sector indices, required sum)
        run_start = 0
        for w in range(1, len(waypoints)):
            if times[w] is not None:
                sectors = list(range(run_start, w))
                if len(sectors) > 1:
                    self.time_equalities.append((sectors, times[w] - times[run_start]))
                run_start = w

    # --- the map x → y_s ------------------------------------------------------------

    def sector_duration(self, x: np.ndarray, s: int) -> float:
        i = self.duration[s]
        return float(x[i]) if i is not None else self.fixed_duration[s]

    def durations(self, x: np.ndarray) -> np.ndarray:
        return np.array([self.sector_duration(x, s) for s in range(self.problem.n_sectors)])

    def _end_rows(self, s: int):
        """The rows of z_s at each end of sector s: (waypoint, (row of q, row of T q̇,
        row of T² q̈)) for its first and its last waypoint."""
        m = self.n_reduced
        return ((s, (0, 1, 2)), (s + 1, (m - 1, m - 2, m - 3)))

    def sector_curve(self, x: np.ndarray, s: int) -> tuple[np.ndarray, float]:
        """z_s (m, dof) and T_s: the reduced control points and duration of sector s,

            vec z_s = c ⊙ T_s^p,   c_e = x[source_e] (or the given condition), p_e ∈ {0, 1, 2}

        (``_sector_maps``: rows of q, T q̇ and T² q̈ at each end, interior control points)."""
        condition, scale, T = self._sector_entries(x, s)
        return (condition * scale).reshape(self.n_reduced, self.dof), T

    def sector_state(self, x: np.ndarray, s: int) -> tuple[np.ndarray, float, np.ndarray]:
        """z_s (m, dof), T_s (``sector_curve``), and ∂y_s/∂x of shape
        (m·dof + 1, len(x)), where y_s = (vec z_s row-major, T_s):
        ∂(c_e T^p_e)/∂x[source_e] = T^p_e and, where T_s is free, ∂/∂T_s = p_e T^(p_e − 1) c_e."""
        condition, scale, T = self._sector_entries(x, s)
        source, _, power = self._sector_maps[s]
        jac = np.zeros((len(source) + 1, self.size))
        free = np.flatnonzero(source >= 0)
        jac[free, source[free]] = scale[free]
        t_col = self.duration[s]
        if t_col is not None:
            jac[-1, t_col] = 1.0
            jac[:-1, t_col] = np.array([0.0, 1.0, 2.0 * T])[power] * condition
        return (condition * scale).reshape(self.n_reduced, self.dof), T, jac

    def _sector_entries(self, x: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(c, T_s^p, T_s) of the entries of vec z_s (``sector_curve``)."""
        T = self.sector_duration(x, s)
        source, given, power = self._sector_maps[s]
        condition = np.where(source >= 0, x[np.maximum(source, 0)], given)
        return condition, np.array([1.0, T, T * T])[power], T

    @cached_property
    def _sector_maps(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per sector, per entry e of vec z_s (row-major): the column of x it takes
        (−1 for a given condition), the given value (0 where x gives it), and the power p
        of T_s it is scaled by (q: 0, T q̇: 1, T² q̈: 2; interior control points: 0)."""
        dof, m, b = self.dof, self.n_reduced, BOUNDARY_ROWS
        out = []
        for s in range(self.problem.n_sectors):
            source = np.full((m, dof), -1)
            given = np.zeros((m, dof))
            power = np.zeros((m, dof), int)
            for w, rows in self._end_rows(s):
                for row, which, p in zip(rows, ('position', 'velocity', 'acceleration'),
                                         (0, 1, 2)):
                    block = getattr(self, which)[w]
                    if block is not None:
                        source[row] = np.arange(block.start, block.stop)
                    else:
                        given[row] = getattr(self.problem.waypoints[w], which)
                    power[row] = p
            interior = self.interior[s]
            source[b:m - b] = np.arange(interior.start, interior.stop).reshape(-1, dof)
            out.append((source.ravel(), given.ravel(), power.ravel()))
        return out

    def sector_columns(self, s: int) -> np.ndarray:
        """The columns of x that y_s depends on (those where ``sector_state``'s ∂y_s/∂x
        may be nonzero), increasing: the interior control points of sector s, the free
        conditions of its two waypoints, and its duration where free."""
        return self._sector_columns[s]

    @cached_property
    def _sector_columns(self) -> list[np.ndarray]:
        return [np.unique(np.r_[source[source >= 0], [] if t_col is None else [t_col]]
                          ).astype(int)
                for (source, _, _), t_col in zip(self._sector_maps, self.duration)]

    def reduced(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """z_s of every sector (``sector_curve``), each (m, dof): with ``durations(x)``, the
        trajectory of x, which ``warm_start`` takes."""
        return tuple(self.sector_curve(x, s)[0] for s in range(self.problem.n_sectors))

    # --- initial guess and bounds ------------------------------------------------------

    def initial_guess(self) -> np.ndarray:
        """A smooth start: positions of free waypoints between their neighbours, sector
        durations in proportion to rest-to-rest minimum times (twice those where the
        total is free), velocities by finite differences, zero accelerations, interior
        control points evenly between the boundary ones. Computed once per layout (a plan
        asks for it up to three times); each call returns a copy."""
        return self._initial_guess.copy()

    @cached_property
    def _initial_guess(self) -> np.ndarray:
        problem, robot = self.problem, self.problem.robot
        waypoints = problem.waypoints
        x = np.zeros(self.size)
        positions = _guess_positions(waypoints)
        for w, block in enumerate(self.position):
            if block is not None:
                x[block] = positions[w]
        estimate = np.array([max(rest_to_rest_time(robot, positions[s], positions[s + 1]), 0.1)
                             for s in range(problem.n_sectors)])
        durations = self._guess_durations(estimate)
        for s, i in enumerate(self.duration):
            if i is not None:
                x[i] = durations[s]
        for w, block in enumerate(self.velocity):
            if block is not None:
                lo, hi = max(w - 1, 0), min(w + 1, len(waypoints) - 1)
                span = durations[lo:hi].sum()
                qd = (positions[hi] - positions[lo]) / span
                x[block] = np.clip(qd, -0.5 * robot.limits.velocity, 0.5 * robot.limits.velocity)
        for s, block in enumerate(self.interior):
            z, _ = self.sector_curve(x, s)
            x[block] = problem.spline.initial_interior(z[:BOUNDARY_ROWS],
                                                       z[-BOUNDARY_ROWS:]).ravel()
        return x

    def warm_start(self, reduced, durations: np.ndarray) -> np.ndarray:
        """x for this problem from a trajectory through the same waypoints (its reduced
        coordinates per sector and sector durations), uniformly time-scaled to this
        problem's duration when that is given.

        A uniform time scaling t → αt keeps every normalized-time spline q̃(s), so the
        reduced coordinates z (which hold q, T q̇, T² q̈) stay as they are; only the
        durations scale by α and the physical waypoint derivatives by 1/α and 1/α². This
        is the continuation in T of thesis 4.3.3: neighbouring execution times start from
        each other's optimum.
        """
        problem, b = self.problem, BOUNDARY_ROWS
        if len(reduced) != problem.n_sectors:
            raise ValueError('the warm start has another number of sectors')
        durations = np.asarray(durations, dtype=float)
        total = problem.duration.value
        alpha = 1.0 if total is None else total / durations.sum()
        durations = durations * alpha
        for sectors, run_total in self.time_equalities:
            durations[sectors] *= run_total / durations[sectors].sum()
        x = np.zeros(self.size)
        for s, i in enumerate(self.duration):
            if i is not None:
                x[i] = durations[s]
        for w in range(len(problem.waypoints)):
            # Waypoint w starts sector w (the last one ends sector w − 1).
            s, first = (w, True) if w < problem.n_sectors else (w - 1, False)
            z, T = reduced[s], durations[s]
            rows = (0, 1, 2) if first else (-1, -2, -3)
            for block, row, power in ((self.position[w], rows[0], 0),
                                      (self.velocity[w], rows[1], 1),
                                      (self.acceleration[w], rows[2], 2)):
                if block is not None:
                    x[block] = z[row] / T ** power
        spline = problem.spline
        for s, block in enumerate(self.interior):
            z = np.asarray(reduced[s])
            if len(z) == self.n_reduced:
                x[block] = z[b:-b].ravel()
            else:   # another number of control points: least squares on the same curve
                s_fit = np.linspace(0.0, 1.0, 4 * self.n_reduced)
                old = SectorSpline(len(z) - 2 * b, spline.placement)
                target = old.evaluation_matrix(s_fit, 0) @ z
                x[block] = spline.fit_interior(s_fit, target, z[:b], z[-b:]).ravel()
        return x

    def _guess_durations(self, estimate: np.ndarray) -> np.ndarray:
        problem = self.problem
        durations = np.where([d is None for d in self.fixed_duration], 2.0 * estimate,
                             [d or 0.0 for d in self.fixed_duration])
        for sectors, total in self.time_equalities:
            durations[sectors] = total * estimate[sectors] / estimate[sectors].sum()
        trailing = self._trailing_sectors()
        if trailing:
            lo, hi = problem.duration.minimum, problem.duration.maximum
            fixed_part = durations.sum() - durations[trailing].sum()
            total = durations.sum()
            target = np.clip(total, lo if lo is not None else 0.0,
                             hi if hi is not None else np.inf)
            if target != total and target > fixed_part:
                durations[trailing] *= (target - fixed_part) / durations[trailing].sum()
        return durations

    def _trailing_sectors(self) -> list[int]:
        """Free sectors after the last given passing time (only when the duration is not
        given)."""
        if self.given_times[-1] is not None:
            return []
        last = max(w for w, t in enumerate(self.given_times) if t is not None)
        return list(range(last, self.problem.n_sectors))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds on x: joint limits for free waypoint positions, velocity and
        acceleration limits for free waypoint derivatives, [MIN, MAX]_SECTOR_DURATION_S
        for free durations. Interior control points are unbounded: the position hull rows
        hold the curve within the joint limits, and a control point may lie beyond a
        limit that the curve itself keeps (bounding it by the limit excludes plans that
        ride the limit)."""
        limits = self.problem.robot.limits
        lower, upper = np.full(self.size, -np.inf), np.full(self.size, np.inf)
        for blocks, lo, hi in ((self.position, limits.position_min, limits.position_max),
                               (self.velocity, -limits.velocity, limits.velocity),
                               (self.acceleration, -limits.acceleration, limits.acceleration)):
            for block in blocks:
                if block is not None:
                    lower[block], upper[block] = lo, hi
        for i in self.duration:
            if i is not None:
                lower[i], upper[i] = MIN_SECTOR_DURATION_S, MAX_SECTOR_DURATION_S
        return lower, upper

    def duration_constraints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Linear time constraints: equalities A_eq x = b_eq (given passing times) and
        inequalities A_in x ≤ b_in (bounds on a free total duration)."""
        a_eq, b_eq = [], []
        for sectors, total in self.time_equalities:
            row = np.zeros(self.size)
            row[[self.duration[s] for s in sectors]] = 1.0
            a_eq.append(row)
            b_eq.append(total)
        a_in, b_in = [], []
        trailing = self._trailing_sectors()
        if trailing:
            fixed = sum(d for d in self.fixed_duration if d is not None)
            free_eq = sum(total for _, total in self.time_equalities)
            row = np.zeros(self.size)
            row[[self.duration[s] for s in trailing]] = 1.0
            constant = fixed + free_eq        # time of the last given waypoint
            if self.problem.duration.maximum is not None:
                a_in.append(row)
                b_in.append(self.problem.duration.maximum - constant)
            if self.problem.duration.minimum is not None:
                a_in.append(-row)
                b_in.append(constant - self.problem.duration.minimum)
        return (np.array(a_eq).reshape(-1, self.size), np.array(b_eq),
                np.array(a_in).reshape(-1, self.size), np.array(b_in))


def _guess_positions(waypoints) -> list[np.ndarray]:
    """Given positions, and free ones from their guess or between the nearest given ones."""
    given = [w for w, wp in enumerate(waypoints) if wp.position is not None]
    out = []
    for w, wp in enumerate(waypoints):
        if wp.position is not None:
            out.append(wp.position)
        elif wp.position_guess is not None:
            out.append(wp.position_guess)
        else:
            before = max(g for g in given if g < w)
            after = min(g for g in given if g > w)
            alpha = (w - before) / (after - before)
            out.append((1 - alpha) * waypoints[before].position +
                       alpha * waypoints[after].position)
    return out

