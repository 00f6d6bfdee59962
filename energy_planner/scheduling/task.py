"""A task's canonical form and its cache key (thesis 4.1: a robot-task pair).

A task is what a robot has to do, independent of how long it may take: the robot (with
its payload, base pose and collision model, by ``Robot.model_hash``), the waypoints with
their given and free conditions, the obstacles of the request, and the objective. Its key
adds the solver settings that shape the optimal costs, the clearance margin among them
where collisions are checked. Floats are rounded to ``KEY_DECIMALS`` decimals before hashing, so that
formatting noise below 10⁻⁹ (rad, rad/s, s) does not change the key, and the canonical
form is serialized with sorted keys, so that field order does not either.
"""
from __future__ import annotations

import hashlib
import json

import numpy as np

from energy_planner.trajectory.problem import TrajectoryProblem

KEY_DECIMALS = 9


def _rounded(value):
    if value is None:
        return None
    return [round(float(v), KEY_DECIMALS) + 0.0 for v in np.atleast_1d(value)]


def canonical_task(problem: TrajectoryProblem) -> dict:
    """The task of ``problem`` as plain data (its duration is not part of it)."""
    return {
        'robot': problem.robot.model_hash,
        'objective': problem.objective.value,
        'waypoints': [{'position': _rounded(wp.position), 'velocity': _rounded(wp.velocity),
                       'acceleration': _rounded(wp.acceleration),
                       'time': None if wp.time is None else _rounded(wp.time)[0]}
                      for wp in problem.waypoints],
        # The request's own obstacles (the cell's are in the robot's collision model).
        'obstacles': sorted([o.name, o.kind, _rounded(o.pose.homogeneous.ravel()),
                             _rounded(o.size)] for o in problem.obstacles),
    }


def _digest(data) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def task_hash(problem: TrajectoryProblem) -> str:
    return _digest(canonical_task(problem))


def cache_key(problem: TrajectoryProblem) -> str:
    """``<robot model>/<task>/<objective>/<solver settings>`` for the cost-model cache."""
    options = problem.options
    settings = {'knots': options.knot_placement,
                'interior_control_points': options.interior_control_points,
                'max_interior_control_points': options.max_interior_control_points,
                'refinement_tolerance': options.refinement_tolerance,
                'quadrature_points': options.quadrature_points,
                'smoothing_w': problem.smoothing_w, 'hull_refinement': options.hull_refinement,
                'collision_margin_m': options.collision_margin_m
                if problem.checks_collisions else None, 'solver': options.solver,
                'starts': options.starts}
    return '/'.join((problem.robot.model_hash, task_hash(problem), problem.objective.value,
                     _digest(settings)))
