"""Benchmark of plan quality against the best known optima of the reference problems.

``reference_optima.yaml`` (beside this file, the shared benchmark's ``reference.yaml``)
holds, per problem of ``problems.yaml``, the best optimum found by direct transcription
with every limit held at every node (IPOPT from several starts). Per problem, knot
placement (``SolverOptions.knot_placement``: the thesis's uniform knots and the default
Chebyshev–Lobatto knots) and number of interior control points k, with every other
option at its default: the referee's cost, its ratio to the best known optimum, the
median solve time of ``REPEATS`` plans, and how the plan ended.

``run(out_dir)`` writes ``optimality_benchmark.json`` into ``out_dir`` and returns the
markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import yaml

from bench import common
from energy_planner.problem_file import load_problem_file
from energy_planner.trajectory.optimizer import plan
from energy_planner.trajectory.problem import DEFAULT_INTERIOR_CONTROL_POINTS, SolverOptions
from energy_planner.trajectory.spline import DEFAULT_KNOT_PLACEMENT, KNOT_PLACEMENTS

NAME = 'optimality'
JSON_NAME = 'optimality_benchmark.json'
OPTIMA = Path(__file__).resolve().parent / 'reference_optima.yaml'
OWN_PROBLEMS = Path(__file__).resolve().parent / 'own_problems.yaml'
CONTROL_POINTS = (5, 8, 12)
REFINE_TO = 16                       # max_interior_control_points of the refined rows
STARTS = 3                           # options.starts of the rows with more starts
QUICK_CONTROL_POINTS = (5,)
REPEATS = 3
QUICK_REPEATS = 1
RATIO_TARGET = 1.03                  # cost / best known, every problem
TIME_TARGET_S = 0.5                  # median, every problem


def _record(problem_id: str, spec, placement: str, k: int, best: float,
            repeats: int, refine_to: int = 0, starts: int = 1) -> dict:
    options = SolverOptions(interior_control_points=k, knot_placement=placement,
                            max_interior_control_points=refine_to, starts=starts)
    times, result = [], None
    for _ in range(repeats):
        problem = spec.problem(options)
        started = time.perf_counter()
        result = plan(problem)
        times.append(time.perf_counter() - started)
    return {'problem': problem_id, 'placement': placement, 'k': k, 'refine_to': refine_to,
            'starts': starts, 'start_won': result.start,
            'reached_k': result.trajectory.spline.n_interior if result.trajectory else None,
            'status': result.status.value, 'termination': result.termination,
            'cost': result.cost, 'best_known': best, 'ratio': result.cost / best,
            'duration_s': result.duration, 'solve_time_s': common.summary(times)}


def _quality_targets(rows: list[dict], label: str) -> list[dict]:
    worst = max(rows, key=lambda r: r['ratio'])
    slowest = max(rows, key=lambda r: r['solve_time_s']['median'])
    return [
        {'name': f'every problem within {RATIO_TARGET - 1:.0%} of its best known optimum '
                 f'({label})', 'passed': worst['ratio'] <= RATIO_TARGET,
         'detail': f'worst {worst["problem"]} at {worst["ratio"]:.3f}; within: '
                   f'{sum(r["ratio"] <= RATIO_TARGET for r in rows)} of {len(rows)}'},
        {'name': f'every plan in ≤ {common.ms(TIME_TARGET_S)} ms (median; {label})',
         'passed': slowest['solve_time_s']['median'] <= TIME_TARGET_S,
         'detail': f'slowest {slowest["problem"]}, '
                   f'{common.ms(slowest["solve_time_s"]["median"])} ms'}]


def _targets(data: dict) -> list[dict]:
    def rows(records, placement, refine_to=0):
        """The rows at the default k and one start."""
        return [r for r in records if r['placement'] == placement and r['starts'] == 1
                and r['k'] == DEFAULT_INTERIOR_CONTROL_POINTS and r['refine_to'] == refine_to]

    dearer = []
    for records in (data['records'], data['own']):
        thesis = {r['problem']: r['cost'] for r in rows(records, 'uniform')}
        dearer += [r['problem'] for r in rows(records, DEFAULT_KNOT_PLACEMENT)
                   if r['cost'] > thesis[r['problem']]]
    return _quality_targets(rows(data['records'], DEFAULT_KNOT_PLACEMENT), 'defaults') + \
        _quality_targets(rows(data['records'], DEFAULT_KNOT_PLACEMENT, REFINE_TO),
                         f'refined up to k = {REFINE_TO}') + [
        {'name': 'no default plan dearer than on the thesis\'s uniform knots',
         'passed': not dearer, 'detail': ', '.join(dearer) or 'none'},
        {'name': 'every plan held its limits by the independent check',
         'passed': all(r['status'] == 'success' for r in data['records'] + data['own']),
         'detail': ', '.join(f'{r["problem"]} {r["placement"]} k={r["k"]}: {r["status"]}'
                             for r in data['records'] + data['own']
                             if r['status'] != 'success') or 'all'},
    ]


def markdown(data: dict) -> str:
    out = ['## Plan quality against the best known optima', '',
           common.reproduce(NAME) +
           f' Problems: `{common.display_path(data["problems_file"])}`; best known '
           f'optima: `bench/reference_optima.yaml` (direct transcription, every limit held '
           f'at every node, IPOPT from several starts; local optima, so upper bounds). '
           f'Figures: `docs/{JSON_NAME}`.', '', common.machine_line(data['machine']), '',
           f'Default `SolverOptions` but the knot placement, k and, in the rows "k → '
           f'reached (≤ top)", the refinement (`max_interior_control_points` = top, '
           f'`trajectory/resolution.py`), and `starts` (`trajectory/starts.py`: with free '
           f'durations the held guess, then the guess stretched in each free sector; '
           f'else random perturbations; *start that won*: `PlanResult.start`, the start '
           f'of the cheapest plan, a refined plan\'s that of its first rung). Cost: the '
           f'referee\'s. '
           f'Solve time: median of {data["repeats"]} plans. Without a best known optimum '
           f'in the file: {", ".join(data["without_optimum"]) or "none"}.', '',
           '### Knot placement', '']
    out += [_table(data['records'], 'best known'), '',
            '### Problems of our own', '',
            f'`bench/own_problems.yaml`: other poses, durations, payloads and two via '
            f'points on the same robot. No external method has solved them, so the ratio is '
            f'to the cheapest plan of this table for the problem (*best found*).', '',
            _table(data['own'], 'best found'), '']
    out += common.targets_markdown(data['targets'])
    return '\n'.join(out)


def _table(records: list[dict], best_name: str) -> str:
    rows = [(r['problem'], r['placement'],
             f'{r["k"]} → {r["reached_k"]} (≤ {r["refine_to"]})' if r['refine_to'] else r['k'],
             r['starts'], r.get('start_won', ''), r['status'], r['termination'],
             common.fmt(r['cost'], 6),
             common.fmt(r['best_known'], 6), f'{r["ratio"]:.3f}', f'{r["duration_s"]:.3f}',
             common.ms(r['solve_time_s']['median'])) for r in records]
    return common.table(('problem', 'knots', 'k', 'starts', 'start that won', 'status',
                         'termination', 'cost', best_name, 'ratio', 'T [s]', 'solve [ms]'),
                        rows)


def _progress(record: dict) -> None:
    common.progress(f'  {record["problem"]} {record["placement"]} k={record["k"]} → '
                    f'{record["reached_k"]}, starts {record["starts"]}: {record["status"]}, '
                    f'{common.fmt(record["cost"], 6)} ({record["ratio"]:.3f}), '
                    f'{common.ms(record["solve_time_s"]["median"])} ms')


def _own(repeats: int) -> list[dict]:
    """The problems of our own, uniform and default knots at the default k and refined
    to REFINE_TO; each ratio to the cheapest of its problem's plans."""
    records = []
    for problem_id, spec in load_problem_file(OWN_PROBLEMS).problems.items():
        mine = [_record(problem_id.split('-', 1)[0], spec, placement, k, math.nan,
                        repeats, refine_to)
                for placement, k, refine_to in (
                    ('uniform', DEFAULT_INTERIOR_CONTROL_POINTS, 0),
                    (DEFAULT_KNOT_PLACEMENT, DEFAULT_INTERIOR_CONTROL_POINTS, 0),
                    (DEFAULT_KNOT_PLACEMENT, DEFAULT_INTERIOR_CONTROL_POINTS, REFINE_TO))]
        best = min(r['cost'] for r in mine if r['status'] == 'success')
        for r in mine:
            r['best_known'], r['ratio'] = best, r['cost'] / best
            _progress(r)
        records += mine
    return records


def run(out_dir: Path, quick: bool = False) -> dict:
    """Plan every reference problem at every (knot placement, k), and refined from the
    defaults up to k = REFINE_TO, then the problems of our own; write
    ``optimality_benchmark.json`` into ``out_dir``.

    Returns:
        {'name', 'markdown', 'targets', 'data'}.
    """
    started = time.monotonic()
    repeats = QUICK_REPEATS if quick else REPEATS
    optima = yaml.safe_load(OPTIMA.read_text())['reference']
    specs = load_problem_file(common.problems_path()).problems
    data = {'quick': quick, 'problems_file': str(common.problems_path()),
            'machine': common.machine(), 'repeats': repeats, 'records': []}
    data['without_optimum'] = [pid for pid in specs if pid not in optima]
    for problem_id, spec in specs.items():
        if problem_id not in optima:
            continue
        settings = [(placement, k, 0, 1) for placement in KNOT_PLACEMENTS
                    for k in (QUICK_CONTROL_POINTS if quick else CONTROL_POINTS)]
        settings += [(DEFAULT_KNOT_PLACEMENT, DEFAULT_INTERIOR_CONTROL_POINTS, REFINE_TO, 1),
                     (DEFAULT_KNOT_PLACEMENT, DEFAULT_INTERIOR_CONTROL_POINTS, 0, STARTS)]
        for placement, k, refine_to, n_starts in settings:
            record = _record(problem_id.split('-', 1)[0], spec, placement, k,
                             optima[problem_id]['cost'], repeats, refine_to, n_starts)
            data['records'].append(record)
            _progress(record)
    data['own'] = _own(repeats)
    data['targets'] = _targets(data)
    return common.finish_section(NAME, out_dir, JSON_NAME, data, markdown, started)
