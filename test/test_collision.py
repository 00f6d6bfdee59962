"""Collision clearance: distances against the closed-form segment distance,
distance Jacobians and the optimizer's clearance rows against central differences, plans
that keep the margin, the two-robot check, and errors naming the field.

Tolerances. Capsule–capsule and capsule–box distances are exact to round-off, so their
Jacobians are compared with central differences (h = 1e-6 rad, truncation O(h²) ≈ 1e-12,
round-off ≈ 1e-16/1e-6) at 1e-6 m/rad absolute; coal's GJK on a cylinder's curved
surface converges to about 1e-5 m in the witness points, so cylinder pairs get 2e-4
(and their distances, computed pair by pair or all at once, agree to 1e-6 m inside the
cylinder, where EPA gives the depth).
Configurations where a pair's segments intersect (capsules more than a radius deep into
each other) have no unique normal and are skipped.
"""
import dataclasses
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from energy_planner.cell_file import load_cell
from energy_planner.errors import ConfigError, InvalidRequestError
from energy_planner.geometry import (Capsule, collision_model_from_config,
                                     obstacles_from_config)
from energy_planner.trajectory.collision import (CollisionGeometry, IncrementalDistances,
                                                 min_distance_between)
from energy_planner.trajectory import optimizer as optimizer_module
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import (CLEARANCE_TOLERANCE_M, COLLISION_ROW_SCALE_M,
                                                 COLLISION_SOFTMIN_M, FEASIBILITY_TOLERANCE,
                                                 NEAR_FEASIBLE_TOLERANCE, TrajectoryOptimizer,
                                                 check_clearance, plan)
from energy_planner.trajectory.problem import (Duration, SolverOptions, TrajectoryProblem,
                                               Waypoint)

SMALL_CELL = Path(__file__).parent / 'data' / 'small_cell.yaml'
A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
STEP = 1e-6
OBSTACLES = obstacles_from_config(
    [{'name': 'table', 'box': [1.0, 0.6, 0.1], 'position': [0.9, 0.5, 0.0],
      'rpy': [0.0, 0.0, 0.3]},
     {'name': 'post', 'cylinder': {'radius': 0.1, 'length': 1.0}, 'position': [-0.5, 0.4, 0.5]}],
    'obstacles')


def segment_distance(p1, q1, p2, q2):
    """Closed-form distance of segments [p1, q1] and [p2, q2] (Ericson, Real-Time
    Collision Detection 5.1.9), the independent cross-check of coal's capsule pairs."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    c, b = d1 @ r, d1 @ d2
    denominator = a * e - b * b
    s = np.clip((b * f - c * e) / denominator, 0.0, 1.0) if denominator > 1e-12 else 0.0
    t = (b * s + f) / e
    if t < 0.0 or t > 1.0:
        t = np.clip(t, 0.0, 1.0)
        s = np.clip((b * t - c) / a, 0.0, 1.0)
    return float(np.linalg.norm(p1 + s * d1 - (p2 + t * d2)))


def moved(robot):
    return robot.with_base_pose(pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.2),
                                        np.array([0.1, -0.2, 0.0])))


def test_capsule_distances_match_the_closed_form(ur10):
    geometry = CollisionGeometry(ur10)
    model, data = ur10.model, ur10.model.createData()
    capsules = ur10.collision.capsules
    rng = np.random.default_rng(0)
    q = rng.uniform(-3.0, 3.0, (50, 6))
    distances = geometry.distance_values(q)
    for k in range(len(q)):
        pin.framesForwardKinematics(model, data, q[k])
        ends = [(data.oMf[model.getFrameId(c.link)].act(c.a),
                 data.oMf[model.getFrameId(c.link)].act(c.b)) for c in capsules]
        for p, (i, j) in enumerate(geometry.pairs):
            closed = segment_distance(*ends[i], *ends[j]) - capsules[i].radius - \
                capsules[j].radius
            assert distances[k, p] == pytest.approx(closed, abs=1e-9)


def carrying(robot, length=0.3, radius=0.06, contacts=()):
    """The robot with a capsule-shaped object of ``length`` below its tool."""
    return robot.with_collision(robot.collision.with_payload(
        Capsule('payload', robot.tool_frame, np.array([0.0, 0.0, radius]),
                np.array([0.0, 0.0, length - radius]), radius), contacts))


@pytest.mark.parametrize('loaded', [False, True], ids=['arm', 'carrying'])
def test_distance_jacobian_matches_central_differences(ur10, loaded):
    robot = carrying(ur10) if loaded else ur10
    geometry = CollisionGeometry(moved(robot), OBSTACLES)
    assert any(a == 'payload' for a, _ in geometry.names) == loaded
    radii = [c.radius for c in robot.collision.bodies] + [np.inf, np.inf]
    rng = np.random.default_rng(1)
    q = rng.uniform(-3.0, 3.0, (30, 6))
    pairs = np.arange(geometry.n_pairs)
    checked = 0
    for k in range(len(q)):
        analytic = geometry.jacobian(q, np.full(len(pairs), k), pairs)
        numeric = np.zeros_like(analytic)
        for j in range(6):
            e = np.zeros(6)
            e[j] = STEP
            numeric[:, j] = (geometry.distance_values((q[k] + e)[None])[0] -
                             geometry.distance_values((q[k] - e)[None])[0]) / (2 * STEP)
        d = geometry.distance_values(q[k][None])[0]
        for p, (a, b) in enumerate(geometry.pairs):
            if d[p] < -min(radii[a], radii[b]):
                continue
            cylinder = geometry.names[p][1] == 'post'
            np.testing.assert_allclose(analytic[p], numeric[p], atol=2e-4 if cylinder else 1e-6)
            checked += 1
    assert checked > 0.9 * len(q) * len(pairs)


def clearance_problem(robot, margin=0.1, duration=1.5):
    options = SolverOptions(interior_control_points=3, quadrature_points=10,
                            check_collisions=True, collision_margin_m=margin)
    return TrajectoryProblem(robot, (Waypoint(A), Waypoint(B)), Objective.EFFORT,
                             Duration.given(duration), options, obstacles=OBSTACLES[:1])


def test_clearance_rows_jacobian_matches_central_differences(ur10, monkeypatch):
    # Every distance exact (beyond the band the rows take lower bounds, whose differences
    # are no derivative).
    monkeypatch.setattr(optimizer_module, 'COLLISION_EXACT_BAND_M', np.inf)
    problem = clearance_problem(ur10)
    optimizer = TrajectoryOptimizer(problem)
    rng = np.random.default_rng(2)
    x = optimizer.layout.initial_guess() + 0.05 * rng.standard_normal(optimizer.layout.size)
    optimizer.set_working_set(x, margin=np.inf)
    ev = optimizer.evaluate(x)
    numeric = np.zeros_like(ev.inequality_jacobian)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = STEP
        numeric[:, i] = (optimizer.evaluate(x + e).inequality -
                         optimizer.evaluate(x - e).inequality) / (2 * STEP)
    scale = np.maximum(np.abs(numeric).max(axis=1, keepdims=True), 1.0)
    np.testing.assert_allclose(ev.inequality_jacobian / scale, numeric / scale, atol=1e-5)


def counting_pair_distances(geometry):
    """A list that grows by the number of entries of every ``pair_distances`` call of
    ``geometry`` from now on."""
    computed = []
    original = geometry.pair_distances

    def counting(q, rows_sample, rows_pair):
        computed.append(len(rows_sample))
        return original(q, rows_sample, rows_pair)

    geometry.pair_distances = counting
    return computed


def test_incremental_distances_are_exact_below_the_threshold_and_lower_bounds_above(ur10):
    """Along a random walk of the samples' configurations, with steps from 1e-4 to 0.3 rad,
    every entry is at most its exact distance, equal to it wherever that is below the
    threshold, and after the small steps most entries are not computed again."""
    geometry = CollisionGeometry(moved(ur10), OBSTACLES)
    rng = np.random.default_rng(5)
    n = 40
    sample = np.repeat(np.arange(n), geometry.n_pairs)
    pair = np.tile(np.arange(geometry.n_pairs), n)
    threshold = 0.15
    distances = IncrementalDistances(geometry, sample, pair, threshold)
    computed = counting_pair_distances(geometry)
    q = rng.uniform(-2.0, 2.0, (n, 6))
    near = 0
    for step in [0.3, 1e-4, 0.1, 1e-3, 1e-4, 0.03, 1e-4, 1e-4]:
        q = q + step * rng.standard_normal(q.shape)
        d = distances(q)
        exact = geometry.distance_values(q)[sample, pair]
        # Up to coal's GJK and EPA on the cylinder (module docstring): 1e-6 m.
        assert np.all(d <= exact + 1e-6)
        below = exact < threshold
        np.testing.assert_allclose(d[below], exact[below], rtol=0, atol=1e-6)
        near += below.sum()
    assert near > 0
    assert computed[0] == len(sample)
    assert max(computed[i] for i in (1, 4, 6, 7)) < len(sample) / 2


def test_a_clearance_check_bounds_what_it_leaves_out_and_finds_every_pair_s_minimum(ur10):
    """``bounded_distances`` along a smooth motion sampled finely (the minima fall between
    the computed samples): every entry at most its exact distance, each pair's minimum and
    where it lies those of all distances, and most entries never computed."""
    geometry = CollisionGeometry(moved(ur10), OBSTACLES)
    s = np.linspace(0.0, 1.0, 403)[:, None]
    q = A + (B - A) * (3 * s ** 2 - 2 * s ** 3) + 0.4 * np.sin(7.0 * s) * np.array(
        [1.0, -0.6, 0.8, 0.5, 0.3, -1.0])
    computed = counting_pair_distances(geometry)
    bounded = geometry.bounded_distances(q)
    exact = geometry.distance_values(q)
    assert np.all(bounded <= exact + 1e-9)
    np.testing.assert_allclose(bounded.min(axis=0), exact.min(axis=0), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(bounded.argmin(axis=0), exact.argmin(axis=0))
    between = exact.argmin(axis=0) % 8 != 0
    assert between.sum() >= geometry.n_pairs // 2, 'the minima should lie between samples'
    assert 0 < sum(computed) < exact.size / 4
    found = geometry.clearance(q)
    assert found.distance == pytest.approx(exact.min(), abs=1e-9)
    assert found.sample == np.unravel_index(exact.argmin(), exact.shape)[0]


def test_samples_are_dense_enough_for_the_velocity_limits(ur10):
    geometry = CollisionGeometry(ur10)
    n = geometry.samples_per_sector(2.0, 0.02)
    assert geometry.max_point_speed * 2.0 / (n - 1) <= 2 * 0.02
    # A point on the last link, at the joint velocity limits, is no faster than the bound.
    model, data = ur10.model, ur10.model.createData()
    rng = np.random.default_rng(3)
    for q in rng.uniform(-3.0, 3.0, (200, 6)):
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        jac = pin.getFrameJacobian(model, data, model.getFrameId('tool0'),
                                   pin.LOCAL_WORLD_ALIGNED)[:3]
        assert np.linalg.norm(jac, axis=0) @ ur10.limits.velocity <= geometry.max_point_speed


def test_a_plan_keeps_the_margin_and_is_cheap_without_it(ur10):
    problem = clearance_problem(ur10, margin=0.1)
    free = plan(dataclasses.replace(problem, options=dataclasses.replace(
        problem.options, check_collisions=False), obstacles=()))
    assert free.success and free.clearance is None
    unconstrained = check_clearance(problem, free.trajectory)
    result = plan(problem)
    assert result.success, result.message
    assert result.collision_margin_m == 0.1
    assert result.clearance.distance >= 0.1 - CLEARANCE_TOLERANCE_M
    assert unconstrained.distance < 0.1          # the margin made a difference
    assert result.cost >= free.cost * (1 - 1e-3)


def test_a_carried_object_keeps_the_margin_from_every_obstacle_it_does_not_touch(ur10):
    """A 0.6 m object below the tool and a crate where the arm's own plan sweeps it (at
    least 0.13 m from every link, the object 0.03 m into it at mid-motion): the plan that
    carries it keeps it clear. An obstacle it touches by design has no pair with it."""
    crate = obstacles_from_config([{'name': 'crate', 'box': [0.2, 0.2, 0.2],
                                    'position': [-0.175, -0.21, 0.419]}], 'obstacles')
    problem = dataclasses.replace(clearance_problem(ur10, margin=0.05),
                                  robot=carrying(ur10, length=0.6), obstacles=crate)
    arm_only = plan(dataclasses.replace(problem, robot=ur10))
    assert arm_only.success, arm_only.message
    swept = check_clearance(problem, arm_only.trajectory)
    assert swept.distance < 0.0 and swept.pair == ('payload', 'crate'), swept
    result = plan(problem)
    assert result.success, result.message
    assert result.clearance.per_pair['payload/crate'] >= 0.05 - CLEARANCE_TOLERANCE_M
    touching = CollisionGeometry(carrying(ur10, contacts=('table',)), OBSTACLES)
    assert ('payload', 'table') not in touching.names and ('payload', 'post') in touching.names
    assert ('wrist_3', 'table') in touching.names


def test_a_warm_start_that_passes_the_independent_check_is_a_result(ur10, monkeypatch):
    """A neighbouring solution that its new problem's own rows find just outside (they
    sample elsewhere) is returned when the solve finds nothing better in time; a start
    that breaks the time constraints is not."""
    problem = clearance_problem(ur10, margin=0.1)
    solved = plan(problem)
    assert solved.success, solved.message
    longer = problem.with_duration(Duration.given(1.8))
    warm = longer.layout.warm_start(solved.trajectory.reduced, solved.trajectory.durations)
    monkeypatch.setattr(TrajectoryOptimizer, 'solve',
                        lambda self, x0, deadline, **_: (None, 'time budget reached'))
    result = plan(longer, initial=warm)
    assert result.success, result.message
    assert result.trajectory.duration == pytest.approx(1.8)
    assert result.clearance.distance >= 0.1 - CLEARANCE_TOLERANCE_M
    np.testing.assert_array_equal(result.decision, warm)
    bounded = problem.with_duration(Duration.bounded(1.0, 1.6))
    within = bounded.layout.warm_start(solved.trajectory.reduced, solved.trajectory.durations)
    assert plan(bounded, initial=within).success
    beyond = within.copy()
    beyond[bounded.layout.duration[0]] = 1.8
    assert plan(bounded, initial=beyond).status.value == 'timeout'


@pytest.mark.parametrize('shortfall', [0.0, 1e-5])
def test_a_solve_returns_the_cheapest_point_it_evaluated_within_the_rows(ur10, monkeypatch,
                                                                          shortfall):
    """Cut off by its deadline, a solve returns the cheapest of every point it evaluated
    (its start included) that satisfies every row, not the last one of its run; where
    none does (here: with every row taken as violated by 10⁻⁵ more), the cheapest within
    NEAR_FEASIBLE_TOLERANCE of them, for the independent check to decide."""
    violations = TrajectoryOptimizer.violations
    monkeypatch.setattr(TrajectoryOptimizer, 'violations', lambda self, x, rows=None: (
        violations(self, x, rows)[0] + shortfall, violations(self, x, rows)[1]))
    problem = clearance_problem(ur10, margin=0.1)
    optimizer = TrajectoryOptimizer(problem)
    seen = []
    start = problem.layout.initial_guess()
    x, _ = optimizer.solve(start, time.monotonic() + 1.0, feedback=seen.append)
    feasible, near = [], []
    for point in [start] + [p.x for p in seen]:
        inequality, equality = optimizer.violations(point)
        if equality <= FEASIBILITY_TOLERANCE:
            if inequality <= FEASIBILITY_TOLERANCE:
                feasible.append(point)
            elif inequality <= NEAR_FEASIBLE_TOLERANCE:
                near.append(point)
    assert bool(feasible) == (shortfall == 0.0)
    assert feasible or near, 'no point within the rows after 1 s'
    cheapest = min(feasible or near, key=lambda point: optimizer.evaluate(point).cost)
    np.testing.assert_array_equal(x, cheapest)


def test_a_point_with_a_nan_is_never_a_solve_s_result(ur10):
    """An iterate after an overflow (NaN costs and rows, which no comparison rejects)."""
    problem = clearance_problem(ur10, margin=0.1)
    optimizer = TrajectoryOptimizer(problem)
    best = optimizer_module._Incumbent()
    for broken in (np.nan, np.inf):
        x = problem.layout.initial_guess()
        x[0] = broken
        with np.errstate(invalid='ignore', over='ignore'):
            best.offer(optimizer, x)
    assert best.x is None
    best.offer(optimizer, problem.layout.initial_guess())
    assert best.x is not None and np.all(np.isfinite(best.x))


def test_an_iterate_whose_objective_overflows_is_backtracked_from_without_a_warning(ur10):
    """SLSQP's line search may step far outside the hull rows, where T² q̈ overflows (here
    its first step is evaluated at such a point): the run goes on from it without a
    RuntimeWarning (one escaped to the console of every worker) and ends at a finite
    point within the rows."""
    problem = clearance_problem(ur10, margin=0.1)
    optimizer = TrajectoryOptimizer(problem)
    start = problem.layout.initial_guess()
    evaluate, wild = optimizer.evaluate, []

    def overflowing(x):
        if not wild and not np.array_equal(x, start):
            wild.append(evaluate(x * 1e150).cost)
            return optimizer._cache
        return evaluate(x)
    optimizer.evaluate = overflowing
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        x, reason = optimizer.solve(start, time.monotonic() + 2.0)
    assert wild and not np.isfinite(wild[0]) and 'solver failure' not in reason, reason
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], \
        [str(w.message) for w in caught]
    assert np.all(np.isfinite(x))
    assert optimizer.violations(x)[0] <= NEAR_FEASIBLE_TOLERANCE


def test_a_waypoint_closer_than_the_margin_is_infeasible(ur10):
    result = plan(clearance_problem(ur10, margin=0.15))
    assert result.status.value == 'infeasible'
    assert 'waypoints[0].position' in result.message and 'margin 0.15 m' in result.message


def test_two_robots_distance_in_the_world_frame(ur10):
    cell = load_cell('pick_and_place')
    r1, r2 = cell.robots[0].robot, cell.robots[1].robot
    q1 = np.tile(cell.robots[0].home, (3, 1))
    q2 = np.tile(cell.robots[1].home, (3, 1))
    q2[1, 0] += np.pi           # robot 2 turns its arm toward robot 1
    far = min_distance_between(r1, q1[:1], r2, q2[:1])
    near = min_distance_between(r1, q1, r2, q2)
    assert near.sample == 1 and near.distance < far.distance
    swapped = min_distance_between(r2, q2, r1, q1)
    assert swapped.distance == pytest.approx(near.distance, abs=1e-9)
    np.testing.assert_allclose(np.linalg.norm(near.point1 - near.point2), abs(near.distance),
                               atol=1e-9)
    with pytest.raises(InvalidRequestError, match='samples_b'):
        min_distance_between(r1, q1, r2, q2[:2])
    with pytest.raises(InvalidRequestError, match='robot_b'):
        min_distance_between(r1, q1, r2.with_collision(None), q2)


def test_the_cell_gives_each_robot_the_object_s_capsule_on_its_tool(tmp_path):
    data = yaml.safe_load(SMALL_CELL.read_text())
    data['obstacles'] = [{'name': 'belt', 'box': [6.0, 0.4, 0.1], 'position': [1.3, 0.0, 0.05]},
                         {'name': 'fence', 'box': [0.1, 3.0, 1.0], 'position': [-1.5, 0.7, 0.5]}]
    data['object']['collision'] = {'a': [0, 0, 0.09], 'b': [0, 0, 0.11], 'radius': 0.09,
                                   'touches': ['belt']}
    path = tmp_path / 'cell.yaml'
    path.write_text(yaml.safe_dump(data))
    for r in load_cell(path).robots:
        model = r.robot.collision
        assert model.payload.link == r.robot.tool_frame and model.payload_contacts == ('belt',)
        names = CollisionGeometry(r.robot).names
        assert ('payload', 'fence') in names and ('payload', 'belt') not in names
    for collision, key in (({'a': [0, 0, 0], 'b': [0, 0, 0.1]}, 'object.collision'),
                           ({'a': [0, 0, 0], 'b': [0, 0, 0.1], 'radius': -1.0},
                            'object.collision.radius'),
                           ({'a': [0, 0, 0], 'b': [0, 0, 0.1], 'radius': 0.1,
                             'touches': ['conveyor']}, 'object.collision.touches')):
        data['object']['collision'] = collision
        path.write_text(yaml.safe_dump(data))
        with pytest.raises(ConfigError, match=key):
            load_cell(path)


def test_the_cell_gives_each_robot_the_obstacles_it_does_not_ignore():
    cell = load_cell('pick_and_place')
    names = [[o.name for o in r.robot.collision.obstacles] for r in cell.robots]
    assert names == [['conveyor_in', 'conveyor_out', 'robot2_base'],
                     ['conveyor_in', 'conveyor_out', 'robot1_base']]
    for r in cell.robots:        # the rest poses keep the margin
        geometry = CollisionGeometry(r.robot)
        for q in (r.home, r.place_configuration):
            assert geometry.distance_values(q[None]).min() > 0.02


@pytest.mark.parametrize('section, key', [
    ({'capsules': []}, 'collision.capsules'),
    ({'capsules': [{'name': 'x', 'link': 'nowhere', 'a': [0, 0, 0], 'b': [0, 0, 1],
                    'radius': 0.1}]}, 'collision.capsules[0].link'),
    ({'capsules': [{'name': 'x', 'link': 'base_link', 'a': [0, 0], 'b': [0, 0, 1],
                    'radius': 0.1}]}, 'collision.capsules[0].a'),
    ({'capsules': [{'name': 'x', 'link': 'base_link', 'a': [0, 0, 0], 'b': [0, 0, 1],
                    'radius': 0}]}, 'collision.capsules[0].radius'),
    ({'capsules': [{'name': 'x', 'link': 'base_link', 'a': [0, 0, 0], 'b': [0, 0, 1],
                    'radius': 0.1}], 'exclude_pairs': [['x', 'y']]},
     'collision.exclude_pairs[0]'),
])
def test_a_bad_collision_section_names_the_key(ur10, section, key):
    with pytest.raises(ConfigError, match=key.replace('[', r'\[').replace(']', r'\]')):
        collision_model_from_config(section, ur10.model, 'ur10.yaml')


@pytest.mark.parametrize('entry, key', [
    ({'name': 'a', 'position': [0, 0, 0]}, r'obstacles\[0\]'),
    ({'name': 'a', 'position': [0, 0, 0], 'box': [1, 1, -1]}, r'obstacles\[0\].box'),
    ({'name': 'a', 'position': [0, 0], 'box': [1, 1, 1]}, r'obstacles\[0\].position'),
    ({'name': 'a', 'position': [0, 0, 0], 'cylinder': {'radius': 1}}, r'obstacles\[0\].cylinder'),
])
def test_a_bad_obstacle_names_the_key(entry, key):
    with pytest.raises(ConfigError, match=key):
        obstacles_from_config([entry], 'obstacles')


def test_bad_options_and_obstacles_without_a_model_are_refused(ur10):
    with pytest.raises(InvalidRequestError, match='options.collision_margin_m'):
        SolverOptions(collision_margin_m=0.0)
    with pytest.raises(InvalidRequestError, match='obstacles'):
        TrajectoryProblem(ur10.with_collision(None), (Waypoint(A), Waypoint(B)),
                          obstacles=OBSTACLES)


def test_a_clearance_row_bounds_the_minimum_of_its_window(ur10):
    """Each row's soft minimum lies in [min − σ ln W, min] of its samples' distances, and
    every pair's uniform samples are covered by its rows."""
    problem = clearance_problem(ur10)
    optimizer = TrajectoryOptimizer(problem)
    x = optimizer.layout.initial_guess()
    z, _, _ = optimizer.layout.sector_state(x, 0)
    value, _ = optimizer._collision_rows(0, z, np.zeros(0, int))
    windows = optimizer._collision_index[0]
    d = optimizer.collision.distance_values(optimizer._collision_basis[0] @ z)
    soft = problem.options.collision_margin_m - value * COLLISION_ROW_SCALE_M
    for r in range(windows.n_rows):
        members = windows.row == r
        true_min = d[windows.sample[members], windows.pair[members]].min()
        assert true_min - COLLISION_SOFTMIN_M * np.log(members.sum()) - 1e-12 <= soft[r]
        assert soft[r] <= true_min + 1e-12
    n, _ = optimizer.collision_points[0]
    for p, stride in enumerate(optimizer.collision.strides):
        covered = set(windows.sample[windows.pair == p])
        assert covered == set(range(0, n, stride)) | {n - 1}
    assert windows.n_rows < len(windows.sample) / 4     # fewer rows than samples
