"""Benchmark of the energy-optimal trajectory generator (thesis ch. 3) on the reference
problems of the shared benchmark (``problems.yaml``).

For every problem, with default ``SolverOptions``: the plan (solved ``REPEATS`` times
for its solve time), its exact cost by the referee, limits and boundary error, and the
Ruckig time-optimal baseline through the same waypoints (thesis 3.5, with Ruckig in place
of Reflexxes). Then four checks of the method itself:

* free-time optimum: a free-duration plan re-solved at 0.95·T* and 1.05·T* must not be
  cheaper (T* is a true optimum of the duration);
* convergence: P1 re-solved with 3× the interior control points and 2× the quadrature
  points;
* gradient speed: one analytic gradient against central differences of the optimizer's
  own quadrature cost;
* the control-point study of thesis Fig. 3.3: P1 cost and solve time against k;
* where the solve time goes: per problem, the share inside NLopt's SLSQP itself (its QP
  subproblem and quasi-Newton update, without our callbacks) against our evaluations and
  the rest of ``plan``; and SLSQP's own time per iteration on synthetic problems of n
  variables and m inequality rows.

``run(out_dir)`` writes ``trajectory_benchmark.json`` and ``control_points.png`` into
``out_dir`` and returns the markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import cProfile
import dataclasses
import math
import pstats
import sys
import time
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pinocchio as pin

from bench import common
import nlopt

from energy_planner.problem_file import ProblemSpec, load_problem_file
from energy_planner.trajectory import energy
from energy_planner.trajectory.comparison import compare
from energy_planner.trajectory.dynamics import inverse_dynamics
from energy_planner.trajectory.evaluate import uniform_grid
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import LIMIT_TOLERANCE, TrajectoryOptimizer, plan
from energy_planner.trajectory.problem import Duration, SolverOptions

NAME = 'trajectory'
JSON_NAME = 'trajectory_benchmark.json'
PLOT_NAME = 'control_points.png'

REPEATS = 5
QUICK_REPEATS = 2
STUDY_CONTROL_POINTS = (2, 3, 4, 5, 6, 8, 10, 12)
QUICK_STUDY_CONTROL_POINTS = (2, 4, 8)
STUDY_REPEATS = 3
QUICK_STUDY_REPEATS = 1
STUDY_BUDGET_S = 120.0
FINE_BUDGET_S = 300.0
FREE_TIME_FACTORS = (0.95, 1.05)
FREE_TIME_TOLERANCE = 1e-3           # relative
GRADIENT_REPEATS = 30                # analytic gradients timed
FD_REPEATS = 5                       # full central-difference gradients timed
QUICK_GRADIENT_REPEATS, QUICK_FD_REPEATS = 10, 2
GRADIENT_PROBLEMS = ('P1', 'P5')
FD_STEP = 1e-6                       # relative to max(1, |x_i|)

BOUNDARY_TOLERANCE = 1e-6
# A joint is "at a limit" at a sample where |q̇| or |q̈| reaches this share of its limit.
AT_LIMIT_SHARE = 0.99
CONVERGENCE_TOLERANCE = 0.01
RUCKIG_TARGETS = (('P1', 0.66), ('P3', 0.80), ('P5', 0.40))
GRADIENT_SPEEDUP = 10.0
# SLSQP on a convex quadratic with m linear rows, n variables: (n, m) pairs, iterations.
SLSQP_SIZES = ((30, 1), (30, 100), (30, 300), (30, 600), (60, 300), (75, 650))
SLSQP_ITERATIONS = 40

UNITS = {Objective.EFFORT: 'N²·m²·s', Objective.ENERGY_LOSS: 'J',
         Objective.ENERGY_LOSS_SHARED_BUS: 'J'}


def short_id(problem_id: str) -> str:
    """'P1-effort-fixed' → 'P1'."""
    return problem_id.split('-', 1)[0]


# --- solving and recording ------------------------------------------------------------

def _solve(spec: ProblemSpec, options: SolverOptions, duration: Duration | None = None):
    """Build the problem (IK for task-space goals) and plan it: (problem, result or the
    exception plan raised, build time [s])."""
    started = time.perf_counter()
    problem = spec.problem(options, duration)
    built = time.perf_counter() - started
    try:
        return problem, plan(problem), built
    except Exception as error:       # recorded, not hidden: plan should not raise
        return problem, error, built


def _record(result) -> dict:
    """The figures of one plan (or of the exception it raised)."""
    if isinstance(result, Exception):
        return {'status': 'error', 'success': False,
                'message': f'plan raised {type(result).__module__}.{type(result).__name__}: '
                           f'{result}',
                'cost': math.nan, 'duration_s': math.nan, 'waypoint_times_s': None,
                'solve_time_s': math.nan, 'iterations': None, 'termination': 'exception',
                'limits': None, 'boundary_error': math.nan, 'at_limits': math.nan}
    limits = None
    if result.limits is not None:
        limits = {name: float(getattr(result.limits, name))
                  for name in ('torque', 'velocity', 'acceleration', 'position')}
        limits['worst'] = float(result.limits.worst())
    trajectory = result.trajectory
    return {'status': result.status.value, 'success': result.success,
            'message': result.message, 'cost': float(result.cost),
            'duration_s': float(result.duration),
            'waypoint_times_s': None if trajectory is None else
            [float(t) for t in trajectory.waypoint_times],
            'solve_time_s': float(result.solve_time_s), 'iterations': int(result.iterations),
            'termination': result.termination, 'limits': limits,
            'boundary_error': float(result.boundary_error),
            'at_limits': math.nan if trajectory is None else _share_at_limits(result)}


def _share_at_limits(result) -> float:
    """The share of the joint-time (samples × joints on the referee grid) at which a plan
    has a joint at AT_LIMIT_SHARE of its velocity or acceleration limit."""
    sampled = result.trajectory.sample(uniform_grid(result.trajectory.duration))
    limits = result.robot.limits
    at = (np.abs(sampled.qd) >= AT_LIMIT_SHARE * limits.velocity) | \
        (np.abs(sampled.qdd) >= AT_LIMIT_SHARE * limits.acceleration)
    return float(at.mean())


def _baseline(problem, result) -> dict:
    """Ruckig figures for a plan, and our cost relative to Ruckig at equal duration."""
    if isinstance(result, Exception):
        return {'available': False, 'message': 'no plan to compare with'}
    c = compare(problem, result)
    return {'available': c.available, 'message': c.message,
            'time_optimal_duration_s': c.time_optimal_duration_s,
            'time_optimal_cost': c.time_optimal_cost,
            'equal_duration_cost': c.equal_duration_cost,
            'ratio_to_equal_duration': result.cost / c.equal_duration_cost
            if math.isfinite(c.equal_duration_cost) and c.equal_duration_cost > 0 else math.nan,
            'time_optimal_torque_ratio': c.time_optimal_torque_ratio}


def _problem_figures(spec: ProblemSpec, repeats: int) -> tuple[dict, object, object]:
    """Solve one reference problem ``repeats`` times with default options."""
    runs, builds, problem, first = [], [], None, None
    for _ in range(repeats):
        problem_r, result, built = _solve(spec, SolverOptions())
        runs.append(_record(result))
        builds.append(built)
        if first is None:
            problem, first = problem_r, result
    record = dict(runs[0])
    costs = [r['cost'] for r in runs]
    record.update(
        id=spec.problem_id, short_id=short_id(spec.problem_id),
        objective=spec.objective.value, unit=UNITS[spec.objective],
        given_duration_s=spec.duration.value,
        repeats=repeats,
        statuses=[r['status'] for r in runs],
        costs=costs,
        all_success=all(r['success'] for r in runs),
        solve_time_s=common.summary(r['solve_time_s'] for r in runs),
        solve_times_s=[r['solve_time_s'] for r in runs],
        problem_build_s=common.summary(builds),
        cost_spread_rel=(max(costs) - min(costs)) / abs(min(costs))
        if all(math.isfinite(c) for c in costs) and min(costs) != 0 else math.nan,
        worst_limit_ratio=max((r['limits']['worst'] for r in runs if r['limits']),
                              default=math.nan),
        worst_boundary_error=max((r['boundary_error'] for r in runs), default=math.nan),
        ruckig=_baseline(problem, first))
    return record, problem, first


def _free_time_check(spec: ProblemSpec, record: dict) -> dict:
    """Re-solve a free-duration problem at fixed 0.95·T* and 1.05·T*."""
    t_star, free_cost = record['duration_s'], record['cost']
    out = {'id': spec.problem_id, 't_star_s': t_star, 'free_cost': free_cost,
           'tolerance_rel': FREE_TIME_TOLERANCE, 'sides': []}
    if not record['success']:
        out['neither_lower'] = None
        out['verdict'] = 'free-time plan failed'
        return out
    verdicts = []
    # Below the minimum feasible time nothing is cheaper, because nothing is feasible.
    fastest = plan(dataclasses.replace(spec.problem(SolverOptions(), Duration.free()),
                                       objective=Objective.TIME))
    out['t_min_s'] = fastest.duration if fastest.success else math.nan
    for factor in FREE_TIME_FACTORS:
        if fastest.success and factor * t_star < fastest.duration:
            out['sides'].append({'factor': factor, 'fixed_duration_s': factor * t_star,
                                 'status': 'below T_min', 'success': False, 'cost': math.nan,
                                 'rel_to_free': math.nan, 'lower': False})
            verdicts.append(f'{factor}·T* is below the minimum feasible time '
                            f'{fastest.duration:.4g} s')
            continue
        _, result, _ = _solve(spec, SolverOptions(), Duration.given(factor * t_star))
        side = _record(result)
        side.update(factor=factor, fixed_duration_s=factor * t_star,
                    rel_to_free=common.relative_difference(side['cost'], free_cost))
        if not side['success']:
            side['lower'] = None
            # The status alone can mislead: a solver failure is reported as infeasible.
            why = side['message'].split(':')[0] if side['status'] == 'error' else \
                f'{side["status"]}, termination: {side["termination"]}'
            verdicts.append(f'{factor}·T* not solved ({why})')
        else:
            side['lower'] = bool(side['cost'] < free_cost * (1.0 - FREE_TIME_TOLERANCE))
            if side['lower']:
                verdicts.append(f'{factor}·T* is cheaper by {-side["rel_to_free"]:.3%}')
        out['sides'].append(side)
    lower = [s['lower'] for s in out['sides']]
    out['neither_lower'] = None if None in lower and True not in lower else not any(lower)
    out['verdict'] = '; '.join(verdicts) or 'neither is cheaper'
    if out['neither_lower']:
        out['verdict'] = 'neither is cheaper' + (f' ({"; ".join(verdicts)})' if verdicts else '')
    return out


def _convergence(spec: ProblemSpec, default_cost: float) -> dict:
    """P1 with 3× interior control points and 2× quadrature points."""
    base = SolverOptions()
    fine = dataclasses.replace(base, interior_control_points=3 * base.interior_control_points,
                               quadrature_points=2 * base.quadrature_points,
                               time_budget_s=FINE_BUDGET_S)
    _, result, _ = _solve(spec, fine)
    record = _record(result)
    record.update(id=spec.problem_id,
                  default_options={'interior_control_points': base.interior_control_points,
                                   'quadrature_points': base.quadrature_points},
                  fine_options={'interior_control_points': fine.interior_control_points,
                                'quadrature_points': fine.quadrature_points,
                                'time_budget_s': fine.time_budget_s},
                  default_cost=default_cost, fine_cost=record['cost'],
                  rel_diff=common.relative_difference(default_cost, record['cost']))
    return record


class _QuadratureCost:
    """The optimizer's objective J(x) alone (effort, Gauss–Legendre, eq. 3.4.21) — τ by
    RNEA at the quadrature nodes, no derivatives — for central differences."""

    def __init__(self, optimizer: TrajectoryOptimizer):
        if optimizer.problem.objective is not Objective.EFFORT:
            raise ValueError('the cost-only evaluation is written for the effort objective')
        self.layout = optimizer.layout
        self.model = optimizer.robot.model
        self.pool = pin.ModelPool(self.model, 1)
        self.weights = optimizer.quadrature.weights
        self.basis = [tuple(b[p.integrand] for b in p.basis) for p in optimizer.points]

    def __call__(self, x: np.ndarray) -> float:
        cost = 0.0
        for s, (a0, a1, a2) in enumerate(self.basis):
            z, T, _ = self.layout.sector_state(x, s)
            tau = inverse_dynamics(self.pool, a0 @ z, a1 @ z / T, a2 @ z / T ** 2)
            cost += T * self.weights @ energy.effort(tau).value
        return float(cost)


def _gradient_speed(spec: ProblemSpec, repeats: int, fd_repeats: int) -> dict:
    """Median time of one analytic gradient (``TrajectoryOptimizer.evaluate``, which also
    returns every constraint row) against one central-difference gradient (2·n cost
    evaluations), at slightly perturbed copies of the initial guess (evaluate caches the
    last x). The two are timed in alternation (``repeats`` / ``fd_repeats`` analytic
    gradients before each central-difference one), so that their ratio compares them in
    the same state of a shared machine."""
    problem = spec.problem(SolverOptions())
    optimizer = TrajectoryOptimizer(problem)
    cost_only = _QuadratureCost(optimizer)
    x0 = problem.layout.initial_guess()
    n = x0.size
    rng = np.random.default_rng(0)
    scale = np.maximum(1.0, np.abs(x0))
    h = FD_STEP * scale

    def fresh():
        return x0 + 1e-9 * scale * rng.standard_normal(n)

    def central(x):
        g = np.empty(n)
        for i in range(n):
            step = np.zeros(n)
            step[i] = h[i]
            g[i] = (cost_only(x + step) - cost_only(x - step)) / (2.0 * h[i])
        return g

    optimizer.evaluate(fresh())              # warm-up (first-call allocations)
    analytic, fd, g_fd, x_fd = [], [], None, None
    for _ in range(fd_repeats):
        for _ in range(max(repeats // fd_repeats, 1)):
            x = fresh()
            started = time.perf_counter()
            optimizer.evaluate(x)
            analytic.append(time.perf_counter() - started)
        x = fresh()
        started = time.perf_counter()
        g_fd = central(x)
        fd.append(time.perf_counter() - started)
        x_fd = x
    ev = optimizer.evaluate(x_fd)
    g = ev.gradient
    analytic_s = common.summary(analytic)
    fd_s = common.summary(fd)
    return {'id': spec.problem_id, 'n_variables': n, 'cost_evaluations_per_fd': 2 * n,
            'analytic_s': analytic_s, 'central_difference_s': fd_s,
            'speedup': fd_s['median'] / analytic_s['median'],
            'cost_only_matches_rel': abs(cost_only(x_fd) - ev.cost) / abs(ev.cost),
            'gradient_agreement_rel': float(np.abs(g_fd - g).max() / np.abs(g).max()),
            'fd_step_rel': FD_STEP}


def _study(spec: ProblemSpec, control_points, repeats: int) -> list[dict]:
    """Thesis Fig. 3.3: P1 cost and solve time against the interior control points k."""
    rows = []
    for k in control_points:
        runs = []
        for _ in range(repeats):
            _, result, _ = _solve(spec, SolverOptions(interior_control_points=k,
                                                      time_budget_s=STUDY_BUDGET_S))
            runs.append(_record(result))
        row = dict(runs[0])
        row.update(interior_control_points=k, repeats=repeats,
                   solve_time_s=common.summary(r['solve_time_s'] for r in runs),
                   statuses=[r['status'] for r in runs])
        rows.append(row)
        common.progress(f'  k = {k:2d}: {row["status"]}, cost {common.fmt(row["cost"])}, '
                        f'{common.ms(row["solve_time_s"]["median"])} ms')
    return rows


def _time_split(spec: ProblemSpec) -> dict:
    """One SLSQP plan under cProfile: the time inside ``nlopt.opt.optimize`` excluding the
    Python callbacks it calls (SLSQP's own work), inside ``TrajectoryOptimizer.evaluate``
    (objective, gradient, rows and Jacobian), and the rest (set-up, working sets, the
    independent check, sampling)."""
    problem = spec.problem(SolverOptions(solver='slsqp'))
    profile = cProfile.Profile()
    started = time.perf_counter()
    profile.enable()
    result = plan(problem)
    profile.disable()
    total = time.perf_counter() - started
    stats = pstats.Stats(profile).stats
    slsqp = sum(v[2] for k, v in stats.items() if 'opt_optimize' in k[2])
    evaluate = sum(v[3] for k, v in stats.items()
                   if k[2] == 'evaluate' and k[0].endswith('optimizer.py'))
    return {'id': spec.problem_id, 'status': result.status.value, 'total_s': total,
            'iterations': result.iterations, 'n_variables': problem.layout.size,
            'slsqp_s': slsqp, 'evaluate_s': evaluate, 'other_s': total - slsqp - evaluate}


def _slsqp_scaling() -> list[dict]:
    """SLSQP's own time per iteration: min ½‖x − c‖²_Q + Σ(x − c)⁴ under m random linear
    rows Ax ≤ b, half of them active at the optimum's neighbourhood (b small), for
    SLSQP_ITERATIONS evaluations; the callbacks' time is subtracted."""
    rng = np.random.default_rng(0)
    rows = []
    for n, m in SLSQP_SIZES:
        a = rng.standard_normal((m, n))
        b = np.abs(rng.standard_normal(m)) + 0.1
        q = rng.standard_normal((n, n))
        q = q @ q.T + n * np.eye(n)
        c = 5.0 * rng.standard_normal(n)
        inside = [0.0]
        evaluations = [0]

        def objective(x, grad):
            started = time.perf_counter()
            d = x - c
            if grad.size:
                grad[:] = q @ d + 4.0 * d ** 3
            evaluations[0] += 1
            inside[0] += time.perf_counter() - started
            return float(0.5 * d @ q @ d + (d ** 4).sum())

        def constraints(result, x, grad):
            started = time.perf_counter()
            result[:] = a @ x - b
            if grad.size:
                grad[:] = a
            inside[0] += time.perf_counter() - started

        opt = nlopt.opt(nlopt.LD_SLSQP, n)
        opt.set_min_objective(objective)
        opt.add_inequality_mconstraint(constraints, np.full(m, 1e-8))
        opt.set_ftol_rel(1e-14)
        opt.set_maxeval(SLSQP_ITERATIONS)
        started = time.perf_counter()
        try:
            opt.optimize(np.zeros(n))
        except nlopt.RoundoffLimited:
            pass
        total = time.perf_counter() - started
        rows.append({'n': n, 'm': m, 'evaluations': evaluations[0],
                     'per_evaluation_s': (total - inside[0]) / max(evaluations[0], 1)})
    return rows


def _plot(rows: list[dict], unit: str, path: Path, default_k: int) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    k = [r['interior_control_points'] for r in rows]
    cost = [r['cost'] for r in rows]
    solve = [r['solve_time_s']['median'] for r in rows]
    fig, ax_cost = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax_time = ax_cost.twinx()
    ax_cost.plot(k, cost, 'o-', color='tab:blue', label='cost (referee)')
    ax_time.plot(k, solve, 's--', color='tab:red', label='solve time (median)')
    ax_time.set_yscale('log')
    ax_cost.axvline(default_k, color='grey', linestyle=':', linewidth=1)
    ax_cost.set_xlabel('interior control points per sector and joint, k')
    ax_cost.set_ylabel(f'effort [{unit}]', color='tab:blue')
    ax_time.set_ylabel('solve time [s]', color='tab:red')
    ax_cost.set_xticks(k)
    ax_cost.set_title('P1: cost and solve time vs control points (cf. thesis Fig. 3.3)',
                      fontsize=10)
    lines = ax_cost.get_lines()[:1] + ax_time.get_lines()
    ax_cost.legend(lines, [line.get_label() for line in lines], loc='upper center',
                   fontsize=8)
    ax_cost.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


# --- targets ----------------------------------------------------------------------------

def _target(name: str, passed: bool, detail: str) -> dict:
    return {'name': name, 'passed': bool(passed), 'detail': detail}


def _targets(data: dict) -> list[dict]:
    problems = {p['short_id']: p for p in data['problems']}
    out = []

    bad = []
    for p in data['problems']:
        if not p['all_success']:
            bad.append(f'{p["short_id"]} {"/".join(sorted(set(p["statuses"])))}')
        elif not p['worst_limit_ratio'] <= 1.0 + LIMIT_TOLERANCE:
            bad.append(f'{p["short_id"]} ratio {p["worst_limit_ratio"]:.6f}')
        elif not p['worst_boundary_error'] <= BOUNDARY_TOLERANCE:
            bad.append(f'{p["short_id"]} boundary error {p["worst_boundary_error"]:.2e}')
    worst = max((p['worst_limit_ratio'] for p in data['problems']), default=math.nan)
    worst_b = max((p['worst_boundary_error'] for p in data['problems']), default=math.nan)
    out.append(_target(
        f'all {len(problems)} problems solved in every repetition, every limit ratio ≤ '
        f'1 + {LIMIT_TOLERANCE:g}, boundary error ≤ {BOUNDARY_TOLERANCE:g}', not bad,
        '; '.join(bad) if bad else
        f'worst ratio {worst:.6f}, worst boundary error {worst_b:.1e}'))

    c = data['convergence']
    out.append(_target(
        f'P1 within {CONVERGENCE_TOLERANCE:.0%} of the 3× control points / 2× quadrature '
        f'solve', c['success'] and abs(c['rel_diff']) <= CONVERGENCE_TOLERANCE,
        f'default {common.fmt(c["default_cost"])} vs fine {common.fmt(c["fine_cost"])} '
        f'({c["status"]}): {c["rel_diff"]:+.2%}' if math.isfinite(c['rel_diff']) else
        f'fine solve {c["status"]}: {c["message"]}'))

    worse, missing = [], []
    for p in data['problems']:
        ratio = p['ruckig'].get('ratio_to_equal_duration', math.nan)
        if not math.isfinite(ratio):
            missing.append(p['short_id'])
        elif ratio > 1.0:
            worse.append(f'{p["short_id"]} {ratio:.3f}')
    ratios = [p['ruckig'].get('ratio_to_equal_duration', math.nan) for p in data['problems']]
    finite = [r for r in ratios if math.isfinite(r)]
    detail = '; '.join(filter(None, [
        f'worse: {", ".join(worse)}' if worse else '',
        f'no comparison: {", ".join(missing)}' if missing else '',
        f'largest ratio {max(finite):.3f}' if finite and not worse else '']))
    out.append(_target('never worse than Ruckig at equal duration (ours / Ruckig ≤ 1)',
                       not worse and not missing, detail))

    for sid, bound in RUCKIG_TARGETS:
        p = problems.get(sid)
        if p is None:
            out.append(_target(f'{sid} ≤ {bound:.2f}× Ruckig at equal duration', False,
                               'problem missing'))
            continue
        ratio = p['ruckig'].get('ratio_to_equal_duration', math.nan)
        out.append(_target(
            f'{sid} {p["objective"].replace("_", " ")} ≤ {bound:.2f}× Ruckig at equal duration',
            p['all_success'] and ratio <= bound, f'{ratio:.3f}×'))

    checks = data['free_time']
    failed = [f'{c["id"].split("-")[0]}: {c["verdict"]}' for c in checks
              if c['neither_lower'] is not True]
    out.append(_target(
        f'free-time optimum: neither 0.95·T* nor 1.05·T* cheaper (tolerance '
        f'{FREE_TIME_TOLERANCE:.1%}) for {", ".join(c["id"].split("-")[0] for c in checks)}',
        bool(checks) and not failed,
        '; '.join(failed) if failed else ', '.join(
            f'{c["id"].split("-")[0]} ' + '/'.join(f'{s["rel_to_free"]:+.2%}'
                                                   for s in c['sides']) for c in checks)))

    for g in data['gradient']:
        out.append(_target(
            f'{short_id(g["id"])} analytic gradient ≥ {GRADIENT_SPEEDUP:.0f}× faster than '
            f'central differences', g['speedup'] >= GRADIENT_SPEEDUP,
            f'{g["speedup"]:.1f}× ({common.ms(g["analytic_s"]["median"])} ms vs '
            f'{common.ms(g["central_difference_s"]["median"])} ms, n = {g["n_variables"]})'))
    return out


# --- markdown -----------------------------------------------------------------------------

def _limits_cell(limits) -> str:
    if not limits:
        return '—'
    return ' / '.join(f'{limits[k]:.5f}' for k in ('torque', 'velocity', 'acceleration',
                                                    'position'))


def _problem_table(p: dict) -> str:
    r = p['ruckig']
    given = p['given_duration_s']
    t = p['solve_time_s']
    times = p['waypoint_times_s']
    rows = [
        ('objective', p['objective']),
        ('duration condition', f'given {given:g} s' if given is not None else 'free'),
        ('status (termination)', f'{p["status"]} ({p["termination"]})'
         + ('' if p['all_success'] else f'; runs: {", ".join(p["statuses"])}')),
        (f'cost, exact (referee) [{p["unit"]}]', common.fmt(p['cost'], 6)),
        ('duration [s]', common.fmt(p['duration_s'], 5)),
        ('waypoint times [s]', ', '.join(f'{v:.4f}' for v in times) if times else '—'),
        (f'solve time median (min–max) of {t["n"]} [ms]',
         f'{common.ms(t["median"])} ({common.ms(t["min"])}–{common.ms(t["max"])})'),
        ('iterations (objective evaluations)', common.fmt(p['iterations'])),
        ('limit ratios τ / q̇ / q̈ / q', _limits_cell(p['limits'])),
        ('boundary error', common.fmt(p['boundary_error'], 2)),
        (f'Ruckig time-optimal: duration [s] / cost [{p["unit"]}]',
         f'{common.fmt(r.get("time_optimal_duration_s"), 5)} / '
         f'{common.fmt(r.get("time_optimal_cost"), 6)}'),
        ('Ruckig time-optimal: torque ratio', common.fmt(r.get('time_optimal_torque_ratio'))),
        (f'Ruckig at equal duration: cost [{p["unit"]}]',
         common.fmt(r.get('equal_duration_cost'), 6)),
        ('ours / Ruckig at equal duration', common.fmt(r.get('ratio_to_equal_duration'))),
        ('Ruckig note', r.get('message', '—')),
    ]
    return common.table(('figure', 'value'), rows)


def markdown(data: dict) -> str:
    quick = data['quick']
    out = ['## Trajectory generation (thesis ch. 3)', '']
    if quick:
        out += ['> **Quick run** (`--quick`): fewer repetitions and a shorter control-point '
                'study — a smoke test, not figures to quote.', '']
    out += [common.reproduce(NAME) +
            f' Problems: `{common.display_path(data["problems_file"])}`. Figures: '
            f'`docs/{JSON_NAME}`.', '',
            common.machine_line(data['machine']), '',
            f'Default `SolverOptions` (k = {data["defaults"]["interior_control_points"]} '
            f'interior control points, {data["defaults"]["quadrature_points"]} Gauss–Legendre '
            f'points, budget {data["defaults"]["time_budget_s"]:g} s). Costs are the referee\'s '
            f'(exact formulas on {data["referee_samples"]} uniform samples), not the '
            f'optimizer\'s quadrature. Each problem is solved {data["repeats"]}× (a fresh '
            f'problem each time); solve times are the median of those runs, from one run of '
            f'the benchmark on a shared machine.', '',
            '### Overview', '']
    rows = []
    for p in data['problems']:
        r = p['ruckig']
        rows.append((p['id'], p['status'], common.fmt(p['cost'], 5), p['unit'],
                     common.fmt(r.get('equal_duration_cost'), 5),
                     common.fmt(r.get('ratio_to_equal_duration'), 3),
                     common.fmt(p['duration_s'], 4), common.ms(p['solve_time_s']['median']),
                     common.fmt(p['iterations']),
                     f'{p["limits"]["worst"]:.6f}' if p['limits'] else '—',
                     common.fmt(p['boundary_error'], 2)))
    out += [common.table(('problem', 'status', 'cost', 'unit', 'Ruckig @ equal T',
                          'ours / Ruckig', 'T [s]', 'solve median [ms]', 'iterations',
                          'worst limit ratio', 'boundary error'), rows), '']
    for p in data['problems']:
        out += [f'### {p["id"]}', '', _problem_table(p), '']

    out += ['### Free-time optimum check', '',
            'Each free-duration plan re-solved (from the default initial guess) at fixed '
            f'0.95·T* and 1.05·T*; T* is a true optimum if neither is cheaper by more than '
            f'{FREE_TIME_TOLERANCE:.1%}.', '']
    rows = []
    for c in data['free_time']:
        sides = {s['factor']: s for s in c['sides']}
        cells = []
        for factor in FREE_TIME_FACTORS:
            s = sides.get(factor)
            cells += ['—', '—'] if s is None else [
                f'{common.fmt(s["cost"], 6)} ({s["status"]})', f'{s["rel_to_free"]:+.3%}'
                if math.isfinite(s['rel_to_free']) else '—']
        verdict = {True: 'yes', False: 'no', None: 'unverified'}[c['neither_lower']]
        rows.append((c['id'], common.fmt(c['t_star_s'], 5), common.fmt(c['free_cost'], 6),
                     *cells, f'{verdict} — {c["verdict"]}'))
    out += [common.table(('problem', 'T* [s]', 'free-time cost', 'cost @ 0.95·T*', 'vs free',
                          'cost @ 1.05·T*', 'vs free', 'neither lower'), rows), '']

    c = data['convergence']
    default = data['problems_by_id'][c['id']]
    out += ['### Convergence', '',
            common.table(('problem', 'k / quadrature points', 'status', 'cost', 'solve [ms]',
                          'iterations', 'joint-time at a q̇ or q̈ limit'),
                         [(c['id'], f'{c["default_options"]["interior_control_points"]} / '
                                    f'{c["default_options"]["quadrature_points"]} (default)',
                           default['status'], common.fmt(c['default_cost'], 6),
                           common.ms(default['solve_time_s']['median']),
                           common.fmt(default['iterations']),
                           f'{default["at_limits"]:.0%}'),
                          (c['id'], f'{c["fine_options"]["interior_control_points"]} / '
                                    f'{c["fine_options"]["quadrature_points"]} (budget '
                                    f'{c["fine_options"]["time_budget_s"]:g} s)',
                           c['status'], common.fmt(c['fine_cost'], 6),
                           common.ms(c['solve_time_s']), common.fmt(c['iterations']),
                           f'{c["at_limits"]:.0%}')]),
            '', f'Relative difference default vs fine: '
                f'{c["rel_diff"]:+.3%}.' if math.isfinite(c['rel_diff']) else
            'Relative difference: not available (a solve failed).', '',
            f'The last column is the share of samples × joints (referee grid) with |q̇| or '
            f'|q̈| at ≥ {AT_LIMIT_SHARE:.0%} of its limit. Where it grows with k, the optimum '
            'rides its limits and switches between them (bang-bang); a cubic B-spline (q̈ '
            'continuous, piecewise linear) spends a knot span on every switch, so the cost '
            'falls with every refinement (the control-point study below) instead of '
            'settling.', '']

    out += ['### Gradient speed', '',
            'One analytic gradient (`TrajectoryOptimizer.evaluate`, which also returns every '
            'constraint row) against one central-difference gradient of the optimizer\'s own '
            'quadrature cost (2·n cost-only evaluations, step '
            f'{FD_STEP:g}·max(1, |xᵢ|)), at fresh perturbed copies of the initial guess, '
            'timed in alternation (a few analytic gradients before each central-difference '
            'one); medians.', '']
    rows = [(g['id'], g['n_variables'],
             f'{common.ms(g["analytic_s"]["median"])} (n = {g["analytic_s"]["n"]})',
             f'{common.ms(g["central_difference_s"]["median"])} '
             f'(n = {g["central_difference_s"]["n"]})',
             f'{g["speedup"]:.1f}×', common.fmt(g['gradient_agreement_rel'], 2))
            for g in data['gradient']]
    out += [common.table(('problem', 'variables n', 'analytic [ms]',
                          'central differences [ms]', 'speed-up',
                          '‖g_fd − g‖∞ / ‖g‖∞'), rows), '']

    out += ['### Control points (thesis Fig. 3.3)', '',
            f'P1 solved with k interior control points per sector and joint (budget '
            f'{STUDY_BUDGET_S:g} s each; solve time median of {data["study_repeats"]}); '
            f'default k = {data["defaults"]["interior_control_points"]}.', '',
            f'![P1 cost and solve time against the number of control points]({PLOT_NAME})', '']
    unit = data['problems_by_id'].get(data['study_problem'], {}).get('unit', '')
    rows = [(s['interior_control_points'], s['status'], common.fmt(s['cost'], 6),
             common.ms(s['solve_time_s']['median']), common.fmt(s['iterations']),
             _limits_cell(s['limits'])) for s in data['control_points']]
    out += [common.table(('k', 'status', f'cost [{unit}]', 'solve median [ms]', 'iterations',
                          'limit ratios τ / q̇ / q̈ / q'), rows), '']

    out += ['### Where the solve time goes (SLSQP)', '',
            'One SLSQP plan of each problem under cProfile (which slows the Python parts a '
            'little; the SQP\'s split is in the next section): the time inside NLopt\'s '
            'SLSQP itself (its QP subproblem and quasi-Newton update, the callbacks '
            'excluded), inside our evaluations (objective, gradient, rows, Jacobian), and '
            'the rest of `plan` (set-up, working sets, the independent check, sampling).',
            '']
    rows = [(t['id'], t['status'], t['n_variables'], t['iterations'], common.ms(t['total_s']),
             f'{common.ms(t["slsqp_s"])} ({t["slsqp_s"] / t["total_s"]:.0%})',
             f'{common.ms(t["evaluate_s"])} ({t["evaluate_s"] / t["total_s"]:.0%})',
             f'{common.ms(t["other_s"])} ({t["other_s"] / t["total_s"]:.0%})')
            for t in data['time_split']]
    out += [common.table(('problem', 'status', 'variables n', 'evaluations', 'plan [ms]',
                          'inside SLSQP [ms]', 'evaluations [ms]', 'rest [ms]'), rows), '',
            f'SLSQP\'s own time per evaluation on a convex quadratic with m random linear '
            f'rows ({SLSQP_ITERATIONS} evaluations; callbacks subtracted):', '']
    rows = [(r['n'], r['m'], r['evaluations'], common.ms(r['per_evaluation_s']))
            for r in data['slsqp_scaling']]
    out += [common.table(('variables n', 'rows m', 'evaluations', 'SLSQP per evaluation [ms]'),
                         rows), '']

    out += common.targets_markdown(data['targets'])
    return '\n'.join(out)


# --- the section ----------------------------------------------------------------------------

def _find(problems: dict, sid: str):
    return next((spec for pid, spec in problems.items() if short_id(pid) == sid), None)


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run the trajectory benchmark; write ``trajectory_benchmark.json`` and
    ``control_points.png`` into ``out_dir``.

    Returns:
        {'name', 'markdown', 'targets', 'data'}.

    Raises:
        common.BenchmarkError: the reference problems are missing, or a problem the
            checks need (P1, P5) is not among them.
    """
    out_dir = Path(out_dir)
    started = time.monotonic()
    repeats = QUICK_REPEATS if quick else REPEATS
    path = common.problems_path()
    problem_file = load_problem_file(path)
    specs = problem_file.problems
    for sid in ('P1',) + GRADIENT_PROBLEMS:
        if _find(specs, sid) is None:
            raise common.BenchmarkError(f'{path}: no problem {sid}-… (the checks need it)')
    defaults = SolverOptions()
    from energy_planner.trajectory.evaluate import REFEREE_SAMPLES
    data = {'quick': quick, 'problems_file': str(path), 'machine': common.machine(),
            'repeats': repeats,
            'defaults': dataclasses.asdict(defaults), 'referee_samples': REFEREE_SAMPLES,
            'problems': [], 'free_time': [], 'gradient': []}
    common.progress(f'trajectory: {len(specs)} problems from {path}, {repeats} solves each')

    results = {}
    for pid, spec in specs.items():
        record, _, _ = _problem_figures(spec, repeats)
        data['problems'].append(record)
        results[pid] = record
        r = record['ruckig']
        common.progress(
            f'  {pid}: {record["status"]}, cost {common.fmt(record["cost"], 6)} '
            f'{record["unit"]}, T {common.fmt(record["duration_s"], 4)} s, solve median '
            f'{common.ms(record["solve_time_s"]["median"])} ms, ours/Ruckig '
            f'{common.fmt(r.get("ratio_to_equal_duration"), 3)}')
    data['problems_by_id'] = results

    common.progress('trajectory: free-time optimum check (0.95·T*, 1.05·T*)')
    for pid, spec in specs.items():
        if spec.duration.value is None and spec.duration.minimum is None and \
                spec.duration.maximum is None:
            check = _free_time_check(spec, results[pid])
            data['free_time'].append(check)
            common.progress(f'  {pid}: ' + ', '.join(
                f'{s["factor"]}·T* {s["status"]} {common.fmt(s["cost"], 6)}'
                for s in check['sides']) + f' → {check["verdict"]}')

    p1 = _find(specs, 'P1')
    common.progress('trajectory: convergence (P1, 3× control points, 2× quadrature points)')
    data['convergence'] = _convergence(p1, results[p1.problem_id]['cost'])
    c = data['convergence']
    common.progress(f'  fine: {c["status"]}, cost {common.fmt(c["fine_cost"], 6)}, '
                    f'{common.ms(c["solve_time_s"])} ms; default vs fine '
                    f'{c["rel_diff"]:+.3%}')

    common.progress('trajectory: gradient speed (analytic vs central differences)')
    g_repeats, fd_repeats = ((QUICK_GRADIENT_REPEATS, QUICK_FD_REPEATS) if quick else
                             (GRADIENT_REPEATS, FD_REPEATS))
    for sid in GRADIENT_PROBLEMS:
        g = _gradient_speed(_find(specs, sid), g_repeats, fd_repeats)
        data['gradient'].append(g)
        common.progress(f'  {g["id"]}: analytic {common.ms(g["analytic_s"]["median"])} ms, '
                        f'central differences {common.ms(g["central_difference_s"]["median"])}'
                        f' ms → {g["speedup"]:.1f}×')

    points = QUICK_STUDY_CONTROL_POINTS if quick else STUDY_CONTROL_POINTS
    data['study_repeats'] = QUICK_STUDY_REPEATS if quick else STUDY_REPEATS
    data['study_problem'] = p1.problem_id
    common.progress(f'trajectory: control-point study on P1, k in {list(points)}')
    data['control_points'] = _study(p1, points, data['study_repeats'])
    _plot(data['control_points'], UNITS[p1.objective], out_dir / PLOT_NAME,
          defaults.interior_control_points)

    common.progress('trajectory: where the solve time goes')
    data['time_split'] = [_time_split(spec) for spec in specs.values()]
    for t in data['time_split']:
        common.progress(f'  {t["id"]}: {common.ms(t["total_s"])} ms, SLSQP '
                        f'{t["slsqp_s"] / t["total_s"]:.0%}')
    data['slsqp_scaling'] = _slsqp_scaling()

    data['targets'] = _targets(data)
    data['elapsed_s'] = time.monotonic() - started
    data['machine'] = common.ended(data['machine'])
    for t in data['targets']:
        common.progress(f'{"PASS" if t["passed"] else "FAIL"} {t["name"]}: {t["detail"]}')
    text = markdown(data)
    json_data = {k: v for k, v in data.items() if k != 'problems_by_id'}
    common.write_json(out_dir / JSON_NAME, json_data)
    common.progress(f'trajectory: wrote {out_dir / JSON_NAME} and {out_dir / PLOT_NAME} '
                    f'({data["elapsed_s"]:.0f} s)')
    return {'name': NAME, 'markdown': text, 'targets': data['targets'], 'data': json_data}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='fewer repetitions and a shorter control-point study')
    parser.add_argument('--out', type=Path, default=common.REPO / 'docs',
                        help='directory for the JSON and the PNG (default: docs/)')
    args = parser.parse_args(argv)
    try:
        result = run(args.out, quick=args.quick)
    except common.BenchmarkError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    print(result['markdown'])
    return 0


if __name__ == '__main__':
    sys.exit(main())
