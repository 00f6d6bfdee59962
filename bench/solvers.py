"""Benchmark of the trajectory solvers side by side: energy_planner's SQP
(``trajectory.sqp``, the default) against NLopt's SLSQP (the thesis's method), on the
reference problems of ``problems.yaml`` and on the shipped UR10 with its collision model
(``config/problems/ur10_demo.yaml``, and the README's service example).

Per problem and solver: the plan's median wall time over ``REPEATS`` solves, its
evaluations, the time inside the QP subproblems and inside our evaluations (one plan
under timers: for the SQP its own counters; for SLSQP cProfile's time inside NLopt's
``optimize`` less the callbacks), how it ended and its cost by the referee.

Then determinism: every SQP plan solved again while a second process plans the same
problems (a loaded machine: both cores busy), with the costs of the two runs compared.

``run(out_dir)`` writes ``solvers_benchmark.json`` into ``out_dir`` and returns the
markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import cProfile
import dataclasses
import math
import multiprocessing
import pstats
import sys
import time
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench import common
from energy_planner.cell_file import load_cell
from energy_planner.problem_file import load_problem_file
from energy_planner.resources import config_file
from energy_planner.trajectory import sqp
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import plan
from energy_planner.trajectory.problem import (SOLVERS, Duration, SolverOptions,
                                               TrajectoryProblem, Waypoint)

NAME = 'solvers'
JSON_NAME = 'solvers_benchmark.json'
REPEATS = 5
COLLISION_REPEATS = 3                # plans of seconds: fewer repetitions
QUICK_REPEATS = 1
# The demo's cell: its robot1's task from the place pose (4 waypoints, 8 kg payload) at a
# duration of its cost model, and its minimum-time solve from home.
CELL = 'pick_and_place'

# The README's PlanTrajectory example: energy loss, free duration, the shipped UR10.
README_EXAMPLE = (np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0]),
                  np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8]))
# Median solve-time targets [s] of the SQP, and iteration targets.
TIME_TARGETS_S = {'P1': 0.025, 'P2': 0.025, 'P7': 0.025, 'P3': 0.060, 'P4': 0.080,
                  'P5': 0.150, 'P6': 0.300, 'readme (collisions)': 1.0,
                  'pick-above-place-payload (collisions)': 1.5,
                  'cell task from place, 4.6 s (collisions)': 3.0}
ITERATION_TARGETS = {'P3': 40, 'P4': 40}
COST_MARGIN = 1e-3                   # the SQP's cost ≤ SLSQP's · (1 + this)
DETERMINISM = 1e-9                   # relative cost difference, idle against loaded


def cases() -> dict:
    """name → TrajectoryProblem with default options: the reference problems, then the
    shipped UR10 with its collision model."""
    out = {}
    for pid, spec in load_problem_file(common.problems_path()).problems.items():
        out[pid.split('-', 1)[0]] = spec.problem(SolverOptions())
    shipped = load_problem_file(config_file('problems', 'ur10_demo'))
    a, b = README_EXAMPLE
    out['readme (collisions)'] = TrajectoryProblem(
        shipped.robot, (Waypoint(a), Waypoint(b)), Objective.ENERGY_LOSS, Duration.free(),
        SolverOptions())
    for pid in ('pick-above-place-payload',):
        out[f'{pid} (collisions)'] = shipped.problems[pid].problem(SolverOptions())
    cell = load_cell(CELL)
    out['cell task from place, 4.6 s (collisions)'] = cell.task_problem(
        0, Objective.ENERGY_LOSS, from_home=False, duration=Duration.given(4.6))
    out['cell task T1 from home (collisions)'] = dataclasses.replace(
        cell.task_problem(0, Objective.ENERGY_LOSS, from_home=True), objective=Objective.TIME)
    return out


def with_solver(problem: TrajectoryProblem, solver: str) -> TrajectoryProblem:
    return dataclasses.replace(problem, options=dataclasses.replace(problem.options,
                                                                    solver=solver))


def _timed(problem: TrajectoryProblem) -> dict:
    """One plan with its split: QP subproblems, evaluations (values and derivatives)."""
    if problem.options.solver == 'sqp':
        runs = []
        minimize = sqp.minimize

        def counted(*args, **kwargs):
            result = minimize(*args, **kwargs)
            runs.append(result)
            return result

        sqp.minimize = counted
        try:
            started = time.perf_counter()
            result = plan(problem)
            total = time.perf_counter() - started
        finally:
            sqp.minimize = minimize
        return {'total_s': total, 'qp_s': sum(r.qp_time_s for r in runs),
                'evaluation_s': sum(r.evaluation_time_s for r in runs),
                'sqp_iterations': sum(r.iterations for r in runs)}
    profile = cProfile.Profile()
    started = time.perf_counter()
    profile.enable()
    plan(problem)
    profile.disable()
    total = time.perf_counter() - started
    stats = pstats.Stats(profile).stats
    inside = sum(v[2] for k, v in stats.items() if 'opt_optimize' in k[2])
    evaluation = sum(v[3] for k, v in stats.items()
                     if k[2] in ('evaluate', 'values') and k[0].endswith('optimizer.py'))
    return {'total_s': total, 'qp_s': inside, 'evaluation_s': evaluation}


def _record(name: str, problem: TrajectoryProblem, repeats: int) -> dict:
    """The figures of ``repeats`` plans."""
    times, costs, first = [], [], None
    for _ in range(repeats):
        started = time.perf_counter()
        result = plan(problem)
        times.append(time.perf_counter() - started)
        costs.append(result.cost)
        first = first or result
    split = _timed(problem)
    return {'name': name, 'solver': problem.options.solver,
            'status': first.status.value,
            'termination': first.termination, 'cost': first.cost, 'costs': costs,
            'evaluations': first.iterations, 'solve_time_s': common.summary(times),
            'duration_s': first.trajectory.duration if first.trajectory else math.nan,
            'clearance_m': first.clearance.distance if first.clearance else None, **split}


def _plan_all(names: list, queue=None) -> dict:
    """name → cost of the SQP plan of every case (in a second process: the load)."""
    problems = cases()
    out = {}
    while True:
        for name in names:
            out[name] = plan(problems[name]).cost
        if queue is None or not queue.empty():
            return out


def _loaded(names: list) -> dict:
    """The SQP plans again, while another process plans the same problems in a loop."""
    context = multiprocessing.get_context('spawn')
    stop = context.Queue()
    load = context.Process(target=_plan_all, args=(names, stop), daemon=True)
    load.start()
    time.sleep(2.0)                   # let it reach its first plans
    try:
        problems = cases()
        out = {}
        for name in names:
            started = time.perf_counter()
            result = plan(problems[name])
            out[name] = {'cost': result.cost, 'status': result.status.value,
                         'termination': result.termination,
                         'solve_time_s': time.perf_counter() - started}
        return out
    finally:
        stop.put(True)
        load.join(timeout=600)
        if load.is_alive():
            load.kill()


def _target(name: str, passed: bool, detail: str) -> dict:
    return {'name': name, 'passed': bool(passed), 'detail': detail}


def _targets(data: dict) -> list[dict]:
    by = {(r['name'], r['solver']): r for r in data['records']}
    out = []
    for name, bound in TIME_TARGETS_S.items():
        r = by.get((name, 'sqp'))
        if r is None:
            continue
        median = r['solve_time_s']['median']
        converged = r['termination'].startswith('converged')
        out.append(_target(f'{name} (SQP) median ≤ {bound * 1e3:.0f} ms, converged',
                           r['status'] == 'success' and converged and median <= bound,
                           f'{median * 1e3:.1f} ms, {r["termination"]}'))
    for name, bound in ITERATION_TARGETS.items():
        r = by.get((name, 'sqp'))
        if r is not None:
            out.append(_target(f'{name} (SQP) ≤ {bound} SQP iterations',
                               r['sqp_iterations'] <= bound,
                               f'{r["sqp_iterations"]} iterations, {r["evaluations"]} '
                               f'evaluations'))
    dearer = []
    for name in data['names']:
        ours, theirs = by[(name, 'sqp')], by[(name, 'slsqp')]
        if not (ours['status'] == 'success' and
                (theirs['status'] != 'success' or
                 ours['cost'] <= theirs['cost'] * (1.0 + COST_MARGIN))):
            dearer.append(f'{name} {common.fmt(ours["cost"], 6)} vs '
                          f'{common.fmt(theirs["cost"], 6)}')
    out.append(_target(f'every SQP cost ≤ SLSQP\'s + {COST_MARGIN:.1%}', not dearer,
                       '; '.join(dearer) or 'all'))
    moved = [f'{name} {d["rel_diff"]:+.1e}' for name, d in data['loaded'].items()
             if not abs(d['rel_diff']) <= DETERMINISM]
    out.append(_target(f'the same SQP plan idle and loaded (cost within {DETERMINISM:g} '
                       f'relative, converged)',
                       not moved and all(d['termination'].startswith('converged')
                                         for d in data['loaded'].values()),
                       '; '.join(moved) or 'all equal'))
    return out


def markdown(data: dict) -> str:
    out = ['## Trajectory solvers: SQP against NLopt\'s SLSQP', '',
           common.reproduce(NAME) +
           f' Problems: `{common.display_path(data["problems_file"])}` (P1–P7, no '
           f'collision model) and `config/problems/ur10_demo.yaml` with the README\'s '
           f'service example (the shipped UR10, collisions checked). Figures: '
           f'`docs/{JSON_NAME}`.', '', common.machine_line(data['machine']), '',
           f'Default `SolverOptions` but the solver. Solve time: median of {data["repeats"]} '
           f'plans (min–max). QP and evaluation time: of one further plan (SQP: its own '
           f'counters; SLSQP: cProfile\'s time inside NLopt\'s optimize less our callbacks, '
           f'which includes its quasi-Newton update). Evaluations: points where the '
           f'objective and rows were computed (SQP: its iterations in brackets). A '
           f'minimum-time plan (a cost model\'s T₁) ends by SLSQP from the SQP\'s point: the '
           f'time and evaluations of its SQP row are of both, its QP and evaluation times '
           f'of the SQP alone.', '']
    by = {(r['name'], r['solver']): r for r in data['records']}
    rows = []
    for name in data['names']:
        for solver in SOLVERS:
            r = by[(name, solver)]
            t = r['solve_time_s']
            iterations = f' ({r["sqp_iterations"]})' if 'sqp_iterations' in r else ''
            rows.append((name, solver,
                         r['status'], r['termination'],
                         f'{common.ms(t["median"])} ({common.ms(t["min"])}–'
                         f'{common.ms(t["max"])})', f'{r["evaluations"]}{iterations}',
                         common.ms(r['qp_s']), common.ms(r['evaluation_s']),
                         common.fmt(r['cost'], 6)))
        ours, theirs = by[(name, 'sqp')], by[(name, 'slsqp')]
        rows.append(('', 'SQP / SLSQP', '', '',
                     f'{ours["solve_time_s"]["median"] / theirs["solve_time_s"]["median"]:.2f}',
                     '', '', '', f'{ours["cost"] / theirs["cost"]:.4f}'))
    out += [common.table(('problem', 'solver', 'status', 'termination', 'solve [ms]',
                          'evaluations', 'QP [ms]', 'evaluation [ms]', 'cost'), rows), '']
    out += ['### A loaded machine', '',
            'Every SQP plan again while a second process plans the same problems in a '
            'loop (both cores busy): the plan ends the same way, at the same cost.', '']
    rows = [(name, d['status'], d['termination'], common.ms(d['solve_time_s']),
             common.fmt(by[(name, 'sqp')]['cost'], 10), common.fmt(d['cost'], 10),
             f'{d["rel_diff"]:.1e}') for name, d in data['loaded'].items()]
    out += [common.table(('problem', 'status', 'termination', 'solve loaded [ms]',
                          'cost idle', 'cost loaded', 'relative difference'), rows), '']
    out += common.targets_markdown(data['targets'])
    return '\n'.join(out)


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run the solver comparison; write ``solvers_benchmark.json`` into ``out_dir``.

    Returns:
        {'name', 'markdown', 'targets', 'data'}.
    """
    started = time.monotonic()
    repeats = QUICK_REPEATS if quick else REPEATS
    problems = cases()
    data = {'quick': quick, 'problems_file': str(common.problems_path()),
            'machine': common.machine(), 'repeats': repeats, 'names': list(problems),
            'records': []}
    for name, problem in problems.items():
        for solver in SOLVERS:
            record = _record(name, with_solver(problem, solver),
                             repeats if not problem.checks_collisions else
                             min(repeats, COLLISION_REPEATS))
            data['records'].append(record)
            common.progress(f'  {name} {solver}: {record["status"]} ({record["termination"]})'
                            f', {common.ms(record["solve_time_s"]["median"])} ms, '
                            f'{record["evaluations"]} evaluations, cost '
                            f'{common.fmt(record["cost"], 6)}')
    common.progress('solvers: the SQP plans again on a loaded machine')
    idle = {r['name']: r['cost'] for r in data['records'] if r['solver'] == 'sqp'}
    data['loaded'] = _loaded(list(problems))
    for name, d in data['loaded'].items():
        d['rel_diff'] = common.relative_difference(d['cost'], idle[name])
    data['targets'] = _targets(data)
    return common.finish_section(NAME, out_dir, JSON_NAME, data, markdown, started)
