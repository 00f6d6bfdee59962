"""What the subcommands share: exit codes, argument types, the problem file argument
and the solver options, output files and number formats."""
from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

from energy_planner.errors import ConfigError, InvalidRequestError
from energy_planner.trajectory.problem import SOLVERS, Duration, SolverOptions

log = logging.getLogger(__name__)

EXIT_SUCCESS = 0
EXIT_PLAN_FAILED = 1
EXIT_BAD_INPUT = 2

COST_UNITS = {'effort': 'N² m² s', 'energy_loss': 'J', 'energy_loss_shared_bus': 'J'}


def duration_argument(text: str) -> Duration:
    """``free`` → Duration.free(); a number of seconds → Duration.given."""
    if text.strip().lower() == 'free':
        return Duration.free()
    return Duration.given(positive_seconds(text))


def positive_seconds(text: str) -> float:
    """An argument type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, got {text}')
    return value


def add_problem_arguments(parser: argparse.ArgumentParser, id_help: str) -> None:
    """The problem file (a path or a shipped name, ``resources.config_file``) and
    ``--id``."""
    parser.add_argument('file', metavar='PROBLEMS',
                        help='problem file: a path ending in .yaml, or the name of one in '
                             'config/problems/ (e.g. reference)')
    parser.add_argument('--id', required=True, dest='problem_id', metavar='ID', help=id_help)


def add_solver_arguments(parser: argparse.ArgumentParser, budget_help: str) -> None:
    """``--control-points``, ``--max-control-points``, ``--quadrature-points``,
    ``--time-budget`` and ``--solver``,
    defaulting to ``SolverOptions``'s; ``solver_options`` reads them."""
    defaults = SolverOptions()
    parser.add_argument('--control-points', type=int,
                        default=defaults.interior_control_points, metavar='K',
                        help='free interior control points per sector and joint '
                             '(default %(default)s)')
    parser.add_argument('--max-control-points', type=int,
                        default=defaults.max_interior_control_points, metavar='K',
                        help=f'refine the splines up to K control points while the cost '
                             f'falls by {100 * defaults.refinement_tolerance:g}%% or more per '
                             f'step (default %(default)s: no refinement)')
    parser.add_argument('--quadrature-points', type=int, default=defaults.quadrature_points,
                        metavar='N', help='Gauss-Legendre points per sector '
                                          '(default %(default)s)')
    parser.add_argument('--time-budget', type=float, default=defaults.time_budget_s,
                        metavar='S', help=f'{budget_help} [s] (default %(default)s)')
    parser.add_argument('--solver', choices=SOLVERS, default=defaults.solver,
                        help="energy_planner's SQP, or NLopt's SLSQP (the thesis's method) "
                             "(default %(default)s)")


def solver_options(args) -> SolverOptions:
    """The options of ``add_solver_arguments``.

    Raises:
        InvalidRequestError: one is out of range (named).
    """
    return SolverOptions(interior_control_points=args.control_points,
                         max_interior_control_points=args.max_control_points,
                         quadrature_points=args.quadrature_points,
                         time_budget_s=args.time_budget, solver=args.solver)


def problem_spec(args):
    """The problem ``--id`` of the problem file ``file``.

    Raises:
        ConfigError: the file cannot be read or is malformed (named).
        InvalidRequestError: the file has no problem of that id.
    """
    from energy_planner.problem_file import load_problem_file
    from energy_planner.resources import config_file, shipped_names
    path = config_file('problems', args.file)
    if not str(args.file).endswith(('.yaml', '.yml')) and not path.is_file():
        raise ConfigError(str(args.file), f'no shipped problem file of that name (shipped: '
                                          f'{", ".join(shipped_names("problems"))}); give '
                                          f'a path ending in .yaml')
    try:
        problems = load_problem_file(path)
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        # The loader names what it checks (ConfigError); a shape it does not check (a
        # list where a mapping belongs, a payload without a mass) surfaces as one of
        # these. It is still the file's fault, so the user gets a message, not a trace.
        log.debug('loading %s failed', path, exc_info=True)
        raise ConfigError(str(path), f'malformed problem file '
                                     f'({type(error).__name__}: {error})') from None
    spec = problems.problems.get(args.problem_id)
    if spec is None:
        available = ', '.join(problems.problems) or '(none)'
        raise InvalidRequestError('--id', f'unknown problem id {args.problem_id!r} in '
                                          f'{path}; available: {available}')
    return spec


def write(path: Path, writer) -> None:
    """``writer(path)``; a failure to write is bad input naming the file.

    Raises:
        InvalidRequestError: the file cannot be written.
    """
    try:
        writer(path)
    except OSError as error:
        raise InvalidRequestError(str(path), f'cannot write: {error.strerror or error}') \
            from None


def fmt(value: float, spec: str = '.6g', unit: str = '') -> str:
    """``value`` with its unit; ``n/a`` where it is not finite."""
    if not math.isfinite(value):
        return 'n/a'
    return f'{value:{spec}} {unit}'.rstrip()
