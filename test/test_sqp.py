"""The SQP (``trajectory.sqp``) and its QP subproblem (``trajectory.qp``) on problems whose
solutions are known in closed form, and the solver choice of ``SolverOptions``."""
import dataclasses

import numpy as np
import pytest

from energy_planner.errors import InvalidRequestError
from energy_planner.problem_file import load_problem_file
from energy_planner.resources import config_file
from energy_planner.trajectory import qp, sqp
from energy_planner.trajectory.objective import Objective
from energy_planner.trajectory.optimizer import plan
from energy_planner.trajectory.problem import Duration, SolverOptions, TrajectoryProblem, Waypoint
from energy_planner.trajectory.result import Status


@dataclasses.dataclass
class Nlp:
    """minimize Σ w_i (x_i − a_i)² (+ Rosenbrock's term if ``banana``) subject to
    ‖x‖² ≤ r², Σ x = s (if ``equality``), −2 ≤ x ≤ 2; ``curvature`` gives the exact
    Hessian of the squares (none for Rosenbrock's term, which the SQP must learn)."""

    target: np.ndarray
    weights: np.ndarray
    radius: float
    equality: float | None = None
    banana: bool = False

    def __post_init__(self):
        self.size = len(self.target)
        self.lower, self.upper = np.full(self.size, -2.0), np.full(self.size, 2.0)
        self.a_eq = np.ones((1, self.size)) if self.equality is not None else \
            np.zeros((0, self.size))
        self.b_eq = np.array([self.equality]) if self.equality is not None else np.zeros(0)

    def values(self, x):
        f = float(self.weights @ (x - self.target) ** 2)
        if self.banana:
            f += 100.0 * (x[1] - x[0] ** 2) ** 2
        return f, np.array([x @ x - self.radius ** 2])

    def derivatives(self, x, rows):
        g = 2.0 * self.weights * (x - self.target)
        if self.banana:
            r = x[1] - x[0] ** 2
            g[0] += -400.0 * r * x[0]
            g[1] += 200.0 * r
        return g, (2.0 * x[None, :])[rows]

    def curvature(self, x):
        return np.diag(2.0 * self.weights)


def test_the_projection_onto_a_disc_is_found_with_its_multiplier():
    """min ‖x − a‖² s.t. ‖x‖ ≤ 1 with ‖a‖ = 2: x* = a/2, and the KKT point says λ = 1."""
    a = np.array([1.2, -1.6])
    nlp = Nlp(a, np.ones(2), 1.0)
    result = sqp.minimize(nlp, np.zeros(2))
    assert result.converged and result.termination == 'converged'
    np.testing.assert_allclose(result.x, a / 2.0, atol=1e-6)
    assert result.violation <= 1e-7
    # Newton's method on the exact Hessian: a few iterations, not tens.
    assert result.iterations <= 10


def test_an_equality_and_an_inactive_row_are_both_honoured():
    """min Σ w (x − a)² s.t. Σ x = 1 with the disc row inactive: x = a − μ/(2w)."""
    a, w = np.array([0.3, 0.1, 0.2]), np.array([1.0, 2.0, 4.0])
    nlp = Nlp(a, w, 10.0, equality=1.0)
    result = sqp.minimize(nlp, np.zeros(3))
    mu = 2.0 * (a.sum() - 1.0) / np.sum(1.0 / w)
    np.testing.assert_allclose(result.x, a - mu / (2.0 * w), atol=1e-7)
    assert result.converged


def test_the_quasi_newton_model_learns_curvature_the_caller_does_not_know():
    """Rosenbrock's valley inside a disc of radius √2 around its minimum at (1, 1); the
    exact curvature given covers only the weak squares."""
    nlp = Nlp(np.array([1.0, 1.0]), np.full(2, 1e-3), np.sqrt(2.0) + 1e-3, banana=True)
    result = sqp.minimize(nlp, np.array([-1.2, 1.0]),
                          sqp.Options(tolerance=1e-10, max_iterations=300))
    assert result.converged
    np.testing.assert_allclose(result.x, [1.0, 1.0], atol=1e-4)


def test_an_infeasible_start_becomes_feasible():
    """From outside the disc, where the linearization at the start admits a step."""
    nlp = Nlp(np.array([0.1, 0.1]), np.ones(2), 0.5)
    result = sqp.minimize(nlp, np.array([1.9, -1.9]))
    assert result.converged and result.violation <= 1e-7
    np.testing.assert_allclose(result.x, [0.1, 0.1], atol=1e-6)


@pytest.mark.parametrize('max_step', [0.05, 0.2])
def test_an_infeasible_start_without_a_feasible_step_in_its_bound_becomes_feasible(max_step):
    """From far outside the disc with a short step bound, the first subproblems are
    elastic and every step towards the disc raises f: the merit's penalty must grow
    enough for such steps to be descent steps of φ_ν."""
    nlp = Nlp(np.array([1.2, -1.6]), np.ones(2), 0.5)
    result = sqp.minimize(nlp, np.array([1.9, -1.9]), sqp.Options(max_step=max_step))
    assert result.converged and result.violation <= 1e-7
    np.testing.assert_allclose(result.x, [0.3, -0.4], atol=1e-6)


def test_the_same_inputs_give_the_same_iterates_to_the_bit():
    nlp = Nlp(np.array([1.0, 1.0]), np.full(2, 1e-3), 1.0, banana=True)
    first = sqp.minimize(nlp, np.array([-1.2, 1.0]))
    again = sqp.minimize(nlp, np.array([-1.2, 1.0]))
    assert first.iterations == again.iterations
    assert np.array_equal(first.x, again.x) and first.history == again.history


def test_a_callback_stops_and_a_past_deadline_ends_the_iteration():
    nlp = Nlp(np.array([1.0, 1.0]), np.full(2, 1e-3), 1.0, banana=True)
    calls = []

    def stop_at_the_third(point):
        calls.append(point.x.copy())
        if len(calls) == 3:
            raise sqp.Stopped()

    stopped = sqp.minimize(nlp, np.array([-1.2, 1.0]), callback=stop_at_the_third)
    assert stopped.termination == 'stopped' and not stopped.converged and len(calls) == 3
    late = sqp.minimize(nlp, np.array([-1.2, 1.0]), deadline=-np.inf)
    assert late.termination == 'time budget reached' and late.iterations == 0


def random_subproblem(rng, n, m, depth):
    """B ≻ 0, g, ∇c, c (every row holding, by up to ``depth``) and A_eq (one row) of a
    random QP subproblem in n variables with m rows."""
    root = rng.standard_normal((n, n))
    hessian = root @ root.T + np.eye(n)
    gradient = rng.standard_normal(n)
    jacobian = rng.standard_normal((m, n))
    c = -np.abs(rng.standard_normal(m)) * depth
    return hessian, gradient, jacobian, c, rng.standard_normal((1, n))


def test_the_subproblem_multipliers_satisfy_stationarity_and_rows_left_out_have_none():
    n, m = 6, 12
    hessian, gradient, jacobian, c, a_eq = random_subproblem(np.random.default_rng(3), n, m,
                                                             0.1)
    b_eq = np.array([0.2])
    x = np.zeros(n)
    sub = qp.Subproblem(n, np.full(n, -1.0), np.full(n, 1.0), a_eq, b_eq)
    rows = np.arange(m) % 3 != 0
    step = sub.solve(hessian, gradient, c, jacobian[rows], x, rows)
    residual = (hessian @ step.d + gradient + jacobian.T @ step.multipliers +
                a_eq.T @ step.equality_multipliers + step.bound_multipliers)
    np.testing.assert_allclose(residual, 0.0, atol=1e-6)
    assert np.all(step.multipliers[~rows] == 0.0) and np.all(step.multipliers >= -1e-12)
    assert np.all(c[rows] + jacobian[rows] @ step.d <= 1e-7)
    np.testing.assert_allclose(a_eq @ step.d, b_eq, atol=1e-9)
    # Warm-started from that active set, the same subproblem has the same solution.
    again = sub.solve(hessian, gradient, c, jacobian[rows], x, rows)
    np.testing.assert_allclose(again.d, step.d, atol=1e-9)


def test_a_correction_is_the_subproblem_solved_anew_with_the_rows_new_values():
    """``correct`` reuses the last solve's factorization and changes only the rows'
    bounds: its step is that of a fresh solve of the same subproblem with the new values
    (here moving rows on and off their limits), and after an elastic solve it has none."""
    rng = np.random.default_rng(5)
    n, m = 8, 14
    hessian, gradient, jacobian, c, a_eq = random_subproblem(rng, n, m, 0.05)
    b_eq = np.array([0.1])
    x = np.zeros(n)
    rows = np.arange(m) % 4 != 1
    bounds = (np.full(n, -1.0), np.full(n, 1.0), a_eq, b_eq)
    sub = qp.Subproblem(n, *bounds)
    sub.solve(hessian, gradient, c, jacobian[rows], x, rows)
    moved = c + rng.uniform(-0.3, 0.1, m)
    corrected = sub.correct(moved)
    fresh = qp.Subproblem(n, *bounds).solve(hessian, gradient, moved, jacobian[rows], x,
                                            rows)
    assert not fresh.elastic
    np.testing.assert_allclose(corrected.d, fresh.d, atol=1e-9)
    np.testing.assert_allclose(corrected.multipliers, fresh.multipliers, atol=1e-9)
    assert np.all(moved[rows] + jacobian[rows] @ corrected.d <= 1e-7)
    contradicting = qp.Subproblem(2, np.full(2, -10.0), np.full(2, 10.0), np.zeros((0, 2)),
                                  np.zeros(0))
    assert contradicting.solve(np.eye(2), np.zeros(2), np.array([1.0, 1.0]),
                               np.array([[1.0, 0.0], [-1.0, 0.0]]), np.zeros(2)).elastic
    assert contradicting.correct(np.array([-1.0, -1.0])) is None


def test_a_linearization_without_a_feasible_step_is_solved_in_its_elastic_form():
    """Rows d₀ ≤ −1 and −d₀ ≤ −1 contradict each other: the elastic step balances them."""
    sub = qp.Subproblem(2, np.full(2, -10.0), np.full(2, 10.0), np.zeros((0, 2)), np.zeros(0))
    step = sub.solve(np.eye(2), np.zeros(2), np.array([1.0, 1.0]),
                     np.array([[1.0, 0.0], [-1.0, 0.0]]), np.zeros(2))
    assert step.elastic
    np.testing.assert_allclose(step.d, 0.0, atol=1e-6)


def test_an_unknown_solver_is_refused_naming_the_field():
    with pytest.raises(InvalidRequestError) as error:
        SolverOptions(solver='ipopt')
    assert error.value.field == 'options.solver' and 'sqp' in error.value.reason


@pytest.mark.parametrize('objective', [Objective.EFFORT, Objective.ENERGY_LOSS])
def test_both_solvers_plan_the_same_motion_to_within_a_per_mille(ur10, objective):
    a = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
    b = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
    problem = TrajectoryProblem(ur10, (Waypoint(a), Waypoint(b)), objective,
                                Duration.given(2.0), SolverOptions(check_collisions=False))
    ours = plan(problem)
    theirs = plan(dataclasses.replace(problem, options=dataclasses.replace(
        problem.options, solver='slsqp')))
    assert ours.status is Status.SUCCESS and theirs.status is Status.SUCCESS
    assert ours.termination.startswith('converged')
    assert ours.cost <= theirs.cost * (1.0 + 1e-3)


def test_a_plan_does_not_depend_on_the_clock(ur10):
    """The SQP stops by its tolerances: the same problem planned twice, once with a
    budget a hundred times longer, gives the same decision vector to the bit."""
    a = np.array([0.0, -1.8, 1.6, -1.4, -1.57, 0.0])
    b = np.array([1.4, -1.1, 0.9, -1.3, -1.57, 0.8])
    problem = TrajectoryProblem(ur10, (Waypoint(a), Waypoint(b)), Objective.ENERGY_LOSS,
                                Duration.free(), SolverOptions(check_collisions=False))
    first = plan(problem)
    again = plan(dataclasses.replace(problem, options=dataclasses.replace(
        problem.options, time_budget_s=100.0 * problem.options.time_budget_s)))
    assert first.termination.startswith('converged')
    assert np.array_equal(first.decision, again.decision) and first.cost == again.cost


def test_an_elastic_step_does_not_leave_a_penalty_that_refuses_every_later_step():
    """P5 refined to k = 12: the warm start of its last rung violates the rows its finer
    spline adds, and the first subproblems are elastic. With the merit's penalty raised to
    their elastic weight, the rung crept in steps of 1e-4 rad to its iteration limit."""
    spec = load_problem_file(config_file('problems', 'reference')).problems[
        'P5-effort-via-payload']
    result = plan(spec.problem(SolverOptions(max_interior_control_points=12,
                                             time_budget_s=60.0)))
    assert result.success and result.trajectory.spline.n_interior == 12
    assert result.termination.startswith('converged'), result.termination


def test_the_least_change_onto_a_polyhedron_is_the_projection_and_none_where_empty():
    """Onto one halfspace aᵀd ≤ b from d = 0 the shortest step is a (b / ‖a‖²) where
    b < 0; a box and an equality are kept; contradictory rows have no step."""
    a = np.array([[1.0, 2.0, -2.0]])
    d = qp.least_change(a, np.array([-1.8]), np.full(3, -10.0), np.full(3, 10.0),
                        np.zeros((0, 3)), np.zeros(0))
    np.testing.assert_allclose(d, a[0] * (-1.8 / 9.0), atol=1e-12)
    boxed = qp.least_change(a, np.array([-1.8]), np.full(3, -0.6), np.full(3, 10.0),
                            np.array([[0.0, 0.0, 1.0]]), np.array([0.05]))
    # d₃ = 0.05 leaves d₁ + 2 d₂ ≤ −1.7, whose projection (−0.34, −0.68) breaks d₂ ≥ −0.6:
    # d₂ at its bound, d₁ the rest of the row.
    np.testing.assert_allclose(boxed, [-0.5, -0.6, 0.05], atol=1e-9)
    assert qp.least_change(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]),
                           np.full(2, -5.0), np.full(2, 5.0), np.zeros((0, 2)),
                           np.zeros(0)) is None


def test_the_least_change_removes_a_violation_below_the_qp_solvers_own_tolerance():
    """A row broken by 5·10⁻⁷ (DAQP's default primal tolerance, 10⁻⁶, calls that held):
    the step is still the projection, and the row holds to 10⁻¹⁰ after it."""
    a = np.array([[3.0, -4.0]])
    d = qp.least_change(a, np.array([-5e-7]), np.full(2, -1.0), np.full(2, 1.0),
                        np.zeros((0, 2)), np.zeros(0))
    np.testing.assert_allclose(d, a[0] * (-5e-7 / 25.0), rtol=1e-6)
    assert a[0] @ d + 5e-7 <= 1e-10



@dataclasses.dataclass
class FlatNlp:
    """minimize 1 − ε x₁ subject to ‖x‖² ≤ 1, without a known curvature: an objective so
    flat that it stalls (``Options.f_tolerance``) within a few iterations, wherever they
    are; its optimum 1 − ε at (1, 0)."""

    epsilon: float = 1e-5
    size: int = 2

    def __post_init__(self):
        self.lower, self.upper = np.full(self.size, -2.0), np.full(self.size, 2.0)
        self.a_eq, self.b_eq = np.zeros((0, self.size)), np.zeros(0)

    def values(self, x):
        return 1.0 - self.epsilon * x[0], np.array([x @ x - 1.0])

    def derivatives(self, x, rows):
        return np.array([-self.epsilon, 0.0]), (2.0 * x[None, :])[rows]

    def curvature(self, x):
        return np.zeros((self.size, self.size))


def test_a_stalled_objective_at_an_infeasible_iterate_ends_at_its_restored_point():
    """From just outside the disc the objective stalls while the iterate still breaks the
    row (by 10⁻⁵); the run ends converged, by the objective's tolerance, at the point the
    restoration made feasible, which is within that tolerance of the optimum."""
    nlp, options = FlatNlp(), sqp.Options()
    result = sqp.minimize(nlp, np.array([0.6, 0.8001]), options)
    assert result.termination == 'converged (objective change below tolerance)'
    assert result.history[-1][1] > 10 * options.feasibility_tolerance
    assert result.violation <= options.feasibility_tolerance
    assert result.f - (1.0 - nlp.epsilon) <= options.f_tolerance
