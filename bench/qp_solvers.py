"""Benchmark of the QP solver inside the SQP (``trajectory/qp.py``): DAQP, warm-started
from the last subproblem's active set as the SQP runs it, against other maintained QP
solvers on the same subproblems.

Every subproblem that the SQP solves in a plan is recorded as it is handed to DAQP
(``daqp.Model.setup``'s arguments in ``qp.Subproblem.solve``: the regularized B, the
gradient, the rows of the working set with the equalities, the bounds on d within the
step bound, and the active set the SQP starts DAQP from), then solved again by each
solver, one after the other in the order of the plan:

- DAQP from the SQP's active set (what the product runs) and DAQP cold;
- ProxQP (proxsuite's dense augmented-Lagrangian solver), PIQP (dense interior point),
  HiGHS's QP and quadprog (Goldfarb–Idnani), cold, through qpsolvers. (ProxQP
  warm-started from the last subproblem's primal-dual solution took its iteration limit
  on a fifth of P5's subproblems, 2 s and more each: no faster start than cold.)

A solve agrees where its step keeps the subproblem's rows and bounds to 1e-6 and its
objective ½dᵀBd + gᵀd is within 1e-6 (relative to ½|d|ᵀB|d| + |g|ᵀ|d|, the scale of its
terms) of DAQP's. Subproblems the SQP solved in their elastic form (no step keeps the
linearization) are left out: their form is the product's own.

``run(out_dir)`` writes ``qp_solvers_benchmark.json`` into ``out_dir`` and returns the
markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import dataclasses
import statistics
import sys
import time
import types
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import daqp
import numpy as np
import qpsolvers
from scipy import sparse

from bench import ab, common
from bench.optimality import REFINE_TO
from energy_planner.trajectory import qp
from energy_planner.trajectory.optimizer import plan

NAME = 'qp_solvers'
JSON_NAME = 'qp_solvers_benchmark.json'
# The plans whose subproblems are replayed: small, mid-size and the largest the product
# solves (P5 refined to k = 16, its last rung 206 variables), collisions included.
CASES = ('P1', 'P4', 'P5', 'P6', 'pick-above-place-payload (collisions)', 'P5 refined')
QUICK_CASES = ('P1', 'P5', 'P5 refined')
SOLVERS = ('daqp', 'daqp cold', 'proxqp', 'piqp', 'highs', 'quadprog')
TOLERANCE = 1e-6


@dataclasses.dataclass
class Recorded:
    """One subproblem as the SQP hands it to DAQP (``daqp.Model.setup``'s arguments):
    minimize ½ dᵀ h d + gᵀ d subject to lower ≤ (d, a d) ≤ upper, ``sense`` DAQP's flags
    (equalities, and the active set the SQP starts from)."""

    h: np.ndarray
    g: np.ndarray
    a: np.ndarray
    upper_all: np.ndarray
    lower_all: np.ndarray
    sense: np.ndarray

    @property
    def size(self) -> int:
        return len(self.g)

    @property
    def _equality(self) -> np.ndarray:
        return self.sense[self.size:] == qp.EQUALITY

    @property
    def lower(self) -> np.ndarray:
        return self.lower_all[:self.size]

    @property
    def upper(self) -> np.ndarray:
        return self.upper_all[:self.size]

    @property
    def rows(self) -> np.ndarray:
        """The inequality rows (their lower bounds are absent: rows d ≤ upper_rows)."""
        return self.a[~self._equality]

    @property
    def upper_rows(self) -> np.ndarray:
        return self.upper_all[self.size:][~self._equality]

    @property
    def a_eq(self) -> np.ndarray:
        return self.a[self._equality]

    @property
    def b_eq(self) -> np.ndarray:
        return self.upper_all[self.size:][self._equality]

    def objective(self, d: np.ndarray) -> tuple[float, float]:
        """½dᵀhd + gᵀd and the scale of its terms."""
        return (0.5 * d @ self.h @ d + self.g @ d,
                0.5 * np.abs(d) @ np.abs(self.h) @ np.abs(d) + np.abs(self.g) @ np.abs(d))

    def violation(self, d: np.ndarray) -> float:
        row = np.concatenate([d, self.a @ d])
        return max(float(np.max(row - self.upper_all, initial=0.0)),
                   float(np.max(self.lower_all - row, initial=0.0)))


class _RecordingModel:
    """daqp.Model that keeps what its first solve after ``setup`` solved, where DAQP
    found the optimum (a subproblem that fails goes on in its elastic form, which is
    the product's own)."""

    def __init__(self, out: list):
        self._model, self._out, self._setup = daqp.Model(), out, None

    def setup(self, h, g, a, upper, lower, sense):
        self._setup = Recorded(*(np.array(v) for v in (h, g, a, upper, lower, sense)))
        return self._model.setup(h, g, a, upper, lower, sense)

    def solve(self):
        result = self._model.solve()
        if self._setup is not None and result[2] in qp.DAQP_OPTIMAL:
            self._out.append(self._setup)
        self._setup = None
        return result

    def update(self, **kwargs):
        return self._model.update(**kwargs)


def record(problem) -> list[Recorded]:
    """The subproblems of one plan of ``problem``, in order (the elastic ones left out)."""
    out = []
    qp.daqp = types.SimpleNamespace(Model=lambda: _RecordingModel(out), solve=daqp.solve)
    try:
        plan(problem)
    finally:
        qp.daqp = daqp
    return out


def _daqp(s: Recorded, warm: bool):
    sense = s.sense if warm else np.where(s.sense == qp.ACTIVE, 0, s.sense).astype(np.int32)
    d, _, flag, _ = daqp.solve(s.h, s.g, s.a, s.upper_all, s.lower_all, sense)
    return np.asarray(d) if flag in qp.DAQP_OPTIMAL else None


# Tolerances that reach DAQP's accuracy on these subproblems (their defaults, 1e-8 and
# looser, leave steps whose objective differs from DAQP's by 1e-4 and more of its scale).
QPSOLVERS_SETTINGS = {
    'proxqp': {'backend': 'dense', 'eps_abs': 1e-10, 'eps_rel': 0.0},
    'piqp': {'backend': 'dense', 'eps_abs': 1e-10, 'eps_rel': 1e-10},
    'highs': {'primal_feasibility_tolerance': 1e-10, 'dual_feasibility_tolerance': 1e-10,
              'threads': 1},
    'quadprog': {},
}


def _qpsolvers(name: str):
    """(prepare, solve) of a cold solve through qpsolvers: the Problem, sparse where
    the solver takes CSC matrices, is built before the clock starts."""
    def prepare(s: Recorded):
        p = len(s.b_eq)
        matrices = [s.h, s.rows, s.a_eq if p else None]
        if name == 'highs':
            matrices = [None if a is None else sparse.csc_matrix(a) for a in matrices]
        h, rows, a_eq = matrices
        return qpsolvers.Problem(h, s.g, rows, s.upper_rows, a_eq, s.b_eq if p else None,
                                 _finite(s.lower), _finite(s.upper))

    def solve(problem):
        solution = qpsolvers.solve_problem(problem, name, **QPSOLVERS_SETTINGS[name])
        return solution.x if solution.found else None
    return prepare, solve


def _solver(name: str):
    """(prepare, solve) of a solver of SOLVERS; prepare is not timed."""
    if name == 'daqp':
        return (lambda s: s), (lambda s: _daqp(s, True))
    if name == 'daqp cold':
        return (lambda s: s), (lambda s: _daqp(s, False))
    return _qpsolvers(name)


def replay(subproblems: list[Recorded]) -> dict:
    """Per solver: the time of each solve and how many agree with the step of DAQP from
    the SQP's active set (the first of SOLVERS)."""
    out, reference = {}, None
    for name in SOLVERS:
        prepare, solve = _solver(name)
        times, steps = [], []
        for s in subproblems:
            prepared = prepare(s)
            started = time.perf_counter()
            steps.append(solve(prepared))
            times.append(time.perf_counter() - started)
        reference = reference or steps
        agree, worst = 0, 0.0
        for s, d, ref in zip(subproblems, steps, reference):
            if d is None or ref is None:
                continue
            f, scale = s.objective(d)
            gap = abs(f - s.objective(ref)[0]) / max(scale, 1e-300)
            worst = max(worst, gap)
            agree += gap <= TOLERANCE and s.violation(d) <= TOLERANCE
        out[name] = {'times_s': times, 'agree': agree, 'worst_gap': worst,
                     'total_s': sum(times), 'median_s': statistics.median(times)}
    return out


def _span(sizes) -> str:
    sizes = sorted(set(sizes))
    return f'{sizes[0]}' if len(sizes) == 1 else f'{sizes[0]}–{sizes[-1]}'


def _finite(bound: np.ndarray) -> np.ndarray:
    """DAQP's ±1e30 as ±inf, the absent bound of the others."""
    return np.where(np.abs(bound) >= qp.INFINITY, np.copysign(np.inf, bound), bound)


def cases(quick: bool) -> dict:
    """name → TrajectoryProblem: of the solvers benchmark and P5 refined to
    ``optimality.REFINE_TO`` (``ab.cases``' problems)."""
    problems = ab.cases()
    return {name: problems[name] for name in (QUICK_CASES if quick else CASES)}


def _targets(data: dict) -> list[dict]:
    missed, slower = [], []
    warm = cold = 0.0
    for name, case in data['cases'].items():
        ours = case['solvers']['daqp']
        warm += ours['total_s']
        cold += case['solvers']['daqp cold']['total_s']
        if ours['agree'] < case['subproblems']:
            missed.append(f'{name}: {ours["agree"]} of {case["subproblems"]}')
        faster = [s for s, r in case['solvers'].items()
                  if not s.startswith('daqp') and r['agree'] == case['subproblems'] and
                  r['total_s'] < ours['total_s']]
        if faster:
            slower.append(f'{name}: {", ".join(faster)}')
    return [
        {'name': 'DAQP from the SQP\'s active set solves every subproblem',
         'passed': not missed, 'detail': '; '.join(missed) or 'all'},
        {'name': 'no other library solves every subproblem of a plan in less time than '
                 'DAQP from the SQP\'s active set', 'passed': not slower,
         'detail': '; '.join(slower) or 'none'},
        {'name': 'the SQP\'s warm start pays: DAQP from its active set takes less time over '
                 'all plans than DAQP cold', 'passed': warm < cold,
         'detail': f'{warm * 1e3:.0f} ms against {cold * 1e3:.0f} ms'}]


def markdown(data: dict) -> str:
    out = ['## QP subproblem', '',
           common.reproduce(NAME) + f' Figures: `docs/{JSON_NAME}`.', '',
           common.machine_line(data['machine']), '',
           'The subproblems of one plan of each problem (default `SolverOptions`; P5 also '
           f'refined to k = {REFINE_TO}, every rung), recorded as the SQP hands them to DAQP '
           'and solved again by each solver in the order of the plan: DAQP from the SQP\'s '
           'active set (the product) and cold; ProxQP and PIQP (dense), HiGHS and quadprog, '
           'cold, through qpsolvers, at tolerances of 1e-10. *Agree*: the step keeps the '
           'rows and bounds to 1e-6 and its '
           'objective is DAQP\'s to 1e-6 of the scale of its terms. Time: per solve, median '
           'and the sum over the plan; ratio: the sum to DAQP\'s from the active set.', '']
    rows = []
    for name, case in data['cases'].items():
        ours = case['solvers']['daqp']['total_s']
        for solver, r in case['solvers'].items():
            rows.append((name, f'{case["variables"]}', f'{case["rows"]}',
                         f'{case["subproblems"]}', solver,
                         f'{r["agree"]} of {case["subproblems"]}', f'{r["worst_gap"]:.0e}',
                         common.ms(r['median_s']), common.ms(r['total_s']),
                         f'{r["total_s"] / ours:.2f}'))
    out += [common.table(('plan', 'variables n', 'rows (median)', 'subproblems', 'solver',
                          'agree', 'largest gap', 'median [ms]', 'sum [ms]', 'ratio'), rows),
            '']
    out += common.targets_markdown(data['targets'])
    return '\n'.join(out)


def run(out_dir: Path, quick: bool = False) -> dict:
    """Record and replay the subproblems; write ``qp_solvers_benchmark.json``."""
    started = time.monotonic()
    data = {'quick': quick, 'machine': common.machine(), 'cases': {}}
    for name, problem in cases(quick).items():
        subproblems = record(problem)
        result = replay(subproblems)
        data['cases'][name] = {
            'subproblems': len(subproblems),
            'variables': _span(s.size for s in subproblems),
            'rows': int(statistics.median(len(s.upper_rows) for s in subproblems)),
            'solvers': {s: {k: v for k, v in r.items() if k != 'times_s'}
                        for s, r in result.items()}}
        common.progress(f'  {name}: ' + ', '.join(
            f'{s} {common.ms(r["total_s"])} ms ({r["agree"]}/{len(subproblems)})'
            for s, r in result.items()))
    data['targets'] = _targets(data)
    return common.finish_section(NAME, out_dir, JSON_NAME, data, markdown, started)


if __name__ == '__main__':
    result = run(common.REPO / 'docs', quick='--quick' in sys.argv)
    print(result['markdown'])
