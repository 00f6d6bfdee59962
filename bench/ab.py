"""A/B of a tuned constant on the benchmark's plans: the measurement behind the
"measured against ..." of the solver's constants (``sqp.ROW_MARGIN``,
``resolution.MAX_RUNG_GROWTH``, ``optimizer.CONTINUATION_SMOOTHING_W``, ...).

Every plan of the solvers benchmark (``bench/solvers.py``), the reference problems
refined to ``optimality.REFINE_TO`` and the own problems (``bench/own_problems.yaml``)
refined alike is planned with the constant at A, then at B, interleaved, ``--repeats``
times. For each plan it prints the relative cost change B against A, the iterations
(evaluations) of each, and the least CPU time of each (process time, so that the other
core's work counts less than wall time would); then the sums of those times. Not a
section of ``make bench``: a tool for deciding a constant, run alone on the machine.

With ``--cell``, it also builds every cost model of the demo's cell (``demo.model_tasks``,
in process) at A and at B, and prints per build its CPU time and how far B's C(T) lies
from A's on their common range of T: the plans of a build (warm-started sweeps at long
durations, collision rows, the shared bus) are not the benchmark's, and a constant can
move them where the benchmark's plans stay put (a restoration step in the SQP's stall
test: every benchmark cost within 0.005 %, the demo cell's C(T) up to 3.5 % dearer, its
Table 4.1 3.8 %). The demo's modules need the workspace (``source
scripts/workspace.sh``); the builds take about 2 minutes per value.

Usage:
    python bench/ab.py MODULE NAME A B [--repeats N] [--only PREFIX,...] [--cell]

    python bench/ab.py energy_planner.trajectory.sqp ROW_MARGIN 0.3 1.0 --only P5,P6
"""
from __future__ import annotations

import argparse
import ast
import importlib
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:        # `bench` and the source tree importable as a script
    sys.path.insert(0, str(REPO))

from bench import common, solvers  # noqa: E402
from bench.optimality import OWN_PROBLEMS, REFINE_TO  # noqa: E402
from energy_planner.problem_file import load_problem_file  # noqa: E402
from energy_planner.trajectory.optimizer import plan  # noqa: E402
from energy_planner.trajectory.problem import SolverOptions  # noqa: E402


def cases() -> dict:
    """name → TrajectoryProblem: the solvers benchmark's, then the reference and the own
    problems refined."""
    out = dict(solvers.cases())
    refined = SolverOptions(max_interior_control_points=REFINE_TO)
    for path, suffix in ((common.problems_path(), 'refined'), (OWN_PROBLEMS, 'own refined')):
        for pid, spec in load_problem_file(path).problems.items():
            out[f'{pid.split("-", 1)[0]} {suffix}'] = spec.problem(refined)
    return out


def compare(module, name: str, values: tuple, problems: dict, repeats: int) -> list[dict]:
    """Per problem: the cost, evaluations and least CPU time at each value (the
    constant restored afterwards)."""
    original = getattr(module, name)
    plan(next(iter(problems.values())))     # imports and first-call caches, uncounted
    rows = []
    try:
        for label, problem in problems.items():
            cpu = [[], []]
            results = [None, None]
            for _ in range(repeats):
                for i, value in enumerate(values):
                    setattr(module, name, value)
                    started = time.process_time()
                    results[i] = plan(problem)
                    cpu[i].append(time.process_time() - started)
            rows.append({'problem': label, 'results': results,
                         'cpu_s': [min(c) for c in cpu]})
            _print_row(rows[-1])
    finally:
        setattr(module, name, original)
    return rows


def _print_row(row: dict) -> None:
    a, b = row['results']
    failed = ' '.join(f'{side} failed: {r.message}' for side, r in zip('AB', (a, b))
                      if not r.success)
    change = 100.0 * common.relative_difference(b.cost, a.cost) if a.success and b.success \
        else float('nan')
    ta, tb = row['cpu_s']
    print(f'{row["problem"]:42s} cost {change:+8.3f} %  evaluations {a.iterations:4d} -> '
          f'{b.iterations:4d}  CPU {1e3 * ta:7.0f} -> {1e3 * tb:7.0f} ms ({tb / ta:.2f})'
          f'{"  " + failed if failed else ""}', flush=True)


def compare_cell(module, name: str, values: tuple) -> list[dict]:
    """Per cost model of the demo cell: the CPU time of its build at each value, and the
    largest and mean relative difference of C_B(T) from C_A(T) on 50 times spread over
    the range both models cover (the constant restored afterwards)."""
    from energy_planner.cell_file import load_cell
    from energy_planner.nodes import demo          # ROS: imported where it is needed
    from energy_planner.scheduling.build import LocalSolver, build_cost_model

    original = getattr(module, name)
    rows = []
    try:
        for objective, label, problem in demo.model_tasks(load_cell(demo.CELL)):
            models, cpu = [], []
            for value in values:
                setattr(module, name, value)
                started = time.process_time()
                models.append(build_cost_model(problem, LocalSolver()))
                cpu.append(time.process_time() - started)
            a, b = models
            t = np.linspace(max(a.t_min_s, b.t_min_s), min(a.t_max_s, b.t_max_s), 50)
            change = (b(t) - a(t)) / np.abs(a(t))
            rows.append({'build': f'{objective}, {label}', 'cpu_s': cpu,
                         'worst': float(change[np.argmax(np.abs(change))]),
                         'mean': float(np.mean(change))})
            row = rows[-1]
            print(f'{row["build"]:46s} C(T) {100 * row["mean"]:+7.3f} % mean, '
                  f'{100 * row["worst"]:+7.3f} % worst  CPU {cpu[0]:6.1f} -> {cpu[1]:6.1f} s '
                  f'({cpu[1] / cpu[0]:.2f})', flush=True)
    finally:
        setattr(module, name, original)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('module', help='e.g. energy_planner.trajectory.sqp')
    parser.add_argument('name', help='a module-level constant of it, e.g. ROW_MARGIN')
    parser.add_argument('a', help='its value A (a Python literal)')
    parser.add_argument('b', help='its value B')
    parser.add_argument('--repeats', type=int, default=3, help='plans per value (least CPU)')
    parser.add_argument('--only', default='', help='problem name prefixes, comma-separated')
    parser.add_argument('--cell', action='store_true',
                        help="also every cost-model build of the demo's cell")
    args = parser.parse_args(argv)
    module = importlib.import_module(args.module)
    if not hasattr(module, args.name):
        parser.error(f'{args.module} has no {args.name}')
    values = (ast.literal_eval(args.a), ast.literal_eval(args.b))
    problems = cases()
    if args.only:
        prefixes = tuple(p.strip() for p in args.only.split(','))
        problems = {k: v for k, v in problems.items() if k.startswith(prefixes)}
    rows = compare(module, args.name, values, problems, max(args.repeats, 1))
    total = [sum(row['cpu_s'][i] for row in rows) for i in (0, 1)]
    print(f'{args.name} {args.a} -> {args.b}: CPU {total[0]:.2f} -> {total[1]:.2f} s '
          f'({total[1] / total[0]:.3f}) over {len(rows)} plans')
    if args.cell:
        builds = compare_cell(module, args.name, values)
        cpu = [sum(row['cpu_s'][i] for row in builds) for i in (0, 1)]
        worst = max(builds, key=lambda row: abs(row['worst']))
        print(f'{args.name} {args.a} -> {args.b}: demo cell builds CPU {cpu[0]:.1f} -> '
              f'{cpu[1]:.1f} s ({cpu[1] / cpu[0]:.3f}); C(T) worst '
              f'{100 * worst["worst"]:+.3f} % ({worst["build"]})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
