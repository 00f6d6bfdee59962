"""Benchmark of the cost model C*(T) of a robot-task pair (thesis 4.3.3) on P1, P3, P5 and
P6 of the shared benchmark (``problems.yaml``; each problem's own duration is ignored —
the task is its robot, waypoints and objective).

For every problem, with default ``SolverOptions``:

* the build (``scheduling.build.build_cost_model`` with ``LocalSolver``): build time,
  the time-optimal T_min, T₁ … T₄ and the samples between them, each with its cost and
  slope by the envelope theorem, the coefficients of eq. 4.3.10 and the error of the form
  alone at the samples (the model adds the interpolated residuals);
* a direct sweep of C*(T) at evenly spaced times over [T₁, T₄], each solved by
  continuation (``plan(problem, initial=[warm start from the previous sweep point,
  default initial guess])``; the first point starts from the build's time-optimal
  motion), against which the model is judged: the largest |C(T) − C*(T)| / C*(T);
  with the swept curve's shape (sign changes of its first and second differences), the
  envelope slope at each point against the curve's finite differences, a downward sweep
  from the build's T₄ solution, the build's solutions time-scaled to each T, and the best
  fit of the model's form to the swept values alone — to tell a bad form or bad samples
  from a sweep caught in local minima;
* thesis Fig. 4.4 as ``cost_model_fit.png``.

Then the assumptions and the machinery around the model:

* the thesis's T' = γT for the split between sectors (P5, P6): the first sector's share
  of the duration at every sweep point;
* the parameter study of thesis Fig. 4.3 (P3): ‖Δθ*/ΔT‖ between neighbouring sweep
  points (``cost_model_parameters.png``, with γ against T);
* the cache query time (``scheduling.cache.CostModelCache.get``);
* build throughput over ROS with 1 and 2 trajectory_service workers behind one
  cost_model node (subprocesses in a private ROS domain; skipped by ``--quick``);
* every cost model of the demo's cell (``make demo``), each built alone with
  ``LocalSolver`` on a solver process per CPU (as ``energy-planner cost-model`` builds):
  its wall and CPU time against CELL_BUILD_TARGET_S (skipped by ``--quick``).

``run(out_dir)`` writes ``cost_model_benchmark.json`` and the two PNGs into ``out_dir``
and returns the markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench import common
from energy_planner.cell_file import load_cell
from energy_planner.problem_file import ProblemSpec, load_problem_file
from energy_planner.scheduling.build import (INTERMEDIATE_GAP, INTERMEDIATE_STAGE, T1_MARGIN,
                                             LocalSolver, Solve, build_cost_model)
from energy_planner.scheduling.cache import CostModelCache
from energy_planner.scheduling.cost_model import CostModel
from energy_planner.scheduling.task import cache_key
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import LIMIT_TOLERANCE, check, plan
from energy_planner.trajectory.problem import Duration, SolverOptions, TrajectoryProblem
from energy_planner.trajectory.sensitivity import duration_slope
from energy_planner.trajectory.solver_process import SolverPool

NAME = 'cost_model'
JSON_NAME = 'cost_model_benchmark.json'
FIT_PLOT_NAME = 'cost_model_fit.png'
PARAMETER_PLOT_NAME = 'cost_model_parameters.png'

PROBLEMS = ('P1', 'P3', 'P5', 'P6')
GAMMA_PROBLEMS = ('P5', 'P6')
PARAMETER_PROBLEM = 'P3'
SWEEP_POINTS = 16                    # evenly over [T1, T4], both ends included
QUICK_SWEEP_POINTS = 6
SWEEP_TOLERANCE = 0.03               # target: max |C(T) − C*(T)| / C*(T) over the sweep
# Second differences below this (relative to the median cost, per s²) count as zero when
# the sign changes of the swept curve are counted: below the solver's convergence.
SHAPE_TOLERANCE = 1e-6

CACHE_CALLS = 250                    # timed get() calls
CACHE_TARGET_S = 1e-3

THROUGHPUT_GOALS = 4
THROUGHPUT_WORKERS = (1, 2)
# The reference problems without collision clearance (their robot has no collision
# model; the workers' UR10 has one), as the rest of this benchmark solves them.
THROUGHPUT_OPTIONS = SolverOptions(interior_control_points=3, quadrature_points=16,
                                   check_collisions=False)
THROUGHPUT_TIMEOUT_S = 900.0         # all goals of one configuration
STALL_TIMEOUT_S = 60.0               # no feedback and no result for this long: stalled
SERVER_TIMEOUT_S = 60.0              # the nodes' action servers to appear
# 'executable': the installed cost_model; 'workaround': the same node spun with
# WORKAROUND_THREADS threads (run only when the executable fails).
THROUGHPUT_VARIANTS = ('executable', 'workaround')
WORKAROUND_THREADS = THROUGHPUT_GOALS + 2
STOP_TIMEOUT_S = 10.0                # after SIGINT, before SIGKILL
LOG_TAIL_CHARS = 2000

# One cost-model build of the demo's cell, alone on the machine, at most this long.
CELL_BUILD_TARGET_S = 30.0

UNITS = {Objective.EFFORT: 'N²·m²·s', Objective.ENERGY_LOSS: 'J',
         Objective.ENERGY_LOSS_SHARED_BUS: 'J'}


def short_id(problem_id: str) -> str:
    """'P1-effort-fixed' → 'P1'."""
    return problem_id.split('-', 1)[0]


def _find(problems: dict, sid: str) -> ProblemSpec | None:
    return next((spec for pid, spec in problems.items() if short_id(pid) == sid), None)


def _target(name: str, passed: bool, detail: str) -> dict:
    return {'name': name, 'passed': bool(passed), 'detail': detail}


# --- the build ------------------------------------------------------------------------

class _RecordingSolver(LocalSolver):
    """``LocalSolver`` that keeps every solve of the build, with its wall time."""

    def __init__(self, pool=None):
        super().__init__(pool=pool)
        self.solves: list[dict] = []
        self.solutions: list[tuple[str, Solve]] = []
        self.fastest: Solve | None = None

    def _record(self, what: str, call):
        started = time.perf_counter()
        try:
            solve = call()
        except Exception as error:
            self.solves.append({'what': what, 'ok': False, 'wall_s': time.perf_counter() -
                                started, 'error': f'{type(error).__name__}: {error}'})
            raise
        self.solves.append({'what': what, 'ok': True, 'wall_s': time.perf_counter() - started,
                            'duration_s': solve.duration_s, 'cost': solve.cost,
                            'slope': solve.slope,
                            'sector_durations_s': list(solve.sector_durations_s)})
        self.solutions.append((what, solve))
        return solve

    def minimum_time(self, problem):
        self.fastest = self._record('minimum time',
                                    lambda: super(_RecordingSolver, self).minimum_time(problem))
        return self.fastest

    def free_time(self, problem, warm=None):
        return self._record('free time', lambda: super(_RecordingSolver, self).free_time(
            problem, warm))

    def at_duration(self, problem, duration_s, warm):
        return self._record(f'T = {duration_s:.4g} s', lambda: super(
            _RecordingSolver, self).at_duration(problem, duration_s, warm))


def _build(spec: ProblemSpec) -> tuple[dict, TrajectoryProblem, CostModel | None,
                                      _RecordingSolver]:
    """The build of one task with ``LocalSolver`` and default options."""
    problem = spec.problem(SolverOptions())
    solver = _RecordingSolver()
    stages = []

    def progress(p):
        stages.append({'stage': p.stage, 'time_s': p.execution_time_s, 'cost': p.cost,
                       'at_s': time.perf_counter() - started})
        name = 'between' if p.stage == INTERMEDIATE_STAGE else f'T{p.stage} ='
        common.progress(f'    {name} {p.execution_time_s:.4f} s: C* = {common.fmt(p.cost, 6)}')

    record = {'id': spec.problem_id, 'short_id': short_id(spec.problem_id),
              'objective': problem.objective.value, 'unit': UNITS[problem.objective],
              'sectors': problem.n_sectors, 'options': dataclasses.asdict(problem.options),
              'key': cache_key(problem)}
    started = time.perf_counter()
    try:
        model = build_cost_model(problem, solver, progress=progress)
    except Exception as error:       # recorded; the sweep of this problem is skipped
        record.update(ok=False, error=f'{type(error).__name__}: {error}',
                      build_time_s=time.perf_counter() - started, solves=solver.solves,
                      stages=stages)
        return record, problem, None, solver
    record['build_time_s'] = time.perf_counter() - started
    samples = [{'time_s': s.time_s, 'cost': s.cost, 'slope': s.slope,
                'model_cost': model(s.time_s), 'model_slope': model.slope(s.time_s)}
               for s in model.samples]
    fastest = solver.fastest
    record.update(
        ok=True, form=model.form.value, t_min_s=fastest.duration_s if fastest else math.nan,
        t1_margin=T1_MARGIN, t_s=[s.time_s for s in model.samples], samples=samples,
        coefficients=[float(c) for c in model.coefficients],
        fit_error_samples=model.max_relative_error,
        model_t_min_s=model.t_min_s, model_t_opt_s=model.t_opt_s, model_t_max_s=model.t_max_s,
        solves=solver.solves, stages=stages, model=model.to_dict())
    return record, problem, model, solver


# --- the sweep ------------------------------------------------------------------------

def _scaled_bound(fixed: TrajectoryProblem, solutions) -> tuple[float, str]:
    """The cheapest of the build's solutions uniformly time-scaled to ``fixed``'s
    duration that holds every limit: a feasible point, so an upper bound on C*(T), and
    exactly the constant-θ* curve the model's form assumes."""
    best, best_from = math.nan, ''
    for what, solve in solutions:
        reduced, durations = solve.warm_start
        x = fixed.layout.warm_start(reduced, np.asarray(durations))
        _, cost, limits, _ = check(fixed, fixed.layout, x)
        if limits.within(LIMIT_TOLERANCE) and not cost >= best:
            best, best_from = float(cost), what
    return best, best_from


def _sweep(problem: TrajectoryProblem, model: CostModel, solver: _RecordingSolver,
           n_points: int) -> list[dict]:
    """C*(T) at ``n_points`` times evenly over [T₁, T₄], by continuation upwards from
    the build's time-optimal motion."""
    times = np.linspace(model.t_min_s, model.t_max_s, n_points)
    fastest = solver.fastest
    previous = None if fastest is None else fastest.warm_start     # (reduced, durations)
    points = []
    for t in times:
        fixed = problem.with_duration(Duration.given(float(t)))
        result = plan(fixed, initial=_starts(fixed, previous))
        bound, bound_from = _scaled_bound(fixed, solver.solutions)
        point = {'time_s': float(t), 'status': result.status.value, 'success': result.success,
                 'cost': float(result.cost) if result.success else math.nan,
                 'solve_time_s': result.solve_time_s, 'termination': result.termination,
                 'model_cost': model(float(t)), 'scaled_bound': bound,
                 'scaled_bound_from': bound_from}
        if result.success:
            trajectory = result.trajectory
            sensitivity = duration_slope(fixed, result.decision)
            point.update(
                rel_error=abs(point['model_cost'] - point['cost']) / abs(point['cost']),
                signed_rel_error=(point['model_cost'] - point['cost']) / abs(point['cost']),
                sector_durations_s=[float(d) for d in trajectory.durations],
                gamma=float(trajectory.durations[0] / trajectory.duration),
                decision=[float(v) for v in result.decision],
                slope=sensitivity.slope, slope_residual=sensitivity.residual,
                model_slope=model.slope(float(t)))
            previous = (trajectory.reduced, trajectory.durations)
        else:
            point.update(rel_error=math.nan, message=result.message)
        points.append(point)
        common.progress(f'    T = {t:.4f} s: {point["status"]}, C* = '
                        f'{common.fmt(point["cost"], 6)}, model '
                        f'{common.fmt(point["model_cost"], 6)}'
                        f' ({_pct(point.get("signed_rel_error"), signed=True)}), '
                        f'{result.solve_time_s:.2f} s')
    return points


def _starts(fixed: TrajectoryProblem, previous) -> list:
    """[warm start from ``previous`` (reduced, durations) if any, None: the default guess
    (cold)]."""
    initial = [None]
    if previous is not None:
        reduced, durations = previous
        initial.insert(0, fixed.layout.warm_start(reduced, np.asarray(durations)))
    return initial


def _backward_sweep(problem: TrajectoryProblem, solver: _RecordingSolver,
                    times: list[float]) -> list[dict]:
    """A diagnostic: the same times solved by continuation downwards, from the build's T4
    solution. Where it is cheaper than the upward sweep, one of them followed a branch of
    local minima the other left, and C*(T) is at most the lower of the two."""
    previous = solver.solutions[-1][1].warm_start          # the T4 solve, the build's last
    points = []
    for t in sorted(times, reverse=True):
        fixed = problem.with_duration(Duration.given(float(t)))
        result = plan(fixed, initial=_starts(fixed, previous))
        points.append({'time_s': float(t), 'success': result.success,
                       'cost': float(result.cost) if result.success else math.nan,
                       'solve_time_s': result.solve_time_s})
        if result.success:
            previous = (result.trajectory.reduced, result.trajectory.durations)
    common.progress('    backward: ' + ', '.join(common.fmt(p['cost'], 5) for p in points[::-1]))
    return points[::-1]


def _best_known(points: list[dict], backward: list[dict]) -> None:
    """Each point's swept C*(T), the lesser of the upward and the downward sweep (each a
    feasible point at T, so an upper bound on C*(T): where the two differ, one of them is
    caught in a local minimum), and its best known C*(T), the least of the two sweeps and
    the time-scaled build solutions; and the model's errors against both."""
    for p, b in zip(points, backward):
        p['backward_cost'] = b['cost']
        swept = [c for c in (p['cost'], b['cost']) if math.isfinite(c)]
        p['swept'] = min(swept) if swept else math.nan
        p['rel_error_swept'] = abs(p['model_cost'] - p['swept']) / abs(p['swept']) \
            if swept else math.nan
        known = [c for c in (p['cost'], b['cost'], p['scaled_bound']) if math.isfinite(c)]
        p['best_known'] = min(known) if known else math.nan
        p['rel_error_best_known'] = abs(p['model_cost'] - p['best_known']) / \
            abs(p['best_known']) if known else math.nan


def _pct(value, signed=False, digits=2) -> str:
    if value is None or not math.isfinite(value):
        return '—'
    return f'{value:+.{digits}%}' if signed else f'{value:.{digits}%}'


def _sign_changes(values: np.ndarray, tolerance: float) -> int:
    signs = [np.sign(v) for v in values if abs(v) > tolerance]
    return int(sum(a != b for a, b in zip(signs, signs[1:])))


def _shape(points: list[dict]) -> dict:
    """Monotonicity and convexity of the swept curve (solved points only), and the
    envelope slopes against its finite differences."""
    solved = [p for p in points if p['success']]
    t = np.array([p['time_s'] for p in solved])
    c = np.array([p['cost'] for p in solved])
    out = {'solved': len(solved), 'points': len(points)}
    if len(solved) < 3:
        return out
    d1 = np.diff(c) / np.diff(t)
    d2 = np.diff(d1) / (0.5 * (t[2:] - t[:-2]))
    tolerance = SHAPE_TOLERANCE * float(np.median(np.abs(c)))
    i_min = int(np.argmin(c))
    # Central differences at the interior points against the envelope slope (one-sided
    # ones at the ends would misjudge the steep rise towards T_min).
    fd = np.gradient(c, t)
    slope = np.array([p['slope'] for p in solved])
    scale = max(float(np.max(np.abs(fd[1:-1]))), 1e-300)
    out.update(
        first_difference_sign_changes=_sign_changes(d1, 0.0),
        second_difference_sign_changes=_sign_changes(d2, tolerance),
        negative_second_differences=int(np.sum(d2 < -tolerance)),
        second_differences=d2.tolist(),
        argmin_time_s=float(t[i_min]), min_cost=float(c[i_min]),
        decreasing_then_increasing=bool(np.all(d1[:i_min] <= 0) and np.all(d1[i_min:] >= 0)),
        finite_difference_slopes=fd.tolist(),
        slope_vs_finite_difference_max=float(np.max(np.abs(slope - fd)[1:-1]) / scale))
    return out


def _form_fit(model: CostModel, points: list[dict]) -> dict:
    """Least squares of the model's form on the swept values alone: how well the form
    can match C*(T) on [T₁, T₄] at best."""
    solved = [p for p in points if p['success']]
    if len(solved) < len(model.coefficients):
        return {'available': False}
    t = np.array([p['time_s'] for p in solved])
    c = np.array([p['swept'] for p in solved])
    basis = model.form.basis(t)
    # Relative least squares: the target is |C − C*| / C*, not absolute differences.
    weights = 1.0 / np.abs(c)
    coefficients = np.linalg.lstsq(basis * weights[:, None], c * weights, rcond=None)[0]
    error = np.abs(basis @ coefficients - c) / np.abs(c)
    return {'available': True, 'coefficients': coefficients.tolist(),
            'max_rel_error': float(error.max())}


def _sweep_summary(build: dict, points: list[dict]) -> dict:
    solved = [p for p in points if p['success']]
    errors = [p['rel_error_swept'] for p in solved]
    worst = max(solved, key=lambda p: p['rel_error_swept'], default=None)
    samples = build['samples']
    out = {'points': len(points), 'solved': len(solved),
           'failed_times_s': [p['time_s'] for p in points if not p['success']],
           'max_rel_error': max(errors, default=math.nan),
           'max_rel_error_time_s': worst['time_s'] if worst else math.nan,
           'mean_rel_error': statistics.fmean(errors) if errors else math.nan,
           'max_rel_error_upward': max((p['rel_error'] for p in solved), default=math.nan),
           'solve_time_s': common.summary(p['solve_time_s'] for p in points),
           'sweep_time_s': sum(p['solve_time_s'] for p in points)}
    # The sweep's ends are the build's T1 and T4: the same problems solved again.
    for name, point, sample in (('t1', points[0], samples[0]), ('t4', points[-1], samples[-1])):
        out[f'{name}_sweep_vs_build'] = common.relative_difference(point['cost'],
                                                                   sample['cost'])
    # Something cheaper than the free-time optimum C*(T2) means T2 is not the global one.
    out['sweep_min_vs_t2'] = common.relative_difference(
        min((p['swept'] for p in solved), default=math.nan), samples[1]['cost'])
    # Points where a time-scaled build solution beats the sweep: the sweep missed a
    # cheaper basin there, so part of the error is the sweep's, not the model's.
    above = [p for p in solved if math.isfinite(p['scaled_bound']) and
             p['cost'] > p['scaled_bound'] * (1.0 + 1e-3)]
    out['sweep_above_scaled_bound'] = len(above)
    out['sweep_above_scaled_bound_max'] = max(
        (p['cost'] / p['scaled_bound'] - 1.0 for p in above), default=0.0)
    lower = [p['cost'] / p['backward_cost'] - 1.0 for p in solved
             if math.isfinite(p.get('backward_cost', math.nan)) and
             p['backward_cost'] < p['cost'] * (1.0 - 1e-3)]
    out['backward_lower_points'] = len(lower)
    out['backward_lower_max'] = max(lower, default=0.0)
    known = [p['rel_error_best_known'] for p in points
             if math.isfinite(p.get('rel_error_best_known', math.nan))]
    out['max_rel_error_best_known'] = max(known, default=math.nan)
    out['passed'] = bool(solved) and len(solved) == len(points) and \
        out['max_rel_error'] <= SWEEP_TOLERANCE
    return out


def _gamma(points: list[dict]) -> dict:
    gammas = [p['gamma'] for p in points if p['success']]
    if not gammas:
        return {'n': 0}
    return {'n': len(gammas), 'mean': statistics.fmean(gammas), 'min': min(gammas),
            'max': max(gammas), 'spread': max(gammas) - min(gammas),
            'std': statistics.pstdev(gammas),
            'times_s': [p['time_s'] for p in points if p['success']], 'values': gammas}


def _parameter_change(points: list[dict]) -> list[dict]:
    """‖Δθ*/ΔT‖₂ between neighbouring solved sweep points (thesis Fig. 4.3). With a given
    duration the layout is the same at every T, so the decision vectors compare
    directly (control points of the normalized-time spline, plus the free waypoint
    conditions and sector durations where there are any)."""
    rows = []
    for a, b in zip(points, points[1:]):
        if not (a['success'] and b['success']) or len(a['decision']) != len(b['decision']):
            continue
        xa, xb = np.array(a['decision']), np.array(b['decision'])
        dt = b['time_s'] - a['time_s']
        change = float(np.linalg.norm(xb - xa))
        rows.append({'t_from_s': a['time_s'], 't_to_s': b['time_s'],
                     't_mid_s': 0.5 * (a['time_s'] + b['time_s']), 'delta_t_s': dt,
                     'delta_theta': change, 'rate': change / dt,
                     'relative_change': change / max(float(np.linalg.norm(xa)), 1e-300)})
    return rows


# --- the cache --------------------------------------------------------------------------

def _cache_query(entries: list[tuple[str, CostModel, dict]], calls: int) -> dict:
    """Put the models into a fresh cache, reopen it, and time ``get``."""
    with tempfile.TemporaryDirectory(prefix='cost_model_bench_') as tmp:
        path = Path(tmp) / 'cost_models.sqlite'
        started = time.perf_counter()
        with CostModelCache(path) as cache:
            for key, model, metadata in entries:
                cache.put(key, model, metadata)
        put_s = (time.perf_counter() - started) / max(len(entries), 1)
        started = time.perf_counter()
        cache = CostModelCache(path)
        open_s = time.perf_counter() - started
        try:
            keys = [key for key, _, _ in entries]
            started = time.perf_counter()
            first = cache.get(keys[0])
            first_s = time.perf_counter() - started
            times, identical = [], first is not None
            for i in range(calls):
                key = keys[i % len(keys)]
                started = time.perf_counter()
                model = cache.get(key)
                times.append(time.perf_counter() - started)
                identical = identical and model is not None
            for key, model, _ in entries:
                back = cache.get(key)
                identical = identical and back is not None and \
                    np.array_equal(back.coefficients, model.coefficients) and \
                    back.samples == model.samples
            missing_started = time.perf_counter()
            missing = cache.get('no/such/key')
            missing_s = time.perf_counter() - missing_started
        finally:
            cache.close()
    return {'models': len(entries), 'calls': calls, 'get_s': common.summary(times),
            'first_get_s': first_s, 'open_s': open_s, 'put_s_mean': put_s,
            'missing_get_s': missing_s, 'missing_is_none': missing is None,
            'round_trip_identical': bool(identical),
            'passed': common.summary(times)['median'] <= CACHE_TARGET_S}


# --- throughput over ROS ------------------------------------------------------------------

def _throughput_tasks(specs: dict) -> list[tuple[str, TrajectoryProblem]]:
    """Four different tasks: P1 and P3 (A → B, effort and energy loss), and both again
    with P5's 8 kg payload."""
    p1, p3, p5 = (_find(specs, sid) for sid in ('P1', 'P3', 'P5'))
    loaded = p5.robot
    tasks = []
    for spec, tag in ((p1, 'P1-effort'), (p3, 'P3-loss')):
        problem = spec.problem(THROUGHPUT_OPTIONS, Duration.free())
        tasks.append((tag, problem))
        tasks.append((f'{tag}-payload', dataclasses.replace(problem, robot=loaded)))
    return tasks


def _parent_death_signal():
    """A function for the child to run before exec: SIGTERM when the benchmark dies, so
    that no node outlives it; None where prctl is not available. libc is loaded here, in
    the parent, so that the child (forked from a process with threads) only calls it."""
    try:
        import ctypes
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):    # not Linux: the finally blocks still stop them
        return None
    return lambda: prctl(1, signal.SIGTERM)     # PR_SET_PDEATHSIG


class _Processes:
    """The node subprocesses of one throughput run; stopped (SIGINT, then SIGKILL) on
    exit from the ``with`` block, whatever happened inside."""

    def __init__(self, env: dict, log_dir: Path):
        self.env = env
        self.log_dir = log_dir
        self.started: list[tuple[str, subprocess.Popen, Path]] = []
        self.stopped: list[dict] = []
        self._preexec = _parent_death_signal()

    def start(self, label: str, command: list[str]) -> subprocess.Popen:
        log = self.log_dir / f'{label}.log'
        with log.open('wb') as out:
            process = subprocess.Popen(command, env=self.env, stdin=subprocess.DEVNULL,
                                       stdout=out, stderr=subprocess.STDOUT,
                                       start_new_session=True,
                                       preexec_fn=self._preexec)
        self.started.append((label, process, log))
        return process

    def dead(self) -> list[str]:
        return [f'{label} exited with {p.returncode}' for label, p, _ in self.started
                if p.poll() is not None]

    def full_log(self, label: str) -> str:
        for name, _, log in self.started:
            if name == label and log.exists():
                return log.read_text(errors='replace')
        return ''

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        for _, process, _ in self.started:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for label, process, _ in self.started:
            how = 'had exited'
            if process.returncode is None:
                try:
                    process.wait(max(deadline - time.monotonic(), 0.1))
                    how = 'SIGINT'
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(STOP_TIMEOUT_S)
                    how = 'SIGKILL after SIGINT timed out'
            self.stopped.append({'process': label, 'pid': process.pid, 'stopped_by': how,
                                 'returncode': process.returncode})
        return False


# The cost_model node's own main() spins a MultiThreadedExecutor with one thread per CPU,
# and each BuildCostModel goal blocks a thread while it waits for its solves. The
# workaround variant runs the same CostModelNode with more threads than goals, in a
# subprocess of its own, to measure what the architecture gives when that is fixed.
_WORKAROUND_DRIVER = """
import sys
import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from energy_planner.nodes.cost_model import CostModelNode
rclpy.init(args=sys.argv)
node = CostModelNode()
executor = MultiThreadedExecutor(num_threads=int(sys.argv[1]))
executor.add_node(node)
try:
    executor.spin()
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""


def _cost_model_command(variant: str, parameters: list[str]) -> list[str]:
    if variant == 'executable':
        return ['cost_model', '--ros-args', *parameters]
    return [sys.executable, '-c', _WORKAROUND_DRIVER, str(WORKAROUND_THREADS), '--ros-args',
            *parameters]


def _throughput_run(tasks, workers: int, variant: str, domain_id: int, env: dict,
                    tmp: Path) -> dict:
    """Build the models of ``tasks`` at once through one cost_model node and ``workers``
    trajectory_service workers; wall time from sending the goals to the last result.
    A run with no feedback and no result for ``STALL_TIMEOUT_S`` is stopped as stalled."""
    import rclpy
    from energy_planner_msgs.action import BuildCostModel
    from energy_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
    from rclpy.action import ActionClient
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from energy_planner.nodes import conversions

    names = [f'/worker{i + 1}/plan_trajectory' for i in range(workers)]
    run_dir = Path(tempfile.mkdtemp(prefix=f'{variant}_{workers}_workers_{len(tasks)}_goals_',
                                    dir=tmp))
    cache_path = run_dir / 'cost_models.sqlite'
    log_dir = run_dir
    record = {'workers': workers, 'variant': variant, 'worker_actions': names,
              'goals': len(tasks), 'ok': False}
    parameters = ['-p', 'workers:=[' + ', '.join(f"'{n}'" for n in names) + ']',
                  '-p', f'cache_path:={cache_path}']
    with _Processes(env, log_dir) as processes:
        try:
            for i in range(workers):
                processes.start(f'trajectory_service_{i + 1}',
                                ['trajectory_service', '--ros-args', '-r',
                                 f'__ns:=/worker{i + 1}'])
            command = _cost_model_command(variant, parameters)
            record['cost_model_command'] = ' '.join(
                c if c != _WORKAROUND_DRIVER else '<driver>' for c in command)
            processes.start('cost_model', command)
            context = Context()
            rclpy.init(context=context, domain_id=domain_id)
            node = None
            try:
                node = rclpy.create_node('cost_model_benchmark_client', context=context)
                executor = SingleThreadedExecutor(context=context)
                executor.add_node(node)
                build = ActionClient(node, BuildCostModel, '/build_cost_model')
                servers = [(n, ActionClient(node, PlanTrajectoryAction, n)) for n in names]
                servers.append(('/build_cost_model', build))
                started = time.monotonic()
                for name, client in servers:
                    while not client.wait_for_server(timeout_sec=1.0):
                        dead = processes.dead()
                        if dead or time.monotonic() - started > SERVER_TIMEOUT_S:
                            raise RuntimeError(f'action server {name} did not appear within '
                                               f'{time.monotonic() - started:.0f} s'
                                               + (f' ({"; ".join(dead)})' if dead else ''))
                record['servers_ready_s'] = time.monotonic() - started

                last_event = [time.monotonic()]
                stages, feedback_count = {}, [0]

                def feedback(task_id):
                    def callback(message):
                        last_event[0] = time.monotonic()
                        feedback_count[0] += 1
                        stage = message.feedback.stage
                        stages[task_id] = stage
                        name = 'between' if stage == INTERMEDIATE_STAGE else f'T{stage} ='
                        common.progress(f'    {task_id}: {name} '
                                        f'{message.feedback.execution_time_s:.4f} s '
                                        f'({time.monotonic() - sent:.1f} s)')
                    return callback

                sent = time.monotonic()
                goal_futures = {}
                for task_id, problem in tasks:
                    goal = BuildCostModel.Goal(task_id=f'bench-{task_id}',
                                               problem=conversions.problem_to_msg(problem),
                                               rebuild=True)
                    goal_futures[task_id] = build.send_goal_async(
                        goal, feedback_callback=feedback(task_id))
                deadline = sent + THROUGHPUT_TIMEOUT_S
                done_at = {}

                def spin_until(futures: dict) -> str | None:
                    """None when every future is done, else why it stopped waiting."""
                    while True:
                        now = time.monotonic()
                        for key, future in futures.items():
                            if future.done() and key not in done_at:
                                done_at[key] = now
                                last_event[0] = now
                        if all(f.done() for f in futures.values()):
                            return None
                        if now > deadline:
                            return f'timeout: not done within {THROUGHPUT_TIMEOUT_S:g} s'
                        if now - last_event[0] > STALL_TIMEOUT_S:
                            return (f'stalled: no feedback and no result for '
                                    f'{STALL_TIMEOUT_S:g} s ({now - sent:.0f} s after sending)')
                        if processes.dead():
                            return 'a node died: ' + '; '.join(processes.dead())
                        executor.spin_once(timeout_sec=0.05)

                stopped = spin_until(goal_futures)
                result_futures = {}
                if stopped is None:
                    for task_id, future in goal_futures.items():
                        if not future.result().accepted:
                            raise RuntimeError(f'goal {task_id} not accepted')
                        result_futures[task_id] = future.result().get_result_async()
                    done_at.clear()
                    stopped = spin_until(result_futures)
                wall = time.monotonic() - sent
                goals = []
                for task_id, _ in tasks:
                    future = result_futures.get(task_id)
                    if future is None or not future.done():
                        goals.append({'task_id': task_id, 'success': False,
                                      'message': 'no result', 'last_stage':
                                      stages.get(task_id, 0)})
                        continue
                    result = future.result().result
                    model = result.model
                    goals.append({'task_id': task_id, 'success': bool(result.success),
                                  'message': result.message, 'from_cache': result.from_cache,
                                  'done_after_s': done_at.get(task_id, math.nan) - sent,
                                  't_min_s': model.t_min_s, 't_opt_s': model.t_opt_s,
                                  't_max_s': model.t_max_s,
                                  'max_relative_error': model.max_relative_error})
                built = sum(g['success'] and not g.get('from_cache') for g in goals)
                record.update(ok=stopped is None and built == len(tasks), wall_s=wall,
                              built=built, feedback_messages=feedback_count[0],
                              models_per_minute=60.0 * built / wall if built else 0.0,
                              results=goals)
                if stopped is not None:
                    record['error'] = stopped
            finally:
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown(context=context)
        except Exception as error:
            record.update(ok=False, error=f'{type(error).__name__}: {error}',
                          traceback=traceback.format_exc())
    record['processes'] = processes.stopped
    logs = {label: processes.full_log(label) for label, _, _ in processes.started}
    # What the workers did meanwhile: solves finished there but never reported by the
    # cost_model node point at the node, not the workers.
    record['worker_solves_logged'] = sum(text.count(']: action:') for label, text in
                                         logs.items() if label.startswith('trajectory'))
    if not record['ok']:
        record['log_tails'] = {label: text[-LOG_TAIL_CHARS:] for label, text in logs.items()}
    return record


def _throughput(specs: dict) -> dict:
    """Build throughput over ROS with 1 and 2 workers, first with the ``cost_model``
    executable and, if that fails, with the workaround; failures are recorded, not
    raised."""
    domain_id = random.randint(1, 101)
    out = {'domain_id': domain_id, 'goals': THROUGHPUT_GOALS,
           'options': {'interior_control_points': THROUGHPUT_OPTIONS.interior_control_points,
                       'quadrature_points': THROUGHPUT_OPTIONS.quadrature_points},
           'stall_timeout_s': STALL_TIMEOUT_S, 'workaround_threads': WORKAROUND_THREADS,
           'runs': []}
    saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    try:
        tasks = _throughput_tasks(specs)[:THROUGHPUT_GOALS]
        out['tasks'] = [{'task_id': t, 'objective': p.objective.value,
                         'payload_kg': p.robot.payload.mass if p.robot.payload else 0.0}
                        for t, p in tasks]
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        # This process's client node reads the discovery range from the environment.
        os.environ.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        with tempfile.TemporaryDirectory(prefix='cost_model_bench_ros_') as tmp:
            for variant in THROUGHPUT_VARIANTS:
                if variant != 'executable' and all(
                        r.get('ok') for r in out['runs'] if r['variant'] == 'executable'
                        and r['goals'] == THROUGHPUT_GOALS):
                    break                # the executable works: no workaround needed
                configurations = [(workers, tasks) for workers in THROUGHPUT_WORKERS]
                for workers, batch in configurations:
                    common.progress(f'  {variant}, {workers} worker{"s" if workers > 1 else ""}'
                                    f': {len(batch)} BuildCostModel goal(s) at once (domain '
                                    f'{domain_id})')
                    try:
                        run = _throughput_run(batch, workers, variant, domain_id, env,
                                              Path(tmp))
                    except Exception as error:      # recorded; the other runs still go
                        run = {'workers': workers, 'variant': variant, 'goals': len(batch),
                               'ok': False, 'error': f'{type(error).__name__}: {error}',
                               'traceback': traceback.format_exc(),
                               'worker_solves_logged': '—'}
                    out['runs'].append(run)
                    if variant == 'executable' and len(batch) > 1 and not run.get('ok') \
                            and len(configurations) == len(THROUGHPUT_WORKERS):
                        # Does one goal alone get through? Then the failure is concurrency.
                        configurations.append((1, batch[:1]))
                    if run.get('ok'):
                        common.progress(f'    {run["wall_s"]:.1f} s, '
                                        f'{run["models_per_minute"]:.2f} models/min')
                    else:
                        why = run.get('error') or 'not every goal succeeded'
                        common.progress(f'    failed: {why} (workers logged '
                                        f'{run["worker_solves_logged"]} solves)')
    except Exception as error:
        out['error'] = f'{type(error).__name__}: {error}'
        out['traceback'] = traceback.format_exc()
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    out['speedup'] = {}
    for variant in THROUGHPUT_VARIANTS:
        ok = {r['workers']: r for r in out['runs'] if r['variant'] == variant and r.get('ok')
              and r['goals'] == THROUGHPUT_GOALS}
        out['speedup'][variant] = ok[1]['wall_s'] / ok[2]['wall_s'] \
            if 1 in ok and 2 in ok else math.nan
    return out


# --- plots ----------------------------------------------------------------------------------

def _plot_fit(problems: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10.0, 7.6), dpi=110)
    for ax, p in zip(axes.ravel(), problems):
        ax.set_title(p['build']['id'], fontsize=10)
        if not p['build']['ok']:
            ax.text(0.5, 0.5, 'build failed', ha='center', transform=ax.transAxes)
            continue
        b = p['build']
        model = CostModel.from_dict(b['model'])
        solved = [q for q in p['sweep'] if q['success']]
        ax.plot([q['time_s'] for q in solved], [q['cost'] for q in solved], 'o-',
                color='tab:blue', markersize=4, label='upward sweep (continuation)')
        back = [q for q in p.get('backward_sweep', []) if q['success']]
        if back:
            ax.plot([q['time_s'] for q in back], [q['cost'] for q in back], 'x--',
                    color='tab:cyan', markersize=4, linewidth=0.9,
                    label='downward sweep from T4')
        bound = [(q['time_s'], q['scaled_bound']) for q in p['sweep']
                 if math.isfinite(q['scaled_bound'])]
        if bound:
            ax.plot(*zip(*bound), ':', color='tab:green', linewidth=1.0, alpha=0.7,
                    label='best build solution time-scaled to T')
        t = np.linspace(model.t_min_s, model.t_max_s, 300)
        ax.plot(t, model(t), '-', color='tab:red',
                label='model C(T): eq. 4.3.10 + interpolated residuals')
        ts = [s['time_s'] for s in b['samples']]
        cs = [s['cost'] for s in b['samples']]
        ax.plot(ts, cs, 'ks', markersize=6, label='samples (T1…T4 and between)')
        span = 0.04 * (model.t_max_s - model.t_min_s)
        for s in b['samples']:
            if math.isfinite(s['slope']):
                ax.plot([s['time_s'] - span, s['time_s'] + span],
                        [s['cost'] - span * s['slope'], s['cost'] + span * s['slope']],
                        'k-', linewidth=1.5)
        for x in (model.t_min_s, model.t_max_s):
            ax.axvline(x, color='grey', linestyle='--', linewidth=1)
        if math.isfinite(b['t_min_s']):
            ax.axvline(b['t_min_s'], color='grey', linestyle=':', linewidth=1)
        # The limits follow the sweeps, the model and the samples; the time-scaled line
        # may leave them (it is an upper bound, far above where θ* changes).
        shown = [q['cost'] for q in solved] + [q['cost'] for q in back] + cs + \
            list(model(t))
        low, high = min(shown), max(shown)
        ax.set_ylim(low - 0.08 * (high - low), high + 0.25 * (high - low))
        s = p['summary']
        ax.set_title(f'{b["id"]}: max |C − C*|/C* = {_pct(s["max_rel_error"])} '
                     f'({"PASS" if s["passed"] else "FAIL"})', fontsize=9)
        ax.set_xlabel('execution time T [s]')
        ax.set_ylabel(f'{b["objective"].replace("_", " ")} [{b["unit"]}]')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle('Cost model against the swept optimum (cf. thesis Fig. 4.4); dashed: T1, T4; '
                 'dotted: T_min', fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def _plot_parameters(parameter_rows: dict, gamma: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax_theta, ax_gamma) = plt.subplots(1, 2, figsize=(10.0, 3.8), dpi=110)
    for sid, rows in parameter_rows.items():
        if rows:
            ax_theta.plot([r['t_mid_s'] for r in rows], [r['rate'] for r in rows],
                          'o-' if sid == PARAMETER_PROBLEM else '.--', markersize=4,
                          label=sid, linewidth=1.5 if sid == PARAMETER_PROBLEM else 0.8)
    ax_theta.set_xlabel('execution time T [s] (midpoint of the step)')
    ax_theta.set_ylabel('‖Δθ*/ΔT‖₂ [rad/s]')
    ax_theta.set_yscale('log')
    ax_theta.set_title('Change of the optimal parameters (cf. thesis Fig. 4.3)', fontsize=9)
    ax_theta.grid(True, alpha=0.3)
    ax_theta.legend(fontsize=8)
    for sid, g in gamma.items():
        if g.get('n'):
            ax_gamma.plot(g['times_s'], g['values'], 'o-', markersize=4, label=sid)
    ax_gamma.set_xlabel('execution time T [s]')
    ax_gamma.set_ylabel('γ = T(first sector) / T')
    ax_gamma.set_title("Split between sectors (thesis T' = γT)", fontsize=9)
    ax_gamma.grid(True, alpha=0.3)
    ax_gamma.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


# --- targets and markdown ----------------------------------------------------------------

def _targets(data: dict) -> list[dict]:
    out = []
    for p in data['problems']:
        sid = p['build']['short_id']
        name = f'{sid} cost model within {SWEEP_TOLERANCE:.0%} of the swept C*(T) on [T1, T4]'
        if not p['build']['ok']:
            out.append(_target(name, False, f'build failed: {p["build"]["error"]}'))
            continue
        s = p['summary']
        failed = s['points'] - s['solved']
        out.append(_target(name, s['passed'], (
            f'max {_pct(s["max_rel_error"])} at T = {s["max_rel_error_time_s"]:.4g} s over '
            f'{s["solved"]} points (mean {_pct(s["mean_rel_error"])})'
            + (f'; {failed} sweep point(s) not solved' if failed else ''))))
    c = data['cache']
    out.append(_target(f'cache query (get) median ≤ {CACHE_TARGET_S * 1e3:g} ms', c['passed'],
                       f'{common.ms(c["get_s"]["median"])} ms median of {c["calls"]} calls '
                       f'(min {common.ms(c["get_s"]["min"])}, max '
                       f'{common.ms(c["get_s"]["max"])})'))
    builds = data['cell_builds'].get('builds')
    if builds:
        slowest = max(builds, key=lambda b: b['wall_s'])
        within = sum(b['ok'] and b['wall_s'] <= CELL_BUILD_TARGET_S for b in builds)
        out.append(_target(
            f'every build of the demo cell ≤ {CELL_BUILD_TARGET_S:g} s, alone',
            within == len(builds),
            f'{within} of {len(builds)} within; slowest {slowest["objective"]}, '
            f'{slowest["task"]}: {slowest["wall_s"]:.1f} s'))
        same = sum(b.get('same_in_process', False) for b in builds)
        out.append(_target('every build of the demo cell the same on the solver processes as '
                           'in process', same == len(builds),
                           f'{same} of {len(builds)} the same to the bit'))
    return out


def _diagnosis(p: dict) -> str:
    """What the diagnostics say about a failing problem, in words."""
    b, s, shape, form = p['build'], p['summary'], p['shape'], p['form_fit']
    parts = []
    changes = shape.get('first_difference_sign_changes', 0)
    if changes > 1:
        parts.append(f'the swept C*(T) is not unimodal ({changes} sign changes of ΔC*, '
                     f'{shape.get("negative_second_differences", 0)} negative Δ²): local '
                     f'minima, the jagged curve of thesis Fig. 4.4')
    if s.get('backward_lower_points'):
        parts.append(f'the downward sweep is cheaper at {s["backward_lower_points"]} points '
                     f'(by up to {_pct(s["backward_lower_max"])}): the continuations follow '
                     f'different branches')
    if not all(x < y for x, y in zip(b['t_s'][:4], b['t_s'][1:4])):
        parts.append(f'the free-time solve returned T2 = {b["t_s"][1]:.4f} s, below T1 = '
                     f'{b["t_s"][0]:.4f} s, and the cheapest swept point is '
                     f'{_pct(-s["sweep_min_vs_t2"])} below C*(T2): T2 is a local optimum next '
                     f'to T_min')
    elif math.isfinite(s.get('sweep_min_vs_t2', math.nan)) and s['sweep_min_vs_t2'] < -1e-3:
        parts.append(f'a swept point is {_pct(-s["sweep_min_vs_t2"])} cheaper than the '
                     f'free-time optimum C*(T2): T2 is a local optimum')
    if form.get('available'):
        verdict = 'within' if form['max_rel_error'] <= SWEEP_TOLERANCE else 'outside'
        parts.append(f'the best fit of the form to the swept values is {verdict} the target '
                     f'({_pct(form["max_rel_error"])}), the model '
                     f'{_pct(s["max_rel_error"])}')
    known = s.get('max_rel_error_best_known', math.nan)
    if math.isfinite(known):
        parts.append(f'against the best known C*(T) the model is off by up to {_pct(known)}')
    return '; '.join(parts) + '.'


def _problem_table(p: dict) -> str:
    b, s = p['build'], p.get('summary', {})
    if not b['ok']:
        return common.table(('figure', 'value'), [('build', f'failed: {b["error"]}'),
                                                  ('build time [s]', f'{b["build_time_s"]:.2f}')])
    shape = p['shape']
    form = p['form_fit']
    samples = b['samples']
    rows = [
        ('objective / model form', f'{b["objective"]} / {b["form"]} (eq. 4.3.10)'),
        ('sectors', b['sectors']),
        (f'build time ({len(b["solves"])} solves) [s]', f'{b["build_time_s"]:.2f}'),
        ('T_min, time-optimal [s]', common.fmt(b['t_min_s'], 5)),
        (f'T1 = (1 + {T1_MARGIN:g}) T_min, T2, T3, T4; between [s]',
         ', '.join(f'{t:.4f}' for t in b['t_s'][:4]) + '; ' +
         ', '.join(f'{t:.4f}' for t in b['t_s'][4:])),
        (f'samples C*(Ti) [{b["unit"]}]', ', '.join(common.fmt(x['cost'], 6) for x in samples)),
        (f'samples dC*/dT(Ti) [{b["unit"]}/s]', ', '.join(common.fmt(x['slope'], 4)
                                                          for x in samples)),
        ('model C(Ti) / dC/dT(Ti)', ', '.join(f'{common.fmt(x["model_cost"], 6)} / '
                                              f'{common.fmt(x["model_slope"], 4)}'
                                              for x in samples)),
        ('coefficients G (T⁻³ …)', ', '.join(f'{g:.6g}' for g in b['coefficients'])),
        ('error of the form alone at the samples (max)', _pct(b['fit_error_samples'])),
        ('samples in time order (T1 < T2 < T3 < T4)',
         common.fmt(all(x < y for x, y in zip(b['t_s'][:4], b['t_s'][1:4])))
         + ('' if b['t_s'][0] < b['t_s'][1] else
            f' — the free-time optimum T2 lies below T1; the model\'s range starts at '
            f'{b["model_t_min_s"]:.4f} s')),
        ('model T_opt (sample of least cost) [s]', common.fmt(b['model_t_opt_s'], 5)),
        ('sweep range [s]', f'{p["sweep"][0]["time_s"]:.4f} … {p["sweep"][-1]["time_s"]:.4f}'),
        ('sweep points solved', f'{s["solved"]} of {s["points"]}'),
        ('error vs the swept C*(T) = min(upward, downward sweep), max |C − C*|/C* (at T)',
         f'{_pct(s["max_rel_error"])} (T = {common.fmt(s["max_rel_error_time_s"], 4)} s)'),
        ('error vs the swept C*(T), mean', _pct(s['mean_rel_error'])),
        ('error vs the upward sweep alone, max', _pct(s.get('max_rel_error_upward'))),
        ('best fit of the form to the sweep values alone (max error)',
         _pct(form.get('max_rel_error'))),
        ('sweep above a time-scaled build solution (points, max excess)',
         f'{s["sweep_above_scaled_bound"]} ({_pct(s["sweep_above_scaled_bound_max"])})'),
        ('downward sweep (from T4) cheaper than the upward one (points, max by)',
         f'{s["backward_lower_points"]} ({_pct(s["backward_lower_max"])})'),
        ('model error vs the best known C*(T) = min(both sweeps, time-scaled build '
         'solutions)', _pct(s['max_rel_error_best_known'])),
        ('sweep vs build at T1 / T4', f'{_pct(s["t1_sweep_vs_build"], True)} / '
                                      f'{_pct(s["t4_sweep_vs_build"], True)}'),
        ('cheapest swept point vs C*(T2)', f'{_pct(s["sweep_min_vs_t2"], True)} (at T = '
                                          f'{common.fmt(shape.get("argmin_time_s"), 4)} s)'),
        ('sign changes of ΔC* / Δ²C* (1 / 0: one minimum, convex)',
         f'{shape.get("first_difference_sign_changes", "—")} / '
         f'{shape.get("second_difference_sign_changes", "—")} '
         f'({shape.get("negative_second_differences", "—")} negative Δ²)'),
        ('envelope slope vs central differences of the sweep (interior points; max '
         'difference / max |ΔC*/ΔT|)',
         _pct(shape.get('slope_vs_finite_difference_max'))),
        ('sweep solve time median (min–max) [s]',
         f'{s["solve_time_s"]["median"]:.2f} ({s["solve_time_s"]["min"]:.2f}–'
         f'{s["solve_time_s"]["max"]:.2f})'),
        ('target', f'**{"PASS" if s["passed"] else "FAIL"}**'),
    ]
    return common.table(('figure', 'value'), rows)


def _throughput_markdown(t: dict) -> list[str]:
    out = ['### Build throughput over ROS', '']
    if t.get('skipped'):
        return out + [f'Skipped: {t["skipped"]}.', '']
    out += [f'One cost_model node with 1 or 2 `trajectory_service` workers (namespaces '
            f'`/worker1`, `/worker2`), all subprocesses in ROS domain {t["domain_id"]} '
            f'(random) with `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, a fresh cache file '
            f'each; {t["goals"]} BuildCostModel goals sent at once (`rebuild`) from a client '
            f'node in the benchmark, k = {t["options"]["interior_control_points"]} interior '
            f'control points, {t["options"]["quadrature_points"]} quadrature points. Tasks: '
            + ', '.join(f'`{x["task_id"]}`' for x in t.get('tasks', [])) + '. Wall time from '
            'sending the goals to the last result; one run each on a 2-core shared machine. '
            f'A run with no feedback and no result for {t["stall_timeout_s"]:g} s is stopped '
            'as stalled. Variant *executable* is the installed `cost_model` (when it fails '
            'with all goals, it is also given one goal alone); *workaround* (run only when the '
            'executable fails) is the same `CostModelNode` spun by a '
            f'`MultiThreadedExecutor(num_threads={t["workaround_threads"]})` in a subprocess.',
            '']
    if t.get('error'):
        out += [f'**Failed**: `{t["error"]}`', '']
    rows = []
    for r in t['runs']:
        solves = r.get('worker_solves_logged', '—')
        if r.get('ok'):
            done = ', '.join(f'{g["done_after_s"]:.1f}' for g in r['results'])
            rows.append((r['variant'], r['workers'], f'{r["built"]} of {r["goals"]}',
                         f'{r["wall_s"]:.1f}', f'{r["models_per_minute"]:.2f}', done, solves,
                         'ok'))
        else:
            failures = sorted({g['message'] for g in r.get('results', []) if not g['success']})
            note = '; '.join(filter(None, [r.get('error'), *failures]))
            rows.append((r['variant'], r['workers'], f'{r.get("built", 0)} of {r["goals"]}',
                         common.fmt(r.get('wall_s'), 3), common.fmt(r.get('models_per_minute')),
                         '—', solves, f'**failed**: {note}'))
    if rows:
        out += [common.table(('variant', 'workers', 'models built', 'wall time [s]',
                              'models / min', 'each result after [s]', 'solves logged by the '
                              'workers', 'note'), rows), '']
    for variant, speedup in t.get('speedup', {}).items():
        if any(r['variant'] == variant for r in t['runs']):
            out.append(f'- Speed-up 2 workers vs 1 ({variant}): ' +
                       (f'**{speedup:.2f}×**' if math.isfinite(speedup) else 'not available'))
    cpus = len(os.sched_getaffinity(0))
    out.append(f'- Each `trajectory_service` plans in one solver process per CPU it may run on '
               f'({cpus} here), so one worker already keeps every core of this machine busy; a '
               'second worker on the same host adds processes, not processors. Workers add '
               'throughput on further hosts of the ROS domain.')
    full = [r for r in t['runs'] if r['goals'] == t['goals']]
    if any(r['variant'] == 'executable' and 'stalled' in (r.get('error') or '') for r in full) \
            and any(r['variant'] == 'workaround' and r.get('ok') for r in full):
        out.append('- The installed node stalls with several goals at once: its `main()` spins '
                   'a `MultiThreadedExecutor()` with one thread per CPU, each BuildCostModel '
                   'goal blocks a thread (`_wait` on its PlanTrajectory futures), and those '
                   'futures complete only on a free thread of the same executor; once the '
                   'goals hold every thread, no goal response or result is ever processed '
                   '(until `solve_timeout_s`, then every solve fails as "goal not accepted"). '
                   'The same node with more threads than goals builds them all.')
    stopped = [f'{p["process"]} ({r["variant"]}, {r["workers"]} w.): {p["stopped_by"]}'
               for r in t['runs'] for p in r.get('processes', [])
               if p['stopped_by'] != 'SIGINT']
    if stopped:
        out.append('- Not stopped by SIGINT within '
                   f'{STOP_TIMEOUT_S:g} s: ' + '; '.join(stopped))
    out.append('')
    return out


def markdown(data: dict) -> str:
    quick = data['quick']
    out = ['## Cost model C*(T) (thesis 4.3.3)', '']
    if quick:
        out += ['> **Quick run** (`--quick`): fewer sweep points and no ROS throughput part — '
                'a smoke test, not figures to quote.', '']
    out += [common.reproduce(NAME) +
            f' Problems: `{common.display_path(data["problems_file"])}` (each '
            f'problem\'s task: its robot, waypoints and objective; its duration is ignored). '
            f'Figures: `docs/{JSON_NAME}`.', '',
            common.machine_line(data['machine']), '',
            'Each model is built by `build_cost_model(problem, LocalSolver())` with default '
            '`SolverOptions`: the time-optimal solve gives T_min, then solves at T1 = '
            f'(1 + {T1_MARGIN:g}) T_min, the free-time optimum T2, T4 = 3·T2 and T3 = '
            '(T2 + T4)/2, then one solve at the midpoint of every gap between neighbouring '
            f'samples wider than {INTERMEDIATE_GAP:.0%} (each from the earlier sample), with '
            'slopes dC*/dT by the '
            'envelope theorem; the model is the weighted least squares of the thesis through '
            'all samples plus the residuals at the samples interpolated by the monotone '
            'piecewise cubic of Fritsch and Carlson (it meets every sample); a sample dearer '
            'than both neighbours is solved again from the later one. The model is then '
            f'checked against a direct sweep of C*(T) at {data["sweep_points"]} times evenly '
            'over [T1, T4], solved at each given duration twice by continuation: upwards from '
            'the build\'s time-optimal motion and downwards from its T4 solution, each point '
            'from [warm start from the previous sweep point, default initial guess] (`plan` '
            'keeps the best feasible start). Each is a feasible point at its T, an upper bound '
            'on C*(T); the *swept C*(T)* is the lesser of the two (where they differ, one '
            'continuation is caught in a local minimum), and the target is judged against it. '
            'Costs are the referee\'s (exact formulas on a uniform grid).', '',
            'Diagnostics, not targets: the error against the upward sweep alone, and every '
            'solution of the build uniformly time-scaled to each T (a feasible point: the '
            'constant-θ* curve the form assumes). The *best known* C*(T) is the least of the '
            'two sweeps and the time-scaled solutions; the *best form fit* is the least '
            'squares of eq. 4.3.10 on the swept values alone, i.e. how well the form could do '
            'with perfect coefficients.', '',
            '### Overview', '']
    rows = []
    for p in data['problems']:
        b = p['build']
        if not b['ok']:
            rows.append((b['id'], '—', '—', '—', f'{b["build_time_s"]:.1f}', '—', '—',
                         '**FAIL** (build failed)'))
            continue
        s = p['summary']
        rows.append((b['id'], common.fmt(b['t_min_s'], 4),
                     ' / '.join(f'{t:.3f}' for t in b['t_s'][:4]), _pct(b['fit_error_samples']),
                     f'{b["build_time_s"]:.1f}', f'{s["solved"]}/{s["points"]}',
                     _pct(s['max_rel_error']), f'**{"PASS" if s["passed"] else "FAIL"}**'))
    out += [common.table(('problem', 'T_min [s]', 'T1 / T2 / T3 / T4 [s]', 'form error at samples',
                          'build [s]', 'sweep solved', 'error vs swept C*(T), max',
                          f'≤ {SWEEP_TOLERANCE:.0%}'), rows), '']
    diagnoses = [(p['build']['id'], _diagnosis(p)) for p in data['problems']
                 if p['build']['ok'] and not p['summary']['passed']]
    if diagnoses:
        out += ['Why the failing ones fail (from the diagnostics below):', '']
        out += [f'- {pid}: {text}' for pid, text in diagnoses]
        out.append('')
    out += [
            f'![Cost models against the swept optimum]({FIT_PLOT_NAME})', '']
    for p in data['problems']:
        out += [f'### {p["build"]["id"]}', '', _problem_table(p), '']

    out += ['### Sector split γ (thesis: T\' = γT)', '',
            'The first sector\'s share of the duration, trajectory.durations[0] / T, at every '
            'solved sweep point. The thesis assumes it depends on T only through a constant γ, '
            'so that eq. 4.3.10 stays valid with a waypoint.', '']
    rows = []
    for sid, g in data['gamma'].items():
        if not g.get('n'):
            rows.append((sid, 0, '—', '—', '—', '—', '—'))
            continue
        rows.append((sid, g['n'], f'{g["mean"]:.4f}', f'{g["min"]:.4f}', f'{g["max"]:.4f}',
                     f'{g["spread"]:.4f}', f'{g["std"]:.4f}'))
    out += [common.table(('problem', 'points', 'mean γ', 'min', 'max', 'spread (max − min)',
                          'std'), rows), '']

    out += ['### Change of the optimal parameters (thesis Fig. 4.3)', '',
            f'{PARAMETER_PROBLEM}: ‖θ*(T_{{i+1}}) − θ*(T_i)‖₂ / (T_{{i+1}} − T_i) '
            'between '
            'neighbouring solved sweep points; θ* is the decision vector at the given duration '
            '(interior control points of the normalized-time spline, k × dof, in rad), the '
            'same layout at every T.', '',
            f'![Parameter change and sector split against T]({PARAMETER_PLOT_NAME})', '']
    rows = [(f'{r["t_from_s"]:.3f} → {r["t_to_s"]:.3f}', f'{r["delta_t_s"]:.4f}',
             common.fmt(r['delta_theta'], 4), common.fmt(r['rate'], 4),
             _pct(r['relative_change'])) for r in data['parameters'].get(PARAMETER_PROBLEM, [])]
    out += [common.table(('T [s]', 'ΔT [s]', '‖Δθ*‖₂ [rad]', '‖Δθ*/ΔT‖₂ [rad/s]',
                          '‖Δθ*‖ / ‖θ*‖'), rows), '']

    c = data['cache']
    out += ['### Cache query', '',
            f'The {c["models"]} models put into a `CostModelCache` in a temporary directory, '
            f'the cache closed and a fresh instance opened ({common.ms(c["open_s"])} ms), then '
            f'`get(key)` over the four keys in turn, {c["calls"]} calls.', '',
            common.table(('figure', 'value'), [
                ('get median (min–max) [ms]', f'{common.ms(c["get_s"]["median"])} '
                                              f'({common.ms(c["get_s"]["min"])}–'
                                              f'{common.ms(c["get_s"]["max"])})'),
                ('first get after opening [ms]', common.ms(c['first_get_s'])),
                ('get of a missing key [ms]', common.ms(c['missing_get_s'])),
                ('put, mean per model, creating the file included (fsync per commit) [ms]',
                 common.ms(c['put_s_mean'])),
                ('models read back identical', common.fmt(c['round_trip_identical']))]), '']

    out += _throughput_markdown(data['throughput'])
    out += _cell_builds_markdown(data['cell_builds'])

    out += common.targets_markdown(data['targets'])
    return '\n'.join(out)


# --- the demo cell's builds -------------------------------------------------------------

def _cell_builds() -> dict:
    """Every cost model that ``make demo`` builds (``demo.model_tasks``), each built alone
    as ``energy-planner cost-model`` builds, by ``build_cost_model(problem,
    LocalSolver(pool=SolverPool(CPUs)))`` with default options: wall time, the CPU time of
    the solver processes, solves, the form error at the samples and [T1, T4]. In the
    cost_model node the energy-loss and shared-bus builds of a task share their
    minimum-time and per-joint T1 solves; alone, each build makes all of its own."""
    from energy_planner.nodes import demo          # ROS: imported where it is needed

    processes = len(os.sched_getaffinity(0))
    common.progress(f'cost_model: the builds of the demo cell {demo.CELL}')
    builds = []
    with SolverPool(processes) as pool:
        for objective, label, problem in demo.model_tasks(load_cell(demo.CELL)):
            common.progress(f'  {objective}, {label}')
            solver = _RecordingSolver(pool)
            record = {'objective': objective, 'task': label}
            wall, cpu = time.perf_counter(), _cpu_time_s(pool.pids)
            try:
                model = build_cost_model(problem, solver)
            except Exception as error:
                record.update(ok=False, error=f'{type(error).__name__}: {error}')
                model = None
            record.update(wall_s=time.perf_counter() - wall,
                          cpu_s=_cpu_time_s(pool.pids) - cpu, solves=len(solver.solves))
            if model is not None:
                record.update(ok=True, fit_error_samples=model.max_relative_error,
                              t_min_s=model.t_min_s, t_max_s=model.t_max_s)
                wall = time.perf_counter()
                here = build_cost_model(problem, LocalSolver())
                record.update(in_process_wall_s=time.perf_counter() - wall,
                              same_in_process=_same(here, model))
            common.progress(f'    {record["wall_s"]:.1f} s, {record["solves"]} solves'
                            + ('' if record['ok'] else f': {record["error"]}'))
            builds.append(record)
    return {'cell': demo.CELL, 'solver_processes': processes, 'builds': builds}


def _same(a: CostModel, b: CostModel) -> bool:
    """Whether two models have the same samples and coefficients, to the bit."""
    return np.array_equal([dataclasses.astuple(x) for x in a.samples],
                          [dataclasses.astuple(x) for x in b.samples], equal_nan=True) and \
        np.array_equal(a.coefficients, b.coefficients)


def _cpu_time_s(pids) -> float:
    """User and system CPU time of the processes ``pids`` so far [s] (/proc)."""
    ticks = 0
    for pid in pids:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        ticks += int(fields[11]) + int(fields[12])
    return ticks / os.sysconf('SC_CLK_TCK')


def _cell_builds_markdown(c: dict) -> list[str]:
    out = ['### The demo cell\'s builds', '']
    if c.get('skipped'):
        return out + [f'Skipped: {c["skipped"]}.', '']
    processes = c.get('solver_processes', 1)
    out += [f'Every cost model that `make demo` builds for cell `{c["cell"]}`, one after '
            'another, each as `energy-planner cost-model` builds it: `build_cost_model('
            'problem, LocalSolver(pool=SolverPool(n)))` with default options (collision '
            f'clearance on) on n = {processes} solver processes, which solve the two starts '
            'of a sample at once: the computation of one BuildCostModel goal on an '
            'otherwise idle machine, without its transport to the workers. CPU: of the '
            'solver processes. (In the demo, two builds run at once on this 2-core machine, '
            'each worker has one solver process, and a task\'s energy-loss and shared-bus '
            'builds share their minimum-time and per-joint T1 solves.)', '']
    rows = [(b['objective'], b['task'], f'{b["wall_s"]:.1f}', f'{b["cpu_s"]:.1f}',
             f'{b["in_process_wall_s"]:.1f}' if b['ok'] else '—',
             ('yes' if b['same_in_process'] else 'no') if b['ok'] else '—',
             b['solves'], _pct(b['fit_error_samples']) if b['ok'] else b['error'],
             f'{b["t_min_s"]:.3f} – {b["t_max_s"]:.3f}' if b['ok'] else '—')
            for b in c['builds']]
    out += ['Beside each, the same build in the benchmark\'s process (`LocalSolver()`, one '
            'start after the other), and whether its model is the same to the bit.', '',
            common.table(('objective', 'task', 'wall [s]', 'CPU [s]', 'in process [s]',
                          'same model', 'solves', 'form error at samples', 'T1 – T4 [s]'),
                         rows), '']
    return out


# --- the section ----------------------------------------------------------------------------

def run(out_dir: Path, quick: bool = False) -> dict:
    """Run the cost-model benchmark; write ``cost_model_benchmark.json``,
    ``cost_model_fit.png`` and ``cost_model_parameters.png`` into ``out_dir``.

    Returns:
        {'name', 'markdown', 'targets', 'data'}.

    Raises:
        common.BenchmarkError: the reference problems are missing, or one of P1, P3, P5,
            P6 is not among them.
    """
    out_dir = Path(out_dir)
    started = time.monotonic()
    path = common.problems_path()
    specs = load_problem_file(path).problems
    missing = [sid for sid in PROBLEMS if _find(specs, sid) is None]
    if missing:
        raise common.BenchmarkError(f'{path}: no problem {", ".join(missing)} (the cost-model '
                                    f'benchmark needs {", ".join(PROBLEMS)})')
    n_points = QUICK_SWEEP_POINTS if quick else SWEEP_POINTS
    data = {'quick': quick, 'problems_file': str(path), 'machine': common.machine(),
            'sweep_points': n_points, 'sweep_tolerance': SWEEP_TOLERANCE,
            'defaults': dataclasses.asdict(SolverOptions()), 'problems': []}
    common.progress(f'cost_model: {", ".join(PROBLEMS)} from {path}; sweep of {n_points} points')

    entries = []
    for sid in PROBLEMS:
        spec = _find(specs, sid)
        common.progress(f'  {spec.problem_id}: build (LocalSolver)')
        build, problem, model, solver = _build(spec)
        record = {'build': build}
        if model is None:
            common.progress(f'    build failed: {build["error"]}')
            data['problems'].append(record)
            continue
        common.progress(f'    built in {build["build_time_s"]:.1f} s; form error at the samples '
                        f'{_pct(build["fit_error_samples"])}; sweep of {n_points} points')
        entries.append((build['key'], model, {'task_id': spec.problem_id,
                                              'robot_id': problem.robot.robot_id,
                                              'objective': problem.objective.value,
                                              'build_time_s': build['build_time_s']}))
        points = _sweep(problem, model, solver, n_points)
        backward = _backward_sweep(problem, solver, [p['time_s'] for p in points])
        _best_known(points, backward)
        record.update(sweep=points, backward_sweep=backward,
                      summary=_sweep_summary(build, points),
                      shape=_shape(points), form_fit=_form_fit(model, points))
        s = record['summary']
        common.progress(f'    error vs the swept C*(T) max {_pct(s["max_rel_error"])} at T = '
                        f'{s["max_rel_error_time_s"]:.4g} s ({s["solved"]}/{s["points"]} '
                        f'solved, {s["sweep_time_s"]:.0f} s) → '
                        f'{"PASS" if s["passed"] else "FAIL"}')
        data['problems'].append(record)

    by_sid = {p['build']['short_id']: p for p in data['problems'] if 'sweep' in p}
    data['gamma'] = {sid: _gamma(by_sid[sid]['sweep']) if sid in by_sid else {'n': 0}
                     for sid in GAMMA_PROBLEMS}
    for sid, g in data['gamma'].items():
        if g.get('n'):
            common.progress(f'  γ {sid}: mean {g["mean"]:.4f}, min {g["min"]:.4f}, max '
                            f'{g["max"]:.4f}, spread {g["spread"]:.4f}')
    # The parameter study of Fig. 4.3 on P3, and on P1 for comparison (same layout there).
    data['parameters'] = {sid: _parameter_change(by_sid[sid]['sweep'])
                          for sid in (PARAMETER_PROBLEM, 'P1') if sid in by_sid}
    rates = [r['rate'] for r in data['parameters'].get(PARAMETER_PROBLEM, [])]
    if rates:
        common.progress(f'  ‖Δθ*/ΔT‖ {PARAMETER_PROBLEM}: {min(rates):.4g} … '
                        f'{max(rates):.4g} rad/s')

    common.progress(f'cost_model: cache query ({len(entries)} models, {CACHE_CALLS} gets)')
    if not entries:
        raise common.BenchmarkError('no cost model was built; nothing to cache')
    data['cache'] = _cache_query(entries, CACHE_CALLS)
    common.progress(f'  get median {common.ms(data["cache"]["get_s"]["median"])} ms')

    if quick:
        data['throughput'] = {'skipped': 'quick run (`--quick`)'}
    else:
        common.progress('cost_model: build throughput over ROS (1 and 2 workers)')
        data['throughput'] = _throughput(specs)
        for variant, speedup in data['throughput'].get('speedup', {}).items():
            if math.isfinite(speedup):
                common.progress(f'  speed-up 2 vs 1 worker ({variant}): {speedup:.2f}×')
        if data['throughput'].get('error'):
            common.progress(f'  throughput failed: {data["throughput"]["error"]}')

    if quick:
        data['cell_builds'] = {'skipped': 'quick run (`--quick`)'}
    else:
        data['cell_builds'] = _cell_builds()

    data['targets'] = _targets(data)
    data['elapsed_s'] = time.monotonic() - started
    data['machine'] = common.ended(data['machine'])
    common.write_json(out_dir / JSON_NAME, data)     # first: the figures survive a plot error
    _plot_fit(data['problems'], out_dir / FIT_PLOT_NAME)
    _plot_parameters(data['parameters'], data['gamma'], out_dir / PARAMETER_PLOT_NAME)
    for t in data['targets']:
        common.progress(f'{"PASS" if t["passed"] else "FAIL"} {t["name"]}: {t["detail"]}')
    text = markdown(data)
    common.progress(f'cost_model: wrote {out_dir / JSON_NAME}, {out_dir / FIT_PLOT_NAME} and '
                    f'{out_dir / PARAMETER_PLOT_NAME} ({data["elapsed_s"]:.0f} s)')
    return {'name': NAME, 'markdown': text, 'targets': data['targets'], 'data': data}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='fewer sweep points and no ROS throughput part')
    parser.add_argument('--out', type=Path, default=common.REPO / 'docs',
                        help='directory for the JSON and the PNGs (default: docs/)')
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
