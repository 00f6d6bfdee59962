"""``energy-planner cost-model PROBLEMS --id ID``: the cost model C*(T) of a problem.

Builds the optimal energy of the problem as a function of its execution time (four
optimizations, up to three between them and a fit, thesis 4.3.3;
``scheduling.build.build_cost_model``) in this process, prints the fitted form and its
range, and with ``--sweep N`` optimizes directly at N times over [T1, T4] to compare.
``--cache`` takes the model from, and stores it in, a cost-model cache
(``scheduling.cache``). The build's solves run on a solver process per CPU
(``trajectory.solver_process``: a sample's two starts at once). Exit status 1 when a
build's solve fails.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from energy_planner.cli.common import (COST_UNITS, EXIT_PLAN_FAILED, EXIT_SUCCESS,
                                       add_problem_arguments, add_solver_arguments,
                                       positive_seconds, problem_spec, solver_options, write)
from energy_planner.trajectory.problem import Duration


def add_parser(commands, parents) -> None:
    parser = commands.add_parser(
        'cost-model', parents=parents, help='build the cost model C*(T) of a problem',
        description='Build the optimal energy of a problem as a function of its execution '
                    'time (four optimizations, up to three between them and a fit, thesis '
                    '4.3.3) and print it.')
    add_problem_arguments(parser, 'problem id within the file (its duration is ignored)')
    add_solver_arguments(parser, 'budget of each optimization')
    parser.add_argument('--t-max', type=positive_seconds, default=None, metavar='S',
                        help='T4, the end of the fitted range (default: 3 x T2)')
    parser.add_argument('--weight', type=float, default=None, metavar='W',
                        help='omega, the weight of values against slopes in the fit')
    parser.add_argument('--between', type=int, default=None, choices=range(4), metavar='N',
                        help='solves between T1..T4, 0 to 3 (default 3; 0: only the four)')
    parser.add_argument('--sweep', type=int, default=0, metavar='N',
                        help='also optimize directly at N times over [T1, T4] and compare')
    parser.add_argument('--cache', type=Path, default=None, metavar='FILE.sqlite',
                        help='take the model from, and store it in, this cost-model cache')
    parser.add_argument('--plot', type=Path, metavar='FILE.png', help='draw C*(T)')
    parser.set_defaults(run=run)


def run(args) -> int:
    from energy_planner.scheduling.build import (DEFAULT_INTERMEDIATE_SAMPLES, INTERMEDIATE_STAGE,
                                                 LocalSolver, SolveFailed, build_cost_model)
    from energy_planner.scheduling.cache import CostModelCache
    from energy_planner.scheduling.cost_model import DEFAULT_VALUE_WEIGHT
    from energy_planner.scheduling.task import cache_key
    from energy_planner.trajectory.optimizer import plan
    from energy_planner.trajectory.solver_process import SolverPool

    spec = problem_spec(args)
    options = solver_options(args)
    problem = spec.problem(options, Duration.free())
    key = cache_key(problem)
    cache = CostModelCache(args.cache) if args.cache is not None else None
    model = cache.get(key) if cache is not None else None
    if model is not None:
        print(f'{spec.problem_id}: from cache {args.cache} ({key})')
    else:
        def progress(p):
            name = 'between' if p.stage == INTERMEDIATE_STAGE else f'T{p.stage} ='
            print(f'  {name} {p.execution_time_s:.4f} s: C* = {p.cost:.6g}', flush=True)
        try:
            with SolverPool(len(os.sched_getaffinity(0))) as pool:
                model = build_cost_model(
                    problem, LocalSolver(pool=pool), t_max_s=args.t_max,
                    value_weight=args.weight if args.weight is not None
                    else DEFAULT_VALUE_WEIGHT,
                    intermediate_samples=DEFAULT_INTERMEDIATE_SAMPLES
                    if args.between is None else args.between, progress=progress)
        except SolveFailed as error:
            print(f'{spec.problem_id}: build failed: {error}')
            return EXIT_PLAN_FAILED
        if cache is not None:
            cache.put(key, model, {'task_id': spec.problem_id, 'robot_id': problem.robot.robot_id,
                                   'objective': problem.objective.value})
    unit = COST_UNITS.get(problem.objective.value, '')
    terms = ' + '.join(f'{g:.6g}·T^{p}' for g, p in zip(model.coefficients, model.form.powers))
    print(f'{spec.problem_id}: C*(T) = {terms} + r(T)  [{unit}]')
    print(f'  r: the residuals at the {len(model.samples)} samples, interpolated; range '
          f'[T1, T4] = [{model.t_min_s:.4f}, {model.t_max_s:.4f}] s, least energy at '
          f'{model.t_opt_s:.4f} s; error of the form alone at the samples '
          f'{model.max_relative_error:.2%}')
    sweep = []
    if args.sweep:
        previous = None
        for t in np.linspace(model.t_min_s, model.t_max_s, args.sweep):
            fixed = spec.problem(options, Duration.given(float(t)))
            initial = None if previous is None else [
                fixed.layout.warm_start(previous.trajectory.reduced, previous.trajectory.durations),
                None]
            result = plan(fixed, initial=initial)
            if result.success:
                previous = result
                sweep.append((float(t), result.cost))
                print(f'  T = {t:.4f} s: optimized {result.cost:.6g}, model {model(t):.6g} '
                      f'({model(t) / result.cost - 1:+.2%})')
            else:
                print(f'  T = {t:.4f} s: {result.status.value}: {result.message}')
        if sweep:
            worst = max(abs(model(t) / c - 1) for t, c in sweep)
            print(f'  largest relative error over the sweep: {worst:.2%}')
    if args.plot is not None:
        from energy_planner.plots import plot_cost_model
        write(args.plot, lambda path: plot_cost_model(
            model, path, sweep=sweep, unit=unit,
            title=f'{spec.problem_id}: {problem.objective.value}'))
    if cache is not None:
        cache.close()
    return EXIT_SUCCESS
