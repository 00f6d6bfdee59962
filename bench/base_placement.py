"""Benchmark of the base-link placement (thesis 3.5.3, Table 3.6) on a repeated
pick-and-place task of the UR10.

The task: pick at the tool pose of pose A of the reference problems (``problems.yaml``),
place at that of pose B carrying the P5 payload, return to A empty; each motion at rest
at both ends and lasting ``DURATION_S`` (the traveling time is kept). The tool poses
stay fixed in the world while the base moves. For the effort and the energy-loss
objective, each optimized on its own as in the thesis: the referee's cost before (start
base) and after, the displacement, the solve time and the worst limit ratio of every
motion by the referee. A floor-mounted robot (x, y, yaw free) and a run with all six
coordinates free (the tilt changes gravity in the base frame). Then the envelope-theorem
gradient dC*/dθ at the start, against central differences of re-solved optima.

``run(out_dir)`` writes ``base_placement_benchmark.json`` and ``base_placement.png``
into ``out_dir`` and returns the markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench import common
from energy_planner.plots import plot_base_placement
from energy_planner.problem_file import load_problem_file
from energy_planner.trajectory import base_placement as bp
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import LIMIT_TOLERANCE, TrajectoryOptimizer, plan
from energy_planner.trajectory.problem import Duration, SolverOptions, Waypoint

NAME = 'base_placement'
JSON_NAME = 'base_placement_benchmark.json'
PLOT_NAME = 'base_placement.png'

CARRY_PROBLEM = 'P5-effort-via-payload'     # its payload is carried from A to B
DURATION_S = 2.0
FLOOR = bp.PlacementOptions(free=('x', 'y', 'yaw'),
                            bounds={'x': (-0.1, 0.1), 'y': (-0.1, 0.1), 'yaw': (-0.2, 0.2)})
TILTED = bp.PlacementOptions(free=bp.COORDINATES,
                             bounds={'x': (-0.1, 0.1), 'y': (-0.1, 0.1), 'z': (-0.05, 0.05),
                                     'roll': (-0.05, 0.05), 'pitch': (-0.05, 0.05),
                                     'yaw': (-0.2, 0.2)})
CASES = (('effort', Objective.EFFORT, 'floor', FLOOR),
         ('energy_loss', Objective.ENERGY_LOSS, 'floor', FLOOR),
         ('effort', Objective.EFFORT, 'all six', TILTED))
QUICK_CASES = CASES[:2]
FD_STEP = 1e-3                       # [m, rad], central differences of re-solved C*
TARGETS = {Objective.EFFORT: 0.10, Objective.ENERGY_LOSS: 0.035}    # thesis: 10.45%, 3.59%


def task(problem_file) -> tuple[object, tuple[bp.Motion, ...], np.ndarray]:
    """(robot without payload, the two motions, the joint seed A)."""
    poses = problem_file.poses
    carrying = problem_file.problems[CARRY_PROBLEM].robot
    robot = carrying.with_payload(None)
    duration = Duration.given(DURATION_S)
    carry = bp.motion_from_waypoints(carrying, (Waypoint(poses['A']), Waypoint(poses['B'])),
                                     duration)
    back = bp.motion_from_waypoints(robot, (Waypoint(poses['B']), Waypoint(poses['A'])),
                                    duration)
    return robot, (carry, back), poses['A']


def _case(robot, motions, seed, objective, label, placement) -> tuple[dict, object]:
    problem = bp.BasePlacementProblem(robot, motions, objective, SolverOptions(), placement,
                                      seed=seed)
    result = bp.place_base(problem)
    record = {'objective': objective.value, 'free': label, 'coordinates': list(placement.free),
              'bounds': {n: list(b) for n, b in zip(placement.free,
                                                    zip(*placement.displacement_bounds()))},
              'status': result.status.value, 'message': result.message,
              'start_cost': result.start_cost, 'cost': result.cost,
              'change': common.relative_difference(result.cost, result.start_cost),
              'displacement': dict(zip(bp.COORDINATES,
                                       result.coordinates - result.start_coordinates)),
              'evaluations': result.evaluations, 'solve_time_s': result.solve_time_s,
              'start_limits': [p.limits.worst() for p in result.start_plans],
              'limits': [p.limits.worst() for p in result.plans],
              'gradient_at_optimum': result.gradient}
    return record, result


def _gradient_check(robot, motions, seed) -> dict:
    """dC*/dθ at the start base, envelope theorem against central differences of
    re-solved optima (each warm-started from the start's solution), effort, x, y, yaw."""
    problem = bp.BasePlacementProblem(robot, motions, Objective.EFFORT, SolverOptions(), FLOOR,
                                      seed=seed)
    branch = bp.IKBranch(problem)
    theta = branch.theta0
    analytic, numeric = np.zeros(6), np.zeros(6)
    started = time.perf_counter()
    solved = [plan(at.problem) for at in branch.at(theta)]
    for at, result in zip(branch.at(theta), solved):
        analytic += bp.envelope_gradient(at, result.decision)[1]
    gradient_time = time.perf_counter() - started
    for i in problem.placement.indices:
        e = np.zeros(6)
        e[i] = FD_STEP
        for sign in (1.0, -1.0):
            for at, start in zip(branch.at(theta + sign * e), solved):
                again = plan(at.problem, initial=start.decision)
                cost = TrajectoryOptimizer(at.problem).evaluate(again.decision).cost
                numeric[i] += sign * cost / (2 * FD_STEP)
    free = problem.placement.indices
    error = np.abs(analytic[free] - numeric[free]).max() / np.abs(numeric[free]).max()
    return {'coordinates': list(problem.placement.free), 'analytic': analytic[free],
            'central_differences': numeric[free], 'relative_error': error,
            'step': FD_STEP, 'plans_and_gradient_s': gradient_time}


def _targets(data: dict) -> list[dict]:
    out = []
    for case in data['cases']:
        if case['free'] != 'floor':
            continue
        objective = Objective(case['objective'])
        goal = TARGETS[objective]
        bounds = ', '.join(f'{n} ±{b[1]:g}' for n, b in case['bounds'].items())
        out.append({'name': f'{objective.value} reduced by ≥ {goal:.1%} within {bounds}',
                    'passed': case['status'] == 'success' and -case['change'] >= goal,
                    'detail': f'{-case["change"]:.2%} ({case["status"]})'})
    worst = max(max(c['limits'] + c['start_limits']) for c in data['cases'])
    out.append({'name': 'every limit held by the referee, before and after',
                'passed': worst <= 1.0 + LIMIT_TOLERANCE,
                'detail': f'worst ratio {worst:.6f} (tolerance {LIMIT_TOLERANCE:g})'})
    return out


def markdown(data: dict) -> str:
    out = ['## Base placement (thesis 3.5.3)', '',
           common.machine_line(data['machine']), '',
           f'Repeated pick-and-place of the UR10: A → B carrying the {CARRY_PROBLEM} payload, '
           f'B → A empty, each {DURATION_S:g} s (given), at rest at both ends; tool poses those '
           f'of poses A and B from the start base, fixed in the world. Each objective is '
           f'optimized on its own (as in the thesis\'s Table 3.6); costs by the referee '
           f'(sum of the two motions). Default `SolverOptions`. Displacement bounds are '
           f'relative to the start base [m, rad]. Reproduce: '
           f'`.venv/bin/python bench/run.py --only base_placement`.', '']
    rows = []
    for c in data['cases']:
        displacement = ', '.join(f'{n} {c["displacement"][n]:+.4f}' for n in c['coordinates'])
        bounds = ', '.join(f'{n} ±{b[1]:g}' for n, b in c['bounds'].items())
        rows.append((c['objective'], c['free'], bounds, c['status'],
                     common.fmt(c['start_cost'], 6), common.fmt(c['cost'], 6),
                     f'{c["change"]:+.2%}', displacement, c['evaluations'],
                     f'{c["solve_time_s"]:.1f}', f'{max(c["limits"]):.6f}'))
    out += [common.table(('objective', 'free', 'bounds', 'status', 'start cost',
                          'optimized cost', 'change', 'displacement', 'base poses',
                          'solve [s]', 'worst limit ratio'), rows), '']
    g = data['gradient_check']
    out += [f'Envelope-theorem gradient dC*/dθ at the start (effort, '
            f'{", ".join(g["coordinates"])}): '
            + ', '.join(f'{a:.6g}' for a in g['analytic'])
            + '; central differences of re-solved optima (step '
            f'{g["step"]:g}): ' + ', '.join(f'{n:.6g}' for n in g['central_differences'])
            + f'; largest relative difference {g["relative_error"]:.2e}. The partial '
            f'derivatives at a fixed decision vector are checked against central '
            f'differences in `test/test_base_placement.py` (relative 1e-6).', '',
            f'![base placement]({PLOT_NAME})', '']
    out += common.targets_markdown(data['targets'])
    return '\n'.join(out)


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run the base-placement benchmark; write its JSON and picture into ``out_dir``.

    Returns:
        {'name', 'markdown', 'targets', 'data'}.
    """
    out_dir = Path(out_dir)
    started = time.monotonic()
    robot, motions, seed = task(load_problem_file(common.problems_path()))
    data = {'quick': quick, 'machine': common.machine(), 'duration_s': DURATION_S,
            'cases': []}
    for objective_name, objective, label, placement in (QUICK_CASES if quick else CASES):
        record, result = _case(robot, motions, seed, objective, label, placement)
        data['cases'].append(record)
        common.progress(f'  {objective_name}, {label}: {record["status"]}, '
                        f'{common.fmt(record["start_cost"], 6)} → {common.fmt(record["cost"], 6)} '
                        f'({record["change"]:+.2%}), {record["solve_time_s"]:.1f} s')
        if objective is Objective.EFFORT and label == 'floor':
            plot_base_placement(result, out_dir / PLOT_NAME,
                                title='UR10 pick-and-place: effort-optimal base '
                                      '(x, y, yaw free)')
    data['gradient_check'] = _gradient_check(robot, motions, seed)
    common.progress(f'  gradient check: relative difference '
                    f'{data["gradient_check"]["relative_error"]:.2e}')
    data['targets'] = _targets(data)
    return common.finish_section(NAME, out_dir, JSON_NAME, data, markdown, started)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='the floor-mounted cases only')
    parser.add_argument('--out', type=Path, default=common.REPO / 'docs',
                        help='directory for the JSON and the picture (default: docs/)')
    args = parser.parse_args(argv)
    print(run(args.out, quick=args.quick)['markdown'])
    return 0


if __name__ == '__main__':
    sys.exit(main())
