"""Benchmark of the MILP scheduler (``scheduling/milp.py``, HiGHS) against the dynamic
program and an exhaustive search, and on lines of 4 and 12 robots beyond the DP's reach.

Instances: the conveyor of ``bench/scheduler.py`` (``scheduler.problem``): an object
every 2.5 s (±0.3 s), robot r reaching it 1 s after robot r − 1 with a 1.5 s start
window, **synthetic** cost models of the effort form C(T) = G₁/T³ + G₂/T + G₃·T on
[1.2 s, 9 s] (convex; robots beyond the third repeat the three, 3 % dearer each round),
first motions 1.1× dearer, 2 W idle power. No trajectory is optimized here: the cost
models are what the scheduler is given, so the figures are the scheduler's alone. A
"loaded" variant brings the objects n/2 times as often (the two-robot benchmark's load
per robot).

Cases:
* DP and MILP side by side on every instance the DP benchmark solves (2 robots × 6/12/24
  tasks at N_t = 100/200/400, 3 robots × 6 tasks at N_t = 50/100/200): the same grid, the
  MILP run to a relative gap of 10⁻⁴.
* Exhaustive search (``scheduling.exhaustive``: every assignment, every order, every grid
  start and finish) on small instances (2–3 robots, 3–4 tasks, N_t = 16, several seeds)
  against both.
* 4 robots × 24 tasks (N_t = 400) and 12 robots × 100 tasks (N_t = 1000): the MILP with
  the target gap as its stop and the target time as its wall-clock limit; the schedule,
  the bound and the gap it proved.
* Online: the 12-robot line with the objects streaming in (each known ``LEAD_S`` before
  robot 1 can reach it), a re-plan every ``BATCH_S`` of cell time that commits the tasks
  starting within ``COMMIT_LEAD_S`` and schedules the rest (the cell scheduler's rule):
  the solve time of every re-plan against the batch window, and the energy against the
  offline schedule of the same objects.

``run(out_dir)`` writes ``scheduler_milp_benchmark.json`` into ``out_dir`` and returns
the markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import common
from bench.scheduler import CONVEYOR_PERIOD_S, problem
from energy_planner.scheduling.exhaustive import exhaustive_any_order
from energy_planner.scheduling.method import Method, schedule_by
from energy_planner.scheduling.milp import MilpOptions, schedule_milp
from energy_planner.scheduling.scheduler import (RobotTask, SchedulingProblem, schedule,
                                                 schedule_violations)

NAME = 'scheduler_milp'
JSON_NAME = 'scheduler_milp_benchmark.json'

DP_CASES = [(2, m, nt) for m in (6, 12, 24) for nt in (100, 200, 400)] + \
    [(3, 6, nt) for nt in (50, 100, 200)]
QUICK_DP_CASES = [(2, 6, 100), (2, 24, 400), (3, 6, 100)]
DP_TOLERANCE = 0.005                  # MILP within 0.5 % of the DP
EXACT_GAP = 1e-4
BRUTE_CASES = [(n, m, seed) for n, m in ((2, 3), (2, 4), (3, 3)) for seed in range(4)]
BRUTE_POINTS = 16
# robots, tasks, N_t, target gap, target seconds
LINE_TARGETS = ((4, 24, 400, 0.01, 10.0), (12, 100, 1000, 0.05, 60.0))
LEAD_S = 30.0                         # an object is known this long before robot 1's window
BATCH_S = 5.0                         # cell time between re-plans (two objects)
COMMIT_LEAD_S = 1.0
ONLINE_STEP_S = 0.25                  # Δ of each re-plan's grid
ONLINE_OPTIONS = MilpOptions(relative_gap=0.01, time_limit_s=BATCH_S)


def _milp_row(prob: SchedulingProblem, options: MilpOptions) -> dict:
    result = schedule_milp(prob, options=options)
    return {'status': result.status.value, 'total_cost': result.total_cost,
            'lower_bound': result.lower_bound, 'gap': result.gap,
            'solve_time_s': result.solve_time_s, 'message': result.message,
            'violations': schedule_violations(prob, result)}


def _dp_side_by_side(cases) -> list[dict]:
    rows = []
    for n, m, nt in cases:
        prob = problem(n, m, nt)
        dp = schedule(prob)
        milp = _milp_row(prob, MilpOptions(relative_gap=EXACT_GAP, time_limit_s=600.0))
        rows.append({'robots': n, 'tasks': m, 'n_time_points': nt,
                     'dp_total_cost': dp.total_cost, 'dp_solve_time_s': dp.solve_time_s,
                     'milp': milp, 'difference': common.relative_difference(
                         milp['total_cost'], dp.total_cost)})
        common.progress(f'  {n}×{m}×{nt}: DP {dp.total_cost:.6g} ({dp.solve_time_s:.2f} s), '
                        f'MILP {milp["total_cost"]:.6g} ({milp["solve_time_s"]:.2f} s, gap '
                        f'{100 * milp["gap"]:.3g} %)')
    return rows


def _brute_force() -> list[dict]:
    rows = []
    for n, m, seed in BRUTE_CASES:
        prob = problem(n, m, BRUTE_POINTS, seed=seed)
        reference = exhaustive_any_order(prob)
        dp = schedule(prob).total_cost
        milp = schedule_milp(prob, options=MilpOptions(relative_gap=0.0)).total_cost
        rows.append({'robots': n, 'tasks': m, 'seed': seed, 'exhaustive': reference,
                     'dp': dp, 'milp': milp})
    return rows


def _line(n: int, m: int, nt: int, gap: float, seconds: float, period: float) -> dict:
    prob = problem(n, m, nt, period_s=period)
    row = _milp_row(prob, MilpOptions(relative_gap=gap, time_limit_s=seconds))
    row.update({'robots': n, 'tasks': m, 'n_time_points': nt, 'period_s': period,
                'target_gap': gap, 'target_s': seconds})
    common.progress(f'  {n}×{m}×{nt}, an object every {period:.3g} s: '
                    f'{row["total_cost"]:.6g}, bound {row["lower_bound"]:.6g}, gap '
                    f'{100 * row["gap"]:.3g} % in {row["solve_time_s"]:.2f} s')
    return row


def _online(n: int, m: int) -> dict:
    """The streaming re-plans of the module docstring on the n × m instance."""
    full = problem(n, m, 2)
    known_at = {j: full.pairs[(0, j)].start_min - LEAD_S for j in range(m)}
    committed = {}                       # task → (robot, start, duration, cost)
    tentative = []
    times, dropped_last = [], 0
    now = min(known_at.values())
    while len(committed) < m:
        for t in tentative:
            if t[2] < now + COMMIT_LEAD_S:
                committed[t[0]] = t[1:]
        free = {i: max((s + d for (r, s, d, _) in committed.values() if r == i),
                       default=-math.inf) for i in range(n)}
        pending = [j for j in range(m) if j not in committed and known_at[j] <= now]
        lead = now + COMMIT_LEAD_S
        if not pending and all(k <= now for k in known_at.values()):
            break
        pairs = {}
        for k, j in enumerate(pending):
            for i in range(n):
                p = full.pairs[(i, j)]
                lo = max(p.start_min, free[i], lead)
                if lo <= p.start_max:
                    at_home = free[i] == -math.inf
                    pairs[(i, k)] = RobotTask(cost=p.cost, first_cost=p.first_cost if at_home
                                              else None, start_min=lo - now,
                                              start_max=p.start_max - now,
                                              min_duration=p.min_duration,
                                              max_duration=p.max_duration)
        tentative = []
        if pairs:
            horizon = max(p.start_max + p.max_duration for p in pairs.values())
            sub = SchedulingProblem(n, len(pending), pairs, horizon,
                                    int(math.ceil(horizon / ONLINE_STEP_S)) + 1,
                                    full.idle_power)
            # Windows cut at the free times differ in width (Assumption 4.2.2), as in
            # the cell scheduler, which then schedules without the check too.
            result = schedule_by(sub, Method.AUTO, check=False, allow_unscheduled=True,
                                 milp_options=ONLINE_OPTIONS)
            times.append({'now_s': now, 'tasks': len(pending), 'method': result.method,
                          'solve_time_s': result.solve_time_s, 'gap': result.gap})
            tentative = [(pending[t.task], t.robot, now + t.start_s, t.duration_s, t.cost)
                         for t in result.tasks]
            dropped_last = len(result.unscheduled)
        now += BATCH_S
    motion = sum(c for (_, _, _, c) in committed.values())
    busy = {i: sum(d for (r, _, d, _) in committed.values() if r == i) for i in range(n)}
    # Idle energy over the offline problem's horizon [0, t^complete], so that the total
    # compares with the offline schedule of the same objects.
    idle = sum(full.idle_power_of(i) * (full.completion_time - busy[i]) for i in range(n))
    return {'robots': n, 'tasks': m, 'batch_s': BATCH_S, 'lead_s': LEAD_S,
            'replans': times, 'scheduled': len(committed), 'dropped_at_last': dropped_last,
            'motion_cost': motion, 'idle_energy': idle, 'total_cost': motion + idle,
            'max_solve_time_s': max(t['solve_time_s'] for t in times)}


def _targets(data: dict) -> list[dict]:
    out = []
    worst = max(abs(r['difference']) for r in data['dp_cases'])
    out.append({'name': f'MILP equal to the DP within {100 * DP_TOLERANCE:g} % on every '
                        f'DP-solvable instance ({len(data["dp_cases"])})',
                'passed': worst <= DP_TOLERANCE and
                all(not r['milp']['violations'] for r in data['dp_cases']),
                'detail': f'largest |difference| {100 * worst:.3g} %'})
    off = [r for r in data['brute_force'] if not all(
        abs(r[k] - r['exhaustive']) <= 1e-7 * max(1.0, abs(r['exhaustive']))
        for k in ('dp', 'milp'))]
    out.append({'name': 'exhaustive search agrees with the DP and the MILP',
                'passed': not off,
                'detail': f'{len(data["brute_force"]) - len(off)} of '
                          f'{len(data["brute_force"])} instances agree'})
    for row in data['lines']:
        if row['period_s'] != CONVEYOR_PERIOD_S:
            continue
        out.append({'name': f'{row["robots"]} robots × {row["tasks"]} tasks: proven within '
                            f'{100 * row["target_gap"]:g} % in ≤ {row["target_s"]:g} s',
                    'passed': bool(row['gap'] <= row['target_gap'] and
                                   row['solve_time_s'] <= row['target_s'] and
                                   not row['violations']),
                    'detail': f'gap {100 * row["gap"]:.3g} % (bound '
                              f'{row["lower_bound"]:.6g}) in {row["solve_time_s"]:.2f} s'})
    online = data['online']
    out.append({'name': f'online, {online["robots"]} robots: every re-plan within its '
                        f'{BATCH_S:g} s batch window',
                'passed': online['max_solve_time_s'] <= BATCH_S and
                online['scheduled'] == online['tasks'],
                'detail': f'{len(online["replans"])} re-plans, longest '
                          f'{online["max_solve_time_s"]:.2f} s; {online["scheduled"]} of '
                          f'{online["tasks"]} objects done'})
    return out


def markdown(data: dict) -> str:
    out = ['## Scheduling many robots: the MILP (HiGHS)', '']
    if data['quick']:
        out += ['> **Quick run** (`--quick`): fewer DP cases — a smoke test, not figures to '
                'quote.', '']
    out += [common.reproduce(NAME) + f' Figures: `docs/{JSON_NAME}`.', '',
            common.machine_line(data['machine']), '',
            'Synthetic convex cost models C(T) = G₁/T³ + G₂/T + G₃·T (no trajectory is '
            'optimized here; `bench/scheduler_milp.py`). The MILP runs single-threaded; '
            'its stops are the relative gap and a node limit (deterministic), the wall-clock '
            'limit a safety net.', '', '### DP and MILP on the same grid', '']
    rows = [(f'{r["robots"]}×{r["tasks"]}', r['n_time_points'],
             common.fmt(r['dp_total_cost'], 7), f'{r["dp_solve_time_s"]:.2f}',
             common.fmt(r['milp']['total_cost'], 7), f'{r["milp"]["solve_time_s"]:.2f}',
             f'{100 * r["milp"]["gap"]:.3g}', f'{100 * r["difference"]:+.3g}')
            for r in data['dp_cases']]
    out += [common.table(('robots×tasks', 'N_t', 'DP total [J]', 'DP [s]', 'MILP total [J]',
                          'MILP [s]', 'MILP gap [%]', 'MILP − DP [%]'), rows), '',
            '### Exhaustive search', '']
    rows = [(f'{r["robots"]}×{r["tasks"]}', r['seed'], common.fmt(r['exhaustive'], 9),
             common.fmt(r['dp'], 9), common.fmt(r['milp'], 9)) for r in data['brute_force']]
    out += [common.table(('robots×tasks', 'seed', 'exhaustive [J]', 'DP [J]', 'MILP [J]'),
                         rows), '', '### Lines beyond the DP', '']
    rows = [(f'{r["robots"]}×{r["tasks"]}', r['n_time_points'], f'{r["period_s"]:.3g}',
             common.fmt(r['total_cost'], 7), common.fmt(r['lower_bound'], 7),
             f'{100 * r["gap"]:.3g}', f'{r["solve_time_s"]:.2f}',
             f'{100 * r["target_gap"]:g} % / {r["target_s"]:g} s')
            for r in data['lines']]
    out += [common.table(('robots×tasks', 'N_t', 'object every [s]', 'schedule [J]',
                          'bound [J]', 'gap [%]', 'time [s]', 'stop at'), rows), '']
    online = data['online']
    offline = next(r for r in data['lines'] if r['robots'] == online['robots'] and
                   r['tasks'] == online['tasks'] and r['period_s'] == CONVEYOR_PERIOD_S)
    extra = common.relative_difference(online['total_cost'], offline['total_cost'])
    out += ['### Online', '',
            f'{online["robots"]} robots, {online["tasks"]} objects streaming in (each known '
            f'{LEAD_S:g} s before robot 1 can reach it), a re-plan every {BATCH_S:g} s of '
            f'cell time committing what starts within {COMMIT_LEAD_S:g} s: '
            f'{len(online["replans"])} re-plans of up to '
            f'{max(r["tasks"] for r in online["replans"])} pending objects, the longest '
            f'{online["max_solve_time_s"]:.2f} s. Total (motion + idle over the same '
            f'horizon) {online["total_cost"]:.6g} J against the offline schedule\'s '
            f'{offline["total_cost"]:.6g} J (bound {offline["lower_bound"]:.6g} J; grids '
            f'of Δ = {ONLINE_STEP_S:g} s and t^complete/(N_t − 1)): '
            f'{100 * extra:+.2f} %.', '']
    out += common.targets_markdown(data['targets'])
    return '\n'.join(out)


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run the MILP benchmark; write ``scheduler_milp_benchmark.json`` into ``out_dir``.

    Returns:
        {'name', 'markdown', 'targets', 'data'}.
    """
    out_dir = Path(out_dir)
    started = time.monotonic()
    data = {'quick': quick, 'machine': common.machine()}
    common.progress('scheduler_milp: DP and MILP side by side')
    data['dp_cases'] = _dp_side_by_side(QUICK_DP_CASES if quick else DP_CASES)
    common.progress('scheduler_milp: exhaustive search')
    data['brute_force'] = _brute_force()
    common.progress('scheduler_milp: lines of 4 and 12 robots')
    data['lines'] = []
    for n, m, nt, gap, seconds in LINE_TARGETS:
        for period in (CONVEYOR_PERIOD_S, CONVEYOR_PERIOD_S * 2 / n):
            data['lines'].append(_line(n, m, nt, gap, seconds, period))
    common.progress('scheduler_milp: online re-plans of the 12-robot line')
    data['online'] = _online(12, 100)
    data['targets'] = _targets(data)
    return common.finish_section(NAME, out_dir, JSON_NAME, data, markdown, started)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer DP cases')
    parser.add_argument('--out', type=Path, default=common.REPO / 'docs',
                        help='directory for the JSON (default: docs/)')
    args = parser.parse_args(argv)
    print(run(args.out, quick=args.quick)['markdown'])
    return 0


if __name__ == '__main__':
    sys.exit(main())
