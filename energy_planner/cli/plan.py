"""``energy-planner plan PROBLEMS --id ID``: solve one problem of a problem file.

``plan`` loads the problem file (``problem_file``), solves problem ID and prints a report:
status, exact cost, duration, waypoint times, solver figures, the largest limit ratios,
the boundary error and, unless ``--no-baseline``, the Ruckig time-optimal reference
through the same waypoints (``trajectory.comparison``). ``--duration`` replaces the
file's duration; the solver options default to those of ``SolverOptions``.

Exit status: 0 the plan succeeded; 1 it failed (its status is not ``success``: infeasible,
timeout, not converged); 2 bad input (a malformed or unreadable file, an unknown id, an
invalid option, an unreachable task-space pose), reported as ``error: <message>`` on
stderr, without a traceback. With exit status 2 no ``--json`` or ``--plot`` file is
written (except when writing one of them fails); with 0 or 1 the ``--json`` file is, and
the ``--plot`` file whenever the result has a trajectory.

JSON format (``--json FILE``), one object, stable for scripts::

    {
      "id":             str,            the problem id
      "success":        bool,           status == success
      "message":        str,            why the solver stopped, or why the plan failed
      "objective":      str,            "effort" | "energy_loss" | "energy_loss_shared_bus"
      "cost":           float | null,   exact cost of the plan (PlanResult.cost: the referee
                                        of ``trajectory.evaluate`` on 2001 uniform samples);
                                        N² m² s for effort, J for the energy losses
      "duration":       float | null,   total duration [s]
      "solve_time_s":   float,          wall-clock time of the plan [s]
      "iterations":     int,            objective evaluations
      "start":          str,            the start the plan came from (PlanResult.start)
      "waypoint_times": [float, ...],   passing time of each waypoint [s], shape (W,)
      "limits":         {"torque", "velocity", "acceleration", "position"} | null,
                                        the largest |value| / limit of each kind over the
                                        referee's samples (``evaluate.LimitRatios``)
      "baseline":       {"available": bool, "message": str,
                         "time_optimal_duration_s", "time_optimal_cost",
                         "equal_duration_cost", "time_optimal_torque_ratio": float | null}
                        | null,         the fields of ``comparison.BaselineComparison``;
                                        null with --no-baseline
      "t":   [float, ...],              sample times [s], shape (N,)
      "q":   [[float] * dof, ...],      joint positions [rad], shape (N, dof)
      "qd":  [[float] * dof, ...],      joint velocities [rad/s], shape (N, dof)
      "qdd": [[float] * dof, ...],      joint accelerations [rad/s²], shape (N, dof)
      "tau": [[float] * dof, ...]       joint torques [N m] by ``evaluate.joint_torques``,
                                        shape (N, dof)
    }

Columns are in the robot's joint order. The samples are t_i = i · period from 0 for as
long as t_i < duration, then t = duration exactly: every step is the sample period except
the last, which lies in (0, period] (a remainder below 1e-9 of a period is merged into
the step before it, so that the times stay strictly increasing). A number that is not
available (the cost of a plan without a trajectory, a baseline figure that could not be
computed) is null. A failed plan without a trajectory has empty "t", "q", "qd", "qdd",
"tau" and "waypoint_times" and a null "limits"; a failed plan that carries its best
trajectory (e.g. one that violates a limit by the independent check) has it sampled as
usual.
"""
from __future__ import annotations

import dataclasses
import json
import logging
import math
import sys
from pathlib import Path

import numpy as np

from energy_planner.cli.common import (COST_UNITS, EXIT_PLAN_FAILED, EXIT_SUCCESS,
                                       add_problem_arguments, add_solver_arguments,
                                       duration_argument, fmt, positive_seconds, problem_spec,
                                       solver_options, write)
from energy_planner.errors import InvalidRequestError

log = logging.getLogger(__name__)

DEFAULT_SAMPLE_PERIOD_S = 0.002
# More samples than this is a typo in --sample-period, not a wish.
MAX_SAMPLES = 10_000_000


def add_parser(commands, parents) -> None:
    parser = commands.add_parser('plan', parents=parents, help='solve one problem of a file',
                                 description='Solve one problem of a problem file.')
    add_problem_arguments(parser, 'problem id in the file')
    parser.add_argument('--duration', type=duration_argument, default=None, metavar='SECONDS|free',
                        help="total duration, or 'free' (default: the file's)")
    add_solver_arguments(parser, 'wall-clock limit of the plan')
    parser.add_argument('--sample-period', type=positive_seconds,
                        default=DEFAULT_SAMPLE_PERIOD_S, metavar='S',
                        help='sample period of --json and --plot [s] (default %(default)s)')
    parser.add_argument('--plot', type=Path, metavar='FILE.png',
                        help='plot q, qd, qdd and tau per joint')
    parser.add_argument('--json', type=Path, metavar='FILE',
                        help='write the result and the sampled trajectory as JSON')
    parser.add_argument('--no-baseline', action='store_true',
                        help='skip the Ruckig time-optimal comparison')
    parser.set_defaults(run=run)


def run(args) -> int:
    # The core is imported here so that `energy-planner --help` stays quick.
    from energy_planner.trajectory.comparison import compare
    from energy_planner.trajectory.optimizer import plan

    spec = problem_spec(args)
    options = solver_options(args)
    problem = spec.problem(options, args.duration)
    log.debug('planning %s of %s: %s, %d waypoints, duration %s, %s', spec.problem_id,
              args.file, problem.objective.value, len(problem.waypoints), problem.duration,
              options)

    def feedback(progress):
        # Every evaluation would flood the log; every 50th shows the solver is moving.
        if progress.iteration % 50 == 0:
            log.debug('iteration %d: cost %.6g, violation %.3g, %.2f s', progress.iteration,
                      progress.cost, progress.max_violation, progress.elapsed_s)

    result = plan(problem, feedback=feedback)
    log.debug('plan finished: %s after %d iterations', result.status.value, result.iterations)
    comparison = None if args.no_baseline else compare(problem, result)

    samples = tau = None
    if result.trajectory is not None:
        samples = result.trajectory.sample(
            sample_times(result.trajectory.duration, args.sample_period))
        tau = _joint_torques(result.robot, samples)

    print(report(spec.problem_id, result, comparison))
    if args.json is not None:
        document = result_document(spec.problem_id, result, comparison, samples, tau)
        write(args.json, lambda path: path.write_text(json.dumps(document) + '\n'))
        log.debug('wrote %s', args.json)
    if args.plot is not None:
        if samples is None:
            print(f'no trajectory to plot; {args.plot} not written', file=sys.stderr)
        else:
            from energy_planner.plots import plot_trajectory
            title = f'{spec.problem_id}: {result.objective.value}, {result.status.value}'
            write(args.plot, lambda path: plot_trajectory(
                result.robot, samples, tau, path,
                waypoint_times=result.trajectory.waypoint_times, title=title))
            log.debug('wrote %s', args.plot)
    return EXIT_SUCCESS if result.success else EXIT_PLAN_FAILED


def _joint_torques(robot, samples):
    from energy_planner.trajectory.evaluate import joint_torques
    return joint_torques(robot, samples.q, samples.qd, samples.qdd)


def sample_times(duration: float, period: float) -> np.ndarray:
    """``evaluate.periodic_grid``, refusing more than MAX_SAMPLES samples.

    Raises:
        InvalidRequestError: if there would be more than MAX_SAMPLES samples.
    """
    from energy_planner.trajectory.evaluate import periodic_grid
    if duration / period > MAX_SAMPLES:
        raise InvalidRequestError('--sample-period', f'{period:g} s gives more than '
                                                     f'{MAX_SAMPLES} samples over {duration:g} s')
    return periodic_grid(duration, period)


def result_document(problem_id: str, result, comparison, samples, tau) -> dict:
    """The ``--json`` object (see the module doc)."""
    trajectory = result.trajectory
    limits = None
    if result.limits is not None:
        limits = {name: json_number(getattr(result.limits, name))
                  for name in ('torque', 'velocity', 'acceleration', 'position')}
    baseline = None
    if comparison is not None:
        baseline = {name: json_number(value) if isinstance(value, float) else value
                    for name, value in dataclasses.asdict(comparison).items()}
    empty = samples is None
    return {
        'id': problem_id,
        'success': bool(result.success),
        'message': result.message,
        'objective': result.objective.value,
        'cost': json_number(result.cost),
        'duration': json_number(result.duration),
        'solve_time_s': float(result.solve_time_s),
        'iterations': int(result.iterations),
        'start': result.start,
        'waypoint_times': [] if trajectory is None else trajectory.waypoint_times.tolist(),
        'limits': limits,
        'baseline': baseline,
        't': [] if empty else samples.t.tolist(),
        'q': [] if empty else samples.q.tolist(),
        'qd': [] if empty else samples.qd.tolist(),
        'qdd': [] if empty else samples.qdd.tolist(),
        'tau': [] if empty else np.asarray(tau).tolist(),
    }


def json_number(value) -> float | None:
    """JSON has no NaN: an unavailable figure is null."""
    value = float(value)
    return value if math.isfinite(value) else None


def report(problem_id: str, result, comparison) -> str:
    """The human-readable summary ``plan`` prints."""
    objective = result.objective.value
    unit = COST_UNITS.get(objective, '')
    lines = [
        f'problem        {problem_id} ({objective}, robot {result.robot.robot_id})',
        f'status         {result.status.value}',
        f'message        {result.message}',
        f'cost           {fmt(result.cost, unit=unit)} (exact, {objective})',
        f'duration       {fmt(result.duration, unit="s")}',
    ]
    if result.trajectory is not None:
        times = ', '.join(f'{t:.4g}' for t in result.trajectory.waypoint_times)
        lines.append(f'waypoint times {times} s')
        spline = result.trajectory.spline
        lines.append(f'spline         {spline.n_interior} interior control points per sector '
                     f'and joint, {spline.placement} knots')
    lines.append(f'solve time     {result.solve_time_s:.3f} s, {result.iterations} iterations')
    lines.append(f'termination    {result.termination}')
    if result.start:
        lines.append(f'start          {result.start}')
    if result.limits is not None:
        lim = result.limits
        lines.append(f'limit ratios   torque {lim.torque:.3f}, velocity {lim.velocity:.3f}, '
                     f'acceleration {lim.acceleration:.3f}, position {lim.position:.3f}')
    if math.isfinite(result.boundary_error):
        lines.append(f'boundary error {result.boundary_error:.3g}')
    if comparison is not None:
        lines.append(f'baseline       {comparison.message}')
        if comparison.available:
            fastest = fmt(comparison.time_optimal_duration_s, unit='s')
            lines.append(f'  time-optimal   {fastest}, cost '
                         f'{fmt(comparison.time_optimal_cost, unit=unit)}, torque ratio '
                         f'{fmt(comparison.time_optimal_torque_ratio, ".3f")}; ours/Ruckig '
                         f'{_ratio(result.cost, comparison.time_optimal_cost)}')
            lines.append(f'  equal duration cost '
                         f'{fmt(comparison.equal_duration_cost, unit=unit)}; ours/Ruckig '
                         f'{_ratio(result.cost, comparison.equal_duration_cost)}')
    return '\n'.join(lines)


def _ratio(ours: float, theirs: float) -> str:
    if math.isfinite(ours) and math.isfinite(theirs) and theirs > 0:
        return f'{ours / theirs:.3f}'
    return 'n/a'
