"""The cost model C*(T) (thesis 4.3.3): fit, build sequence, task keys, envelope slopes."""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from energy_planner.errors import InfeasibleError
from energy_planner.geometry import BOX, Obstacle
from energy_planner.robot import Payload
from energy_planner.scheduling import build
from energy_planner.scheduling.build import LocalSolver, Solve, SolveFailed, build_cost_model
from energy_planner.scheduling.cost_model import CostModel, CostSample, ModelForm, fit
from energy_planner.scheduling.task import cache_key, task_hash
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import plan
from energy_planner.trajectory.problem import Duration, SolverOptions, TrajectoryProblem, Waypoint
from energy_planner.trajectory.sensitivity import duration_slope
from energy_planner.trajectory.solver_process import SolverPool

A = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
B = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
SMALL = SolverOptions(interior_control_points=3, quadrature_points=12)


@pytest.mark.parametrize('form', list(ModelForm))
@pytest.mark.parametrize('weight', [0.05, 0.5, 1.0])
def test_fit_recovers_a_curve_of_its_own_form(form, weight):
    rng = np.random.default_rng(4)
    truth = rng.uniform(0.5, 5.0, len(form.powers))
    times = np.array([1.1, 1.6, 2.6, 3.6])
    samples = [CostSample(t, (form.basis(t) @ truth)[0], (form.basis_derivative(t) @ truth)[0])
               for t in times]
    model = fit(form, samples, value_weight=weight)
    assert model.max_relative_error < 1e-9
    if weight == 1.0 and len(truth) > len(times):
        return          # values alone leave five coefficients underdetermined
    np.testing.assert_allclose(model.coefficients, truth, rtol=1e-6)
    grid = np.linspace(1.1, 3.6, 50)
    np.testing.assert_allclose(model(grid), form.basis(grid) @ truth, rtol=1e-7)
    np.testing.assert_allclose(model.slope(grid), form.basis_derivative(grid) @ truth,
                               rtol=1e-6)


def test_basis_derivative_is_the_derivative_of_the_basis():
    for form in ModelForm:
        t, h = np.array([0.7, 1.3, 4.0]), 1e-6
        numeric = (form.basis(t + h) - form.basis(t - h)) / (2 * h)
        np.testing.assert_allclose(form.basis_derivative(t), numeric, rtol=1e-7)


def test_model_serializes_losslessly():
    samples = (CostSample(1.0, 5.0, -2.0), CostSample(2.0, 4.0, 0.0), CostSample(3.0, 4.5, 1.0))
    model = fit(ModelForm.EFFORT, samples)
    back = CostModel.from_dict(json.loads(json.dumps(model.to_dict())))
    np.testing.assert_array_equal(back.coefficients, model.coefficients)
    assert back.samples == model.samples and back.form is model.form
    grid = np.linspace(0.5, 3.5, 31)
    np.testing.assert_array_equal(back(grid), model(grid))
    assert (back.t_min_s, back.t_opt_s, back.t_max_s) == (1.0, 2.0, 3.0)


class CurveSolver:
    """A TaskSolver on a known convex C*(T) = 8/T³ + 2T with minimum time 1."""

    t_min = 1.0

    def __init__(self):
        self.calls = []

    def cost(self, t):
        return 8.0 / t ** 3 + 2.0 * t

    def slope(self, t):
        return -24.0 / t ** 4 + 2.0

    def minimum_time(self, problem):
        self.calls.append(('minimum_time', None))
        return Solve(self.t_min, self.t_min, float('nan'), (self.t_min,), 'fastest')

    def free_time(self, problem, warm=None):
        self.calls.append(('free_time', None))
        t = 12.0 ** 0.25                      # where the slope vanishes
        return Solve(t, self.cost(t), float('nan'), (t,), 'free')

    def at_duration(self, problem, t, warm):
        self.calls.append(('at_duration', t, warm.warm_start))
        return Solve(t, self.cost(t), self.slope(t), (t,), f'at {t:.3f}')


def test_build_samples_the_four_times_with_continuation_and_between(ur10):
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    solver = CurveSolver()
    stages = []
    model = build_cost_model(problem, solver, progress=stages.append)
    t1, t2 = 1.0 + build.T1_MARGIN, 12.0 ** 0.25
    four = [t1, t2, 2.0 * t2, 3.0 * t2]
    times = [s.time_s for s in model.samples]
    np.testing.assert_allclose(times, four + [(a + b) / 2 for a, b in zip(four, four[1:])])
    assert [p.stage for p in stages] == [1, 2, 3, 4] + [build.INTERMEDIATE_STAGE] * 3
    np.testing.assert_allclose([p.fraction for p in stages], np.arange(1, 8) / 7)
    assert model.samples[1].slope == 0.0                    # interior free-time optimum
    # T1 continues from the time-optimal solve, T3 from T2, T4 from T3; each sample
    # between from the earlier of its neighbours.
    warm = [c[2] for c in solver.calls if c[0] == 'at_duration']
    assert warm == ['fastest', 'free', f'at {2 * t2:.3f}', f'at {t1:.3f}', 'free',
                    f'at {2 * t2:.3f}']
    grid = np.linspace(times[0], times[-1], 40)
    np.testing.assert_allclose(model(grid), solver.cost(grid), rtol=0.03)
    assert model.form is ModelForm.EFFORT


def test_model_meets_every_sample_and_follows_a_curve_its_form_cannot(ur10):
    """C*(T) with a bump between T2 and T3 (θ* changing with T): the form alone misses
    it; the interpolated residuals pass through every sample, overshoot neither
    neighbour, and the sample between brings the model to the bump."""
    class Bumped(CurveSolver):
        def cost(self, t):
            return super().cost(t) + 1.5 * np.exp(-((t - 2.8) / 0.5) ** 2)

        def slope(self, t):
            return super().slope(t) - 3.0 * (t - 2.8) / 0.5 ** 2 * \
                np.exp(-((t - 2.8) / 0.5) ** 2)

    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    solver = Bumped()
    model = build_cost_model(problem, solver)
    times = np.array([s.time_s for s in model.samples])
    np.testing.assert_allclose(model(times), [s.cost for s in model.samples], rtol=1e-12)
    assert model.max_relative_error > 0.03                  # the form alone is off
    grid = np.linspace(times.min(), times.max(), 200)
    form_alone = model.form.basis(grid) @ model.coefficients
    truth = solver.cost(grid)
    assert np.max(np.abs(model(grid) - truth) / truth) < \
        0.5 * np.max(np.abs(form_alone - truth) / truth)
    # The residual moves monotonically between neighbouring samples where they do.
    order = np.argsort(times)
    residual = np.array([s.cost for s in model.samples])[order] - \
        model.form.basis(times[order]) @ model.coefficients
    for (a, b), (ra, rb) in zip(zip(times[order], times[order][1:]),
                                zip(residual, residual[1:])):
        inner = np.linspace(a, b, 30)
        r = model(inner) - model.form.basis(inner) @ model.coefficients
        assert r.min() >= min(ra, rb) - 1e-9 and r.max() <= max(ra, rb) + 1e-9
    # The slope is the derivative of the model, across sample times too.
    h = 1e-6
    probe = np.linspace(times.min() + 0.01, times.max() - 0.01, 37)
    np.testing.assert_allclose(model.slope(probe), (model(probe + h) - model(probe - h)) / (2 * h),
                               rtol=1e-5, atol=1e-6)


def test_a_sample_dearer_than_both_neighbours_is_solved_again_from_the_later(ur10):
    t3 = 2.0 * 12.0 ** 0.25

    class StuckAtT3(CurveSolver):
        """Continued from an earlier time, T3 ends in a local minimum 50% dearer."""

        def at_duration(self, problem, t, warm):
            solve = super().at_duration(problem, t, warm)
            if abs(t - t3) < 1e-9 and warm.duration_s < t:
                return dataclasses.replace(solve, cost=1.5 * solve.cost)
            return solve

    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    solver = StuckAtT3()
    model = build_cost_model(problem, solver)
    assert model.samples[2].time_s == pytest.approx(t3)
    assert model.samples[2].cost == pytest.approx(solver.cost(t3))
    later = f'at {(t3 + 1.5 * t3) / 2:.3f}'                 # the sample between T3 and T4
    assert solver.calls[-1] == ('at_duration', t3, later)
    # No other sample was solved again: the true curve has no bump.
    assert len([c for c in solver.calls if c[0] == 'at_duration']) == 3 + 3 + 1


def test_a_repair_that_leaves_a_neighbour_a_spike_repairs_that_too(ur10):
    t2 = 12.0 ** 0.25
    t3, between = 2.0 * t2, 1.5 * t2
    stuck = {t3: 1.5, between: 1.3}         # dearer when continued from an earlier time

    class Stuck(CurveSolver):
        def at_duration(self, problem, t, warm):
            solve = super().at_duration(problem, t, warm)
            factor = next((f for at, f in stuck.items() if abs(t - at) < 1e-9), 1.0)
            if warm.duration_s < t:
                return dataclasses.replace(solve, cost=factor * solve.cost)
            return solve

    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    solver = Stuck()
    model = build_cost_model(problem, solver)
    # Between T2 and T3 the sample is no spike until T3 is repaired; then it is, and is
    # repaired from the new T3.
    costs = {round(s.time_s, 9): s.cost for s in model.samples}
    for t in (t3, between):
        assert costs[round(t, 9)] == pytest.approx(solver.cost(t))
    assert [c[1] for c in solver.calls[-2:]] == pytest.approx([t3, between])


@pytest.mark.parametrize('count', [0, 1, 2])
def test_fewer_samples_between_take_the_widest_gaps(ur10, count):
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    stages = []
    model = build_cost_model(problem, CurveSolver(), intermediate_samples=count,
                             progress=stages.append)
    t2 = 12.0 ** 0.25
    # The gaps T2–T3 and T3–T4 (both T2 wide) before T1–T2 (T2 − T1), in time order.
    between = [s.time_s for s in model.samples][4:]
    assert len(between) == count and between == sorted(between)
    assert all(min(abs(t - m) for m in (1.5 * t2, 2.5 * t2)) < 1e-9 for t in between)
    assert stages[-1].fraction == pytest.approx(1.0)
    with pytest.raises(ValueError, match='intermediate_samples'):
        build_cost_model(problem, CurveSolver(), intermediate_samples=4)


def test_an_intermediate_solve_that_fails_is_left_out(ur10):
    class FailingBetween(CurveSolver):
        def at_duration(self, problem, t, warm):
            if len([c for c in self.calls if c[0] == 'at_duration']) == 4:
                self.calls.append(('at_duration', t, warm.warm_start))
                raise SolveFailed(f'duration {t:.4g} s: timeout: no')
            return super().at_duration(problem, t, warm)

    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    model = build_cost_model(problem, FailingBetween())
    assert len(model.samples) == 6                          # the four and two between


def test_a_free_time_optimum_at_the_minimum_time_gets_its_slope_computed(ur10):
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    solver = CurveSolver()
    solver.free_time = lambda p, warm=None: Solve(1.0, solver.cost(1.0), float('nan'), (1.0,),
                                                  'free')
    model = build_cost_model(problem, solver)
    assert model.samples[1].slope == pytest.approx(solver.slope(1.0))


def test_build_errors_name_the_cause(ur10):
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    with pytest.raises(InfeasibleError, match='t_max_s.*least-energy'):
        build_cost_model(problem, CurveSolver(), t_max_s=1.2)
    # Below the minimum time it is refused after the time-optimal solve, the only one.
    solver = CurveSolver()
    with pytest.raises(InfeasibleError, match='t_max_s.*minimum execution time'):
        build_cost_model(problem, solver, t_max_s=0.5)
    assert solver.calls == [('minimum_time', None)]

    class Failing(CurveSolver):
        def free_time(self, problem, warm=None):
            raise SolveFailed('free time (T2): infeasible: no')
    with pytest.raises(SolveFailed, match='free time'):
        build_cost_model(problem, Failing())
    with pytest.raises(ValueError):
        build_cost_model(dataclasses.replace(problem, objective=Objective.TIME,
                                             duration=Duration.free()), CurveSolver())


def test_task_keys_ignore_duration_and_noise_but_not_the_task(ur10):
    base = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), duration=Duration.given(2.0))
    noisy = TrajectoryProblem(ur10, (Waypoint(A + 1e-12), Waypoint(B - 1e-12)),
                              duration=Duration.free())
    assert cache_key(base) == cache_key(noisy) and task_hash(base) == task_hash(noisy)
    moved = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B + 1e-6)))
    loaded = TrajectoryProblem(ur10.with_payload(Payload(2.0)), (Waypoint(A), Waypoint(B)))
    lossy = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.ENERGY_LOSS)
    finer = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    unchecked = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)),
                                  options=SolverOptions(check_collisions=False))
    wider = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)),
                              options=SolverOptions(collision_margin_m=0.05))
    walled = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), obstacles=(
        Obstacle('wall', BOX, pin.SE3(np.eye(3), np.array([1.5, 0.0, 0.5])), (0.1, 2.0, 1.0)),))
    variants = (base, moved, loaded, lossy, finer, unchecked, wider, walled)
    assert len({cache_key(p) for p in variants}) == len(variants)
    assert task_hash(finer) == task_hash(base)               # solver settings: key only
    assert task_hash(unchecked) == task_hash(wider) == task_hash(base) != task_hash(walled)
    # Without a model the collision options do not shape the costs.
    bare = ur10.with_collision(None)
    keys = {cache_key(TrajectoryProblem(bare, (Waypoint(A), Waypoint(B)), options=options))
            for options in (SolverOptions(), SolverOptions(check_collisions=False),
                            SolverOptions(collision_margin_m=0.05))}
    assert len(keys) == 1


@pytest.mark.parametrize('objective, duration', [(Objective.EFFORT, 2.0),
                                                 (Objective.ENERGY_LOSS, 1.8)])
def test_envelope_slope_matches_warm_started_differences(ur10, objective, duration):
    # Converged solves (under a 10 s budget a loaded machine may stop one early).
    options = dataclasses.replace(SMALL, time_budget_s=120.0)

    def solve(t, initial=None):
        problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), objective,
                                    Duration.given(t), options)
        start = None if initial is None else [problem.layout.warm_start(
            initial.trajectory.reduced, initial.trajectory.durations)]
        return problem, plan(problem, initial=start)
    problem, result = solve(duration)
    assert result.success, result.message
    sensitivity = duration_slope(problem, result.decision)
    h = 0.01
    _, up = solve(duration + h, result)
    _, down = solve(duration - h, result)
    numeric = (up.cost - down.cost) / (2 * h)
    # The reported costs are exact; the slope is of the optimizer's (smoothed) objective.
    assert sensitivity.slope == pytest.approx(numeric, rel=0.05, abs=0.02 * abs(result.cost))
    assert sensitivity.residual < 1e-2


def test_local_build_on_a_real_task(ur10):
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.ENERGY_LOSS,
                                options=SMALL)
    model = build_cost_model(problem, LocalSolver())
    assert model.form is ModelForm.ENERGY_LOSS and len(model.coefficients) == 5
    costs = [s.cost for s in model.samples]
    assert costs[1] == min(costs[:4])           # T2 of the four; one between may be cheaper
    assert model.t_opt_s == model.samples[int(np.argmin(costs))].time_s
    assert model.t_min_s < model.t_opt_s < model.t_max_s
    times = [s.time_s for s in model.samples]
    np.testing.assert_allclose(model(times), costs, rtol=1e-12)
    assert model.max_relative_error < 0.1
    # On two solver processes (a sample's starts at once) the build is the same.
    with SolverPool(2) as pool:
        there = build_cost_model(problem, LocalSolver(pool=pool))
    np.testing.assert_array_equal([dataclasses.astuple(s) for s in there.samples],
                                  [dataclasses.astuple(s) for s in model.samples])
    np.testing.assert_array_equal(there.coefficients, model.coefficients)


def test_a_build_whose_plans_refine_has_the_minimum_time_of_their_first_rung(ur10):
    """Refined to k = 4, the minimum time is shorter than at k = 2, where a refined plan
    begins and, at 1.01 of that time, finds no trajectory (the build failed so). Its
    T_min is the first rung's, and refinement lowers the samples below the same build's
    unrefined C*."""
    coarse = dataclasses.replace(SMALL, interior_control_points=2)
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), Objective.ENERGY_LOSS,
                                options=dataclasses.replace(coarse,
                                                            max_interior_control_points=4))
    refined = build_cost_model(problem, LocalSolver())
    unrefined = build_cost_model(dataclasses.replace(problem, options=coarse), LocalSolver())
    assert refined.t_min_s == unrefined.t_min_s
    assert all(np.isfinite(s.slope) for s in refined.samples)
    assert refined.samples[0].cost < unrefined(refined.samples[0].time_s) * (1 - 0.05)
    assert min(s.cost for s in refined.samples) < min(s.cost for s in unrefined.samples)


def test_cli_builds_sweeps_and_caches(tmp_path):
    command = [sys.executable, '-m', 'energy_planner.cli', 'cost-model', 'reference', '--id',
               'P1-effort-fixed', '--control-points', '3', '--quadrature-points', '12',
               '--sweep', '4', '--cache', str(tmp_path / 'c.sqlite'),
               '--plot', str(tmp_path / 'c.png')]
    first = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    assert 'C*(T) =' in first.stdout and 'largest relative error over the sweep' in first.stdout
    assert (tmp_path / 'c.png').stat().st_size > 10_000
    again = subprocess.run(command[:-2], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and 'from cache' in again.stdout


def test_a_local_free_time_minimum_is_continued_from_a_cheaper_sample(ur10):
    """A free-time solve stuck at T = 1.2 (a local minimum) is redone from the cheaper T3."""
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), options=SMALL)
    solver = CurveSolver()
    t_true = 12.0 ** 0.25

    def free_time(problem, warm=None):
        stuck = not any(c[0] == 'free_time' for c in solver.calls)    # the first solve
        solver.calls.append(('free_time', warm))
        t = 1.2 if stuck else t_true
        return Solve(t, solver.cost(t) + (5.0 if stuck else 0.0), float('nan'), (t,), 'free')
    solver.free_time = free_time
    model = build_cost_model(problem, solver)
    first, second = [c[1] for c in solver.calls if c[0] == 'free_time']
    assert first.duration_s == pytest.approx(model.samples[0].time_s)   # from T1
    assert second.duration_s > 1.2                    # and then from the cheaper sample
    assert model.samples[1].time_s == pytest.approx(t_true)
    assert model.samples[3].time_s == pytest.approx(3.0 * t_true)


def test_a_shared_bus_t1_above_the_per_joint_optimum_is_solved_again_from_it(ur10):
    """On the shared bus every trajectory costs at most its per-joint energy loss: a T1
    dearer than the per-joint optimum at T1 (here 50% dearer, continued from the
    time-optimal solve) is on a dearer branch and is solved again from that optimum."""
    t1 = 1.0 + build.T1_MARGIN

    class DearFromTheFastest(CurveSolver):
        def at_duration(self, problem, t, warm):
            self.calls.append(('objective', problem.objective))
            solve = super().at_duration(problem, t, warm)
            if warm.warm_start == 'fastest' and \
                    problem.objective is Objective.ENERGY_LOSS_SHARED_BUS:
                return dataclasses.replace(solve, cost=1.5 * solve.cost)
            return solve

    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)),
                                Objective.ENERGY_LOSS_SHARED_BUS, options=SMALL)
    solver = DearFromTheFastest()
    model = build_cost_model(problem, solver)
    assert solver.calls[1:7] == [
        ('objective', Objective.ENERGY_LOSS_SHARED_BUS), ('at_duration', t1, 'fastest'),
        ('objective', Objective.ENERGY_LOSS), ('at_duration', t1, 'fastest'),
        ('objective', Objective.ENERGY_LOSS_SHARED_BUS), ('at_duration', t1, f'at {t1:.3f}')]
    assert model.samples[0].cost == pytest.approx(solver.cost(t1))


@pytest.mark.parametrize('objective, solves', [(Objective.ENERGY_LOSS_SHARED_BUS, 2),
                                                (Objective.ENERGY_LOSS, 1)])
def test_a_t1_within_the_bound_is_kept(ur10, objective, solves):
    problem = TrajectoryProblem(ur10, (Waypoint(A), Waypoint(B)), objective, options=SMALL)
    solver = CurveSolver()
    build_cost_model(problem, solver)
    t1 = 1.0 + build.T1_MARGIN
    assert solver.calls[1] == ('at_duration', t1, 'fastest')
    assert [c for c in solver.calls if c[0] == 'at_duration' and c[1] == t1] == \
        [('at_duration', t1, 'fastest')] * solves


def test_the_model_stays_at_or_above_a_stationary_cheapest_sample():
    """Samples of a curve with a plateau beyond its optimum T₂ = 2 s (slope zero there,
    as the build gives the free-time optimum): the fitted form dips below C*(T₂) between
    T₂ and the next sample; the model does not, and its slope is zero where it is held.
    The same samples with a slope at T₂ (no stationary point) are left as they are."""
    times = np.array([1.0, 2.0, 4.0, 6.0, 8.0])
    costs = np.array([30.0, 10.0, 10.5, 16.0, 22.0])
    slopes = np.array([-60.0, 0.0, 1.0, 3.0, 3.0])
    samples = [CostSample(*s) for s in zip(times, costs, slopes)]
    model = fit(ModelForm.EFFORT, samples)
    grid = np.linspace(1.0, 8.0, 400)
    unclamped = ModelForm.EFFORT.basis(grid) @ model.coefficients + model._residual(grid)
    assert unclamped.min() < 10.0 - 0.1, 'the form should dip below C*(T2) here'
    assert model(grid).min() == pytest.approx(10.0)
    held = unclamped < 10.0
    np.testing.assert_array_equal(model.slope(grid)[held], 0.0)
    np.testing.assert_allclose(model(times), costs, rtol=1e-12)
    sloped = fit(ModelForm.EFFORT, [CostSample(t, c, 0.5 if t == 2.0 else s)
                                    for t, c, s in zip(times, costs, slopes)])
    assert sloped(grid).min() < 10.0
