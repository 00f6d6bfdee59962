"""Benchmark of the scheduler (thesis 4.3: task arranging + dynamic programming) on
synthetic pick-and-place instances.

A conveyor brings an object every ~2.5 s (seeded jitter ±0.3 s); robot r reaches it
ROBOT_OFFSET_S · r later than robot 0 (robot 0's window is the earliest) and may start
within a 1.5 s window. Each robot's cost is a cost model of the effort form
C(T) = G₁/T³ + G₂/T + G₃·T (``cost_model.CostModel``) on [T₁ = 1.2 s, T₄ = 9 s] with its
optimum near 3 s, its first motion from home costs FIRST_FACTOR × that, and every robot
draws IDLE_POWER_W while it holds still. t^complete is the same for every number of
robots, so that totals (motion + idle energy over [0, t^complete]) compare.

Measured: solve time (median of REPEATS, without tracing) and peak traced memory
(tracemalloc, a separate run) for 2 robots × 6/12/24 tasks at N_t = 100/200/400 and
3 robots × 6 tasks at N_t = 50/100/200; the optimal cost against N_t (grid error
relative to the finest grid) and against the number of robots; the memory formula
(``scheduler.estimate_memory_bytes``) against the measured peak; the largest N_t that
fits the default 2 GiB limit for 2–6 robots.

``run(out_dir)`` writes ``scheduler_benchmark.json`` into ``out_dir`` and returns the
markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import tracemalloc
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench import common
from energy_planner.scheduling.cost_model import CostModel, ModelForm
from energy_planner.scheduling.scheduler import (DEFAULT_MEMORY_LIMIT_BYTES,
                                                 DEFAULT_WORKSPACE_BYTES, RobotTask,
                                                 SchedulingProblem, estimate_memory_bytes,
                                                 max_time_points, schedule,
                                                 schedule_violations)

NAME = 'scheduler'
JSON_NAME = 'scheduler_benchmark.json'

SEED = 7
CONVEYOR_PERIOD_S = 2.5
CONVEYOR_JITTER_S = 0.3
FIRST_ARRIVAL_S = 1.0
WINDOW_S = 1.5
ROBOT_OFFSET_S = 1.0
T1_S, T_OPT_S, T4_S = 1.2, 3.0, 9.0
# G₁, G₂, G₃ per robot: dC/dT = 0 near T_OPT_S (−3G₁/T⁴ − G₂/T² + G₃ = 0 at ≈ 3 s).
COEFFICIENTS = ((40.0, 30.0, 4.8), (44.0, 28.0, 5.2), (36.0, 33.0, 4.6))
FIRST_FACTOR = 1.1
IDLE_POWER_W = 2.0
TAIL_S = 4.0                  # t^complete after the last window of the last robot
MAX_ROBOTS = len(COEFFICIENTS)

REPEATS, QUICK_REPEATS = 3, 1
TWO_ROBOT_TASKS = (6, 12, 24)
TWO_ROBOT_POINTS = (100, 200, 400)
THREE_ROBOT_POINTS, QUICK_THREE_ROBOT_POINTS = (50, 100, 200), (50, 100)
ROBOT_STUDY_POINTS = (50, 100, 200)
ROBOT_STUDY_TASKS = 6
LIMIT_ROBOTS = (2, 3, 4, 5, 6)
LIMIT_TASKS = (6, 24)
TARGET = (2, 6, 200, 1.0)     # robots, tasks, N_t, seconds


def problem(n_robots: int, n_tasks: int, n_time_points: int, seed: int = SEED,
            idle_power_w: float = IDLE_POWER_W,
            period_s: float = CONVEYOR_PERIOD_S) -> SchedulingProblem:
    """The conveyor instance: ``n_tasks`` objects ``period_s`` apart (jittered), the first
    ``n_robots`` robots. Robots beyond the three of COEFFICIENTS repeat them, 3 % dearer
    per repetition (robot i: COEFFICIENTS[i mod 3] · (1 + 0.03 ⌊i/3⌋))."""
    rng = np.random.default_rng(seed)
    arrivals = (FIRST_ARRIVAL_S + period_s * np.arange(n_tasks) +
                rng.uniform(-CONVEYOR_JITTER_S, CONVEYOR_JITTER_S, n_tasks))
    pairs = {}
    for i in range(n_robots):
        g = np.array(COEFFICIENTS[i % MAX_ROBOTS]) * (1.0 + 0.03 * (i // MAX_ROBOTS))
        model = CostModel(form=ModelForm.EFFORT, coefficients=g, t_min_s=T1_S,
                          t_opt_s=T_OPT_S, t_max_s=T4_S, samples=(), max_relative_error=0.0)
        first = CostModel(form=ModelForm.EFFORT, coefficients=FIRST_FACTOR * g,
                          t_min_s=T1_S, t_opt_s=T_OPT_S, t_max_s=T4_S, samples=(),
                          max_relative_error=0.0)
        for j, arrival in enumerate(arrivals):
            start = float(arrival + ROBOT_OFFSET_S * i)
            pairs[(i, j)] = RobotTask.from_cost_model(model, start, start + WINDOW_S,
                                                      first_model=first)
    last_robot = max(n_robots, MAX_ROBOTS) - 1
    horizon = float(arrivals[-1] + ROBOT_OFFSET_S * last_robot + WINDOW_S + TAIL_S)
    return SchedulingProblem(n_robots=n_robots, n_tasks=n_tasks, pairs=pairs,
                             completion_time=horizon, n_time_points=n_time_points,
                             idle_power=(idle_power_w,) * n_robots)


def _case(n: int, m: int, nt: int, repeats: int, idle_power_w: float = IDLE_POWER_W) -> dict:
    prob = problem(n, m, nt, idle_power_w=idle_power_w)
    times = []
    result = None
    for _ in range(repeats):
        started = time.perf_counter()
        result = schedule(prob)
        times.append(time.perf_counter() - started)
    tracemalloc.start()
    try:
        schedule(prob)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    estimate = estimate_memory_bytes(n, m, nt)
    return {'robots': n, 'tasks': m, 'n_time_points': nt, 'idle_power_w': idle_power_w,
            'time_step_s': prob.time_step,
            'completion_time_s': prob.completion_time, 'status': result.status.value,
            'total_cost': result.total_cost, 'motion_cost': result.motion_cost,
            'idle_energy': result.idle_energy,
            'tasks_per_robot': [len(result.for_robot(i)) for i in range(n)],
            'durations_s': [t.duration_s for t in result.tasks],
            'solve_time_s': common.summary(times), 'peak_traced_bytes': peak,
            'estimated_bytes': estimate,
            'estimated_bytes_without_workspace': estimate - DEFAULT_WORKSPACE_BYTES,
            'violations': schedule_violations(prob, result)}


def _grid_error(cases: list[dict]) -> list[dict]:
    """Per (robots, tasks): total cost against N_t, relative to the finest grid."""
    out = []
    for key in sorted({(c['robots'], c['tasks']) for c in cases}):
        rows = sorted((c for c in cases if (c['robots'], c['tasks']) == key),
                      key=lambda c: c['n_time_points'])
        finest = rows[-1]
        out.append({'robots': key[0], 'tasks': key[1],
                    'reference_n_time_points': finest['n_time_points'],
                    'points': [{'n_time_points': c['n_time_points'],
                                'time_step_s': c['time_step_s'],
                                'total_cost': c['total_cost'],
                                'rel_to_finest': common.relative_difference(
                                    c['total_cost'], finest['total_cost'])}
                               for c in rows]})
    return out


def _robot_study(cases: list[dict], points, repeats: int) -> list[dict]:
    """Optimal cost of ROBOT_STUDY_TASKS tasks against the number of robots, with the
    instance's idle power and without (cases already measured are reused)."""
    have = {(c['robots'], c['tasks'], c['n_time_points']): c for c in cases}
    out = []
    for idle in (IDLE_POWER_W, 0.0):
        for nt in points if idle else points[:2]:
            for n in range(1, MAX_ROBOTS + 1):
                c = have.get((n, ROBOT_STUDY_TASKS, nt)) if idle == IDLE_POWER_W else None
                if c is None:
                    c = _case(n, ROBOT_STUDY_TASKS, nt, repeats, idle_power_w=idle)
                out.append({k: c[k] for k in ('robots', 'tasks', 'n_time_points',
                                              'idle_power_w', 'status', 'total_cost',
                                              'motion_cost', 'idle_energy',
                                              'tasks_per_robot', 'solve_time_s')})
    return out


def _limits() -> list[dict]:
    return [{'robots': n, 'tasks': m,
             'max_n_time_points': max_time_points(n, m, DEFAULT_MEMORY_LIMIT_BYTES)}
            for n in LIMIT_ROBOTS for m in LIMIT_TASKS]


def _targets(data: dict) -> list[dict]:
    n, m, nt, bound = TARGET
    case = next((c for c in data['cases'] if (c['robots'], c['tasks'], c['n_time_points']) ==
                 (n, m, nt)), None)
    out = []
    median = case['solve_time_s']['median'] if case else math.nan
    out.append({'name': f'{n} robots × {m} tasks × N_t = {nt} solved in ≤ {bound:g} s',
                'passed': bool(case and case['status'] == 'success' and median <= bound),
                'detail': f'median {common.ms(median)} ms of {case["solve_time_s"]["n"]}, '
                          f'{case["status"]}' if case else 'case missing'})
    bad = [f'{c["robots"]}×{c["tasks"]}×{c["n_time_points"]}: {c["status"]}'
           + (f' ({c["violations"][0]})' if c['violations'] else '')
           for c in data['cases'] if c['status'] != 'success' or c['violations']]
    out.append({'name': 'every case scheduled, every schedule within its windows, '
                        'durations and t^complete, no overlap', 'passed': not bad,
                'detail': '; '.join(bad) if bad else f'{len(data["cases"])} cases'})
    rising = []
    for r in data['robot_study']:
        if r['idle_power_w'] == 0.0 and r['robots'] > 1:
            fewer = next(q for q in data['robot_study'] if q['idle_power_w'] == 0.0 and
                         q['n_time_points'] == r['n_time_points'] and
                         q['robots'] == r['robots'] - 1)
            if not r['total_cost'] <= fewer['total_cost'] * (1 + 1e-12):
                rising.append(f'N_t {r["n_time_points"]}: {r["robots"]} robots '
                              f'{r["total_cost"]:.6g} > {fewer["total_cost"]:.6g}')
    out.append({'name': 'without idle power, a further robot never raises the optimum',
                'passed': not rising, 'detail': '; '.join(rising) if rising else
                'non-increasing in the number of robots at every N_t studied'})
    under = [c for c in data['cases'] if c['peak_traced_bytes'] > c['estimated_bytes']]
    worst = max(c['peak_traced_bytes'] / c['estimated_bytes'] for c in data['cases'])
    out.append({'name': 'memory formula bounds the measured peak (tracemalloc)',
                'passed': not under,
                'detail': (', '.join(f'{c["robots"]}×{c["tasks"]}×{c["n_time_points"]}'
                                     for c in under) + ' exceed it') if under else
                f'largest measured / estimated {worst:.2f}'})
    return out


def _mb(value: float) -> str:
    return common.fmt(value / 1e6, 3)


def markdown(data: dict) -> str:
    out = ['## Scheduling (thesis 4.3)', '']
    if data['quick']:
        out += ['> **Quick run** (`--quick`): one repetition and fewer 3-robot grids — a '
                'smoke test, not figures to quote.', '']
    out += [common.reproduce(NAME) + f' Figures: `docs/{JSON_NAME}`.', '',
            common.machine_line(data['machine']), '',
            f'Synthetic conveyor (seed {SEED}): an object every {CONVEYOR_PERIOD_S:g} s '
            f'(±{CONVEYOR_JITTER_S:g} s), start windows of {WINDOW_S:g} s, robot r\'s '
            f'{ROBOT_OFFSET_S:g}·r s after robot 0\'s; costs G₁/T³ + G₂/T + G₃·T on '
            f'[{T1_S:g}, {T4_S:g}] s with G per robot {list(COEFFICIENTS[:MAX_ROBOTS])} '
            f'(optimum ≈ {T_OPT_S:g} s), first motion {FIRST_FACTOR:g}× that, idle power '
            f'{IDLE_POWER_W:g} W per robot over [0, t^complete]. Totals = motion + idle '
            f'energy. Solve time: median of {data["repeats"]} `schedule()` calls (min–max); '
            f'peak: tracemalloc over one more call; estimate: `estimate_memory_bytes` = '
            f'm·N_tⁿ·3 + 48·N_tⁿ bytes + 32 MiB workspace.', '',
            '### Solve time and memory', '']
    rows = []
    for c in data['cases']:
        t = c['solve_time_s']
        rows.append((c['robots'], c['tasks'], c['n_time_points'],
                     common.fmt(c['time_step_s'], 3), c['status'],
                     common.fmt(c['total_cost'], 6), common.fmt(c['motion_cost'], 6),
                     common.fmt(c['idle_energy'], 5),
                     '/'.join(str(k) for k in c['tasks_per_robot']),
                     f'{common.ms(t["median"])} ({common.ms(t["min"])}–{common.ms(t["max"])})',
                     _mb(c['peak_traced_bytes']), _mb(c['estimated_bytes']),
                     _mb(c['estimated_bytes_without_workspace'])))
    out += [common.table(('robots', 'tasks', 'N_t', 'Δ [s]', 'status', 'total', 'motion',
                          'idle', 'tasks per robot', 'solve [ms]', 'peak [MB]',
                          'estimate [MB]', 'estimate − workspace [MB]'), rows), '']

    out += ['### Grid error', '',
            'Optimal total against N_t, relative to the finest grid of the same instance '
            '(the DP is exact on its grid; the difference is the quantization of start and '
            'finish times). The grids are not nested (N_t − 1 = 99, 199, 399 steps over '
            't^complete), so a finer grid need not give a lower cost.', '']
    rows = []
    for g in data['grid_error']:
        for p in g['points']:
            rows.append((g['robots'], g['tasks'], p['n_time_points'],
                         common.fmt(p['time_step_s'], 3), common.fmt(p['total_cost'], 7),
                         f'{p["rel_to_finest"]:+.3%}' if math.isfinite(p['rel_to_finest'])
                         else '—', g['reference_n_time_points']))
    out += [common.table(('robots', 'tasks', 'N_t', 'Δ [s]', 'total', 'vs finest',
                          'finest N_t'), rows), '']

    out += ['### Number of robots', '',
            f'{ROBOT_STUDY_TASKS} tasks, the same t^complete: a further robot may share '
            f'the work (slower, cheaper motions) but idles {IDLE_POWER_W:g} W over the whole '
            f'horizon and pays its own first motion; without idle power (rows with 0 W) a '
            f'further robot can only lower the optimum.', '']
    rows = [(f'{r["idle_power_w"]:g}', r['n_time_points'], r['robots'], r['status'],
             common.fmt(r['total_cost'], 6),
             common.fmt(r['motion_cost'], 6), common.fmt(r['idle_energy'], 5),
             '/'.join(str(k) for k in r['tasks_per_robot']),
             common.ms(r['solve_time_s']['median'])) for r in data['robot_study']]
    out += [common.table(('idle power [W]', 'N_t', 'robots', 'status', 'total', 'motion',
                          'idle', 'tasks per robot', 'solve [ms]'), rows), '']

    out += ['### Size limit', '',
            f'The state space grows as N_tⁿ; `schedule()` refuses a problem whose estimate '
            f'exceeds `memory_limit_bytes` (default {DEFAULT_MEMORY_LIMIT_BYTES / 1024 ** 3:g} '
            f'GiB) with `StateSpaceTooLargeError` naming the N_t and number of robots that '
            f'fit. Largest N_t within the default limit:', '']
    tasks = sorted({r['tasks'] for r in data['limits']})
    rows = [(n, *(next(r['max_n_time_points'] for r in data['limits']
                       if r['robots'] == n and r['tasks'] == m) for m in tasks))
            for n in sorted({r['robots'] for r in data['limits']})]
    out += [common.table(('robots', *(f'max N_t, {m} tasks' for m in tasks)), rows), '']

    out += common.targets_markdown(data['targets'])
    return '\n'.join(out)


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run the scheduler benchmark; write ``scheduler_benchmark.json`` into ``out_dir``.

    Returns:
        {'name', 'markdown', 'targets', 'data'}.
    """
    out_dir = Path(out_dir)
    started = time.monotonic()
    repeats = QUICK_REPEATS if quick else REPEATS
    data = {'quick': quick, 'machine': common.machine(), 'repeats': repeats, 'seed': SEED,
            'instance': {'conveyor_period_s': CONVEYOR_PERIOD_S,
                         'conveyor_jitter_s': CONVEYOR_JITTER_S, 'window_s': WINDOW_S,
                         'robot_offset_s': ROBOT_OFFSET_S, 't1_s': T1_S, 't4_s': T4_S,
                         'coefficients': COEFFICIENTS, 'first_factor': FIRST_FACTOR,
                         'idle_power_w': IDLE_POWER_W},
            'cases': []}
    grid = [(2, m, nt) for m in TWO_ROBOT_TASKS for nt in TWO_ROBOT_POINTS]
    grid += [(3, ROBOT_STUDY_TASKS, nt) for nt in
             (QUICK_THREE_ROBOT_POINTS if quick else THREE_ROBOT_POINTS)]
    for n, m, nt in grid:
        case = _case(n, m, nt, repeats)
        data['cases'].append(case)
        common.progress(f'  {n} robots × {m} tasks × N_t {nt}: {case["status"]}, total '
                        f'{common.fmt(case["total_cost"], 6)}, '
                        f'{common.ms(case["solve_time_s"]["median"])} ms, peak '
                        f'{_mb(case["peak_traced_bytes"])} MB (estimate '
                        f'{_mb(case["estimated_bytes"])} MB)')
    data['grid_error'] = _grid_error(data['cases'])
    common.progress('scheduler: cost against the number of robots')
    points = tuple(nt for nt in ROBOT_STUDY_POINTS if not quick or nt <= 100)
    data['robot_study'] = _robot_study(data['cases'], points, repeats)
    data['limits'] = _limits()
    data['targets'] = _targets(data)
    return common.finish_section(NAME, out_dir, JSON_NAME, data, markdown, started)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='one repetition and fewer 3-robot grids')
    parser.add_argument('--out', type=Path, default=common.REPO / 'docs',
                        help='directory for the JSON (default: docs/)')
    args = parser.parse_args(argv)
    print(run(args.out, quick=args.quick)['markdown'])
    return 0


if __name__ == '__main__':
    sys.exit(main())
