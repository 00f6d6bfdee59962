"""Benchmark of the collision clearance on the reference problems P1–P7.

Every problem with default ``SolverOptions`` twice: collisions off (the problem file's
robot has no collision model) and on (the shipped UR10 capsule model, margin
``DEFAULT_COLLISION_MARGIN_M``; the reference problems have no obstacles, so these are
the self-collision pairs): the referee's cost,
the solve time and the minimum clearance by the dense check of ``optimizer.check_clearance``
(for the plans without constraints, too). Then:

* the P1 reference: the cheapest plan that clears the margin among ``STARTS`` starts with
  collisions on and ``STARTS`` without (where one happens to clear); target: the default
  P1 plan with collisions on costs at most 10% more;
* a task of the pick-and-place cell (robot 1, from home, energy loss, free duration,
  the cell's options and budget): off, and on (against the cell's obstacles: both
  conveyors, the other robot's base, and the self pairs);
* the cost of one evaluation (objective, every row, working-set Jacobian) with and
  without the clearance rows, at P1's initial guess;
* distances: coal through ``pinocchio.computeDistances`` against the closed-form
  segment–segment distance (forward kinematics per sample from Python, the distances of
  every pair and sample in one vectorized numpy expression), per sample of the UR10's
  self pairs.

``run(out_dir)`` writes ``collision_benchmark.json`` into ``out_dir`` and returns the
markdown section for BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

if __package__ in (None, ''):        # run as a script: make `bench` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pinocchio as pin

from bench import common
from energy_planner.cell_file import load_cell
from energy_planner.problem_file import load_problem_file
from energy_planner.resources import robot_config
from energy_planner.robot import load_robot
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.collision import CollisionGeometry
from energy_planner.trajectory.optimizer import (CLEARANCE_TOLERANCE_M, TrajectoryOptimizer,
                                                 check_clearance, plan)
from energy_planner.trajectory.problem import DEFAULT_COLLISION_MARGIN_M, SolverOptions

NAME = 'collision'
JSON_NAME = 'collision_benchmark.json'
STARTS = 8
QUICK_STARTS = 3
REFERENCE_PROBLEM = 'P1-effort-fixed'
P1_TARGET = 0.10                      # relative cost over the best collision-free reference
EVALUATION_REPEATS = 20
DISTANCE_SAMPLES = 500
OFF = SolverOptions(check_collisions=False)
ON = SolverOptions(check_collisions=True)


def problems(problem_file) -> dict:
    """id → (problem without the collision model, the same with the shipped one)."""
    model = load_robot(robot_config('ur10')).collision
    out = {}
    for problem_id, spec in problem_file.problems.items():
        bare = spec.problem(OFF)
        out[problem_id] = (bare, dataclasses.replace(
            bare, robot=bare.robot.with_collision(model), options=ON))
    return out


def _record(result, checked_problem) -> dict:
    clearance = result.clearance
    if clearance is None and result.trajectory is not None:
        clearance = check_clearance(checked_problem, result.trajectory)
    return {'status': result.status.value, 'message': result.message, 'cost': result.cost,
            'termination': result.termination,
            'solve_time_s': result.solve_time_s, 'iterations': result.iterations,
            'clearance_m': clearance.distance if clearance else math.nan,
            'closest_pair': list(clearance.pair) if clearance else None,
            'clearance_time_s': clearance.time if clearance else math.nan}


def _clears(record) -> bool:
    return record['status'] == 'success' and \
        record['clearance_m'] >= DEFAULT_COLLISION_MARGIN_M - CLEARANCE_TOLERANCE_M


def _reference(bare, checked, starts: int) -> dict:
    """The cheapest plan that clears the margin among multi-start plans with and without
    the clearance rows."""
    candidates = []
    for label, problem in (('on', dataclasses.replace(checked, options=dataclasses.replace(
            ON, starts=starts, time_budget_s=60.0))),
                           ('off', dataclasses.replace(bare, options=dataclasses.replace(
                               OFF, starts=starts, time_budget_s=60.0)))):
        record = _record(plan(problem), checked)
        record['collisions'] = label
        candidates.append(record)
    clear = [c for c in candidates if _clears(c)]
    best = min(clear, key=lambda c: c['cost']) if clear else None
    return {'starts': starts, 'candidates': candidates,
            'cost': best['cost'] if best else math.nan,
            'from': best['collisions'] if best else None}


def _cell_task() -> dict:
    cell = load_cell('pick_and_place')
    checked = cell.task_problem(0, Objective.ENERGY_LOSS, from_home=True)
    bare = dataclasses.replace(checked, options=dataclasses.replace(
        checked.options, check_collisions=False))
    return {'off': _record(plan(bare), checked), 'on': _record(plan(checked), checked),
            'obstacles': [o.name for o in checked.robot.collision.obstacles],
            'options': dataclasses.asdict(checked.options)}


def _evaluation_time(bare, checked) -> dict:
    out = {}
    for label, problem in (('off', bare), ('on', checked)):
        optimizer = TrajectoryOptimizer(problem)
        x = optimizer.layout.initial_guess()
        optimizer.set_working_set(x, 0.3, np.inf, 0.05)
        started = time.perf_counter()
        for k in range(EVALUATION_REPEATS):
            optimizer.evaluate(x + 1e-12 * (k + 1))
        out[label] = (time.perf_counter() - started) / EVALUATION_REPEATS
        if label == 'on':
            out['samples_per_sector'] = [n for n, _ in optimizer.collision_points]
            out['rows'] = int(sum(rows.stop - rows.start
                                  for rows in optimizer.rows.collision))
            out['max_point_speed_m_s'] = optimizer.collision.max_point_speed
    return out


def _segment_distances(p1, q1, p2, q2):
    """Closed-form distance of segments [p1, q1], [p2, q2], batched over leading axes
    (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    denominator = a * e - b * b
    safe = np.where(denominator > 1e-12, denominator, 1.0)
    s = np.where(denominator > 1e-12, np.clip((b * f - c * e) / safe, 0.0, 1.0), 0.0)
    t = (b * s + f) / e
    t_clipped = np.clip(t, 0.0, 1.0)
    s = np.where((t < 0.0) | (t > 1.0), np.clip((b * t_clipped - c) / a, 0.0, 1.0), s)
    return np.linalg.norm(p1 + d1 * s[..., None] - p2 - d2 * t_clipped[..., None], axis=-1)


def _distance_timing() -> dict:
    robot = load_robot(robot_config('ur10'))
    geometry = CollisionGeometry(robot)
    q = np.random.default_rng(0).uniform(-3.0, 3.0, (DISTANCE_SAMPLES, robot.dof))
    started = time.perf_counter()
    coal_d = geometry.distance_values(q)
    coal_s = (time.perf_counter() - started) / len(q)

    model, data = robot.model, robot.model.createData()
    capsules = robot.collision.capsules
    frames = [model.getFrameId(c.link) for c in capsules]
    first = np.array([i for i, _ in geometry.pairs])
    second = np.array([j for _, j in geometry.pairs])
    radii = np.array([c.radius for c in capsules])
    started = time.perf_counter()
    ends = np.empty((len(q), len(capsules), 2, 3))
    for k in range(len(q)):
        pin.framesForwardKinematics(model, data, q[k])
        for i, (c, f) in enumerate(zip(capsules, frames)):
            ends[k, i, 0] = data.oMf[f].act(c.a)
            ends[k, i, 1] = data.oMf[f].act(c.b)
    closed = _segment_distances(ends[:, first, 0], ends[:, first, 1], ends[:, second, 0],
                                ends[:, second, 1]) - radii[first] - radii[second]
    closed_s = (time.perf_counter() - started) / len(q)
    return {'pairs': geometry.n_pairs, 'samples': len(q), 'coal_s_per_sample': coal_s,
            'closed_form_s_per_sample': closed_s,
            'max_difference_m': float(np.abs(coal_d - closed).max())}


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run the collision benchmark; write its JSON into ``out_dir``.

    Returns:
        {'name', 'markdown', 'targets', 'data'}.
    """
    out_dir = Path(out_dir)
    started = time.monotonic()
    cases = problems(load_problem_file(common.problems_path()))
    data = {'quick': quick, 'machine': common.machine(),
            'margin_m': DEFAULT_COLLISION_MARGIN_M, 'problems': {}}
    for problem_id, (bare, checked) in cases.items():
        off = _record(plan(bare), checked)
        on = _record(plan(checked), checked)
        data['problems'][problem_id] = {'off': off, 'on': on,
                                        'cost_change': common.relative_difference(
                                            on['cost'], off['cost'])}
        common.progress(f'  {problem_id}: off {common.fmt(off["cost"], 6)} '
                        f'({off["solve_time_s"]:.2f} s, clearance {off["clearance_m"]:.4f} m), '
                        f'on {on["status"]} {common.fmt(on["cost"], 6)} '
                        f'({on["solve_time_s"]:.2f} s, clearance {on["clearance_m"]:.4f} m)')
    data['reference'] = _reference(*cases[REFERENCE_PROBLEM],
                                   QUICK_STARTS if quick else STARTS)
    common.progress(f'  P1 reference: {common.fmt(data["reference"]["cost"], 6)} '
                    f'(from collisions {data["reference"]["from"]})')
    data['cell_task'] = _cell_task()
    common.progress(f'  cell task: off {common.fmt(data["cell_task"]["off"]["cost"], 6)}, '
                    f'on {data["cell_task"]["on"]["status"]} '
                    f'{common.fmt(data["cell_task"]["on"]["cost"], 6)}')
    data['evaluation'] = _evaluation_time(*cases[REFERENCE_PROBLEM])
    data['distances'] = _distance_timing()
    data['targets'] = _targets(data)
    return common.finish_section(NAME, out_dir, JSON_NAME, data, markdown, started)


def _targets(data) -> list[dict]:
    on = {pid: p['on'] for pid, p in data['problems'].items()}
    failing = [pid for pid, r in on.items() if not _clears(r)]
    p1 = on[REFERENCE_PROBLEM]['cost']
    reference = data['reference']['cost']
    excess = common.relative_difference(p1, reference)
    return [
        {'name': 'every plan with collisions on succeeds and clears the margin',
         'passed': not failing,
         'detail': 'all clear' if not failing else f'not: {", ".join(failing)}'},
        {'name': f'P1 costs at most {P1_TARGET:.0%} more than the best collision-free '
                 f'reference',
         'passed': math.isfinite(excess) and excess <= P1_TARGET,
         'detail': f'{common.fmt(p1, 6)} vs {common.fmt(reference, 6)} ({excess:+.2%})'},
    ]


def _row(label, off, on) -> list:
    change = common.relative_difference(on['cost'], off['cost'])
    return [label, common.fmt(off['cost'], 6), f'{off["solve_time_s"]:.2f}',
            _metres(off['clearance_m']), '/'.join(off['closest_pair'] or ()),
            on['status'], common.fmt(on['cost'], 6),
            f'{change:+.3%}' if math.isfinite(change) else '—',
            f'{on["solve_time_s"]:.2f}', _metres(on['clearance_m']),
            '/'.join(on['closest_pair'] or ()),
            f'{_stop(off["termination"])} / {_stop(on["termination"])}']


def _metres(value) -> str:
    return f'{value:.4f}' if value is not None and math.isfinite(value) else '—'


def _stop(termination: str) -> str:
    return 'time budget reached' if termination == 'time budget reached' else 'converged' \
        if termination.startswith('converged') else termination


def markdown(data) -> str:
    margin = data['margin_m']
    rows = []
    for pid, p in data['problems'].items():
        off, on = p['off'], p['on']
        rows.append(_row(pid, off, on))
    cell = data['cell_task']
    rows.append(_row('cell: robot1 from home', cell['off'], cell['on']))
    reference = data['reference']
    ev = data['evaluation']
    dist = data['distances']
    lines = [
        '## Collision clearance', '',
        common.machine_line(data['machine']), '',
        f'The reference problems with the shipped UR10 capsule model (self pairs; the problems '
        f'have no obstacles), margin {margin:g} m, default options otherwise; "off" is the '
        f'plan without the clearance rows (the problem file\'s robot has no collision '
        f'model), whose clearance the same dense check measures. Clearance: the minimum signed distance of a checked pair [m] (negative: '
        f'capsules overlap).', '',
        common.table(['problem', 'cost off', 'solve off [s]', 'clearance off', 'closest off',
                      'status on', 'cost on', 'change', 'solve on [s]', 'clearance on',
                      'closest on', 'stop off / on'], rows), '',
        f'The cell task ({", ".join(cell["obstacles"])} and the self pairs) uses the cell\'s '
        f'options ({cell["options"]["interior_control_points"]} interior control points, '
        f'{cell["options"]["quadrature_points"]} quadrature points, 4 sectors, budget '
        f'{cell["options"]["time_budget_s"]:g} s). "time budget reached" marks a plan that is '
        f'the best feasible point when the budget ran out (10 s; the cell task: its own).', '',
        f'P1 reference (cheapest plan clearing the margin among {reference["starts"]} starts '
        f'with and {reference["starts"]} without the clearance rows): '
        f'{common.fmt(reference["cost"], 6)} (from the run with collisions '
        f'{reference["from"]}).', '',
        f'One evaluation at P1\'s initial guess (objective, every row, the working set\'s '
        f'Jacobian): {common.ms(ev["off"])} ms without, {common.ms(ev["on"])} ms with the '
        f'clearance rows ({ev["rows"]} rows, {ev["samples_per_sector"]} samples, bound '
        f'v_max = {ev["max_point_speed_m_s"]:.2f} m/s).', '',
        f'Distances of the {dist["pairs"]} UR10 self pairs per configuration '
        f'({dist["samples"]} random ones): coal via pinocchio.computeDistances '
        f'{dist["coal_s_per_sample"] * 1e6:.1f} µs, closed-form segment distances with '
        f'Python forward kinematics {dist["closed_form_s_per_sample"] * 1e6:.1f} µs; largest '
        f'difference {dist["max_difference_m"]:.1e} m.', '',
    ]
    lines += ['Targets:', '']
    lines += [f'- {"PASS" if t["passed"] else "FAIL"} {t["name"]}: {t["detail"]}'
              for t in data['targets']]
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true')
    args = parser.parse_args(argv)
    result = run(common.REPO / 'docs', quick=args.quick)
    print(result['markdown'])
    return 0


if __name__ == '__main__':
    sys.exit(main())
