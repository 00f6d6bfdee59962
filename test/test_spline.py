"""Clamped cubic B-splines on normalized time (thesis 3.2): basis, boundary rows,
derivatives, convex hull and the closed form of the boundary control points."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from energy_planner.errors import InvalidRequestError
from energy_planner.trajectory.problem import SolverOptions
from energy_planner.trajectory.spline import (BOUNDARY_ROWS, KNOT_PLACEMENTS, ORDER,
                                              SectorSpline, basis_matrix, clamped_knots)

INTERIOR_COUNTS = (0, 1, 2, 4, 8)
DOF = 6


def random_s(rng, count=200):
    """Random s ∈ [0, 1] that always include both ends."""
    return np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, count)])


def end_spans(spline: SectorSpline) -> tuple[float, float]:
    """(a, b): the first interior knot and the second one (T = 1). By symmetry of the knots
    the last ones are 1 − a and 1 − b."""
    return float(spline.knots[ORDER]), float(spline.knots[ORDER + 1])


# --- basis -----------------------------------------------------------------------------

@pytest.mark.parametrize('order', (1, 2, 3, 4))
@pytest.mark.parametrize('n_control', (4, 5, 7, 12))
def test_basis_is_a_nonnegative_partition_of_unity(order, n_control):
    rng = np.random.default_rng(10 * order + n_control)
    knots = clamped_knots(n_control, order)
    s = random_s(rng)
    values = basis_matrix(knots, order, s)
    assert values.shape == (len(s), n_control)
    assert np.all(values >= -1e-15)
    assert_allclose(values.sum(axis=1), 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize('order', (1, 2, 3, 4))
def test_clamped_basis_interpolates_the_end_control_points(order):
    knots = clamped_knots(7, order)
    values = basis_matrix(knots, order, np.array([0.0, 1.0]))
    assert_allclose(values[0], np.eye(7)[0], rtol=0, atol=1e-14)
    assert_allclose(values[1], np.eye(7)[-1], rtol=0, atol=1e-14)


def test_clamped_knots_are_chebyshev_lobatto_inside_with_p_fold_ends():
    knots = clamped_knots(9)        # m = 9, p = 4: 13 knots, 6 spans inside
    inside = (1 - np.cos(np.pi * np.arange(7) / 6)) / 2
    assert_allclose(knots, [0, 0, 0, *inside, 1, 1, 1], rtol=0, atol=1e-15)
    spans = np.diff(knots[ORDER - 1:-ORDER + 1])
    assert_allclose(spans, spans[::-1], rtol=0, atol=1e-15)      # symmetric
    assert spans[0] < spans[1] < spans[2]                          # dense at the ends


def test_uniform_knots_are_those_of_eq_3_2_10():
    knots = clamped_knots(9, placement='uniform')
    assert_allclose(knots, [0, 0, 0, 0, 1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6, 1, 1, 1, 1],
                    rtol=0, atol=1e-15)
    assert_allclose(SectorSpline(5, 'uniform').knots, clamped_knots(11, placement='uniform'))


def test_an_unknown_knot_placement_is_refused_naming_the_field():
    with pytest.raises(InvalidRequestError) as error:
        SolverOptions(knot_placement='random')
    assert error.value.field == 'options.knot_placement' and 'uniform' in error.value.reason
    with pytest.raises(ValueError, match='placement'):
        SectorSpline(5, 'random')


def test_too_few_control_points_raise():
    with pytest.raises(ValueError):
        clamped_knots(ORDER - 1)


# --- reduced coordinates and boundary rows ---------------------------------------------

@pytest.mark.parametrize('k', INTERIOR_COUNTS)
def test_evaluation_rows_reproduce_the_boundary_conditions(k):
    """(A_r z)(0) = z[r] and (A_r z)(1) = z[−1−r]: z = [q₀, q̇₀, q̈₀, …, q̈₁, q̇₁, q₁]."""
    spline = SectorSpline(k)
    rng = np.random.default_rng(100 + k)
    z = rng.uniform(-2.0, 2.0, (spline.n_control, DOF))
    for r in range(BOUNDARY_ROWS):
        at_ends = spline.evaluation_matrix(np.array([0.0, 1.0]), r) @ z
        # Z holds factors up to 1/Δ² ≈ 200 for k = 8; 1e-10 absolute is ~1e4 eps.
        assert_allclose(at_ends[0], z[r], rtol=0, atol=1e-10, err_msg=f'r={r} at s=0')
        assert_allclose(at_ends[1], z[-1 - r], rtol=0, atol=1e-10, err_msg=f'r={r} at s=1')


@pytest.mark.parametrize('k', INTERIOR_COUNTS)
def test_interior_reduced_coordinates_are_the_free_control_points(k):
    spline = SectorSpline(k)
    z_map = spline.reduced_to_control
    m, b = spline.n_control, BOUNDARY_ROWS
    assert z_map.shape == (m, m)
    assert_allclose(z_map[b:m - b], np.eye(m)[b:m - b], rtol=0, atol=0)
    # The boundary rows depend on the boundary coordinates of their own end only.
    assert_allclose(z_map[:b, b:], 0.0, atol=0)
    assert_allclose(z_map[m - b:, :m - b], 0.0, atol=0)


@pytest.mark.parametrize('placement', KNOT_PLACEMENTS)
@pytest.mark.parametrize('k', INTERIOR_COUNTS)
def test_reduced_to_control_matches_the_closed_form_of_eq_3_2_12(k, placement):
    """With p = 4, T = 1 (z[1] = q̇₀, z[2] = q̈₀, z[−2] = q̇₁, z[−3] = q̈₁) and the first
    interior knots a < b (the last ones 1 − a > 1 − b):

        c₁ = q₀,  c₂ = q₀ + a/3 q̇₀,  c₃ = q₀ + (a + b)/3 q̇₀ + ab/6 q̈₀,
        c_{m−2} = q₁ − (a + b)/3 q̇₁ + ab/6 q̈₁,  c_{m−1} = q₁ − a/3 q̇₁,  c_m = q₁,

    which on uniform knots (a = Δ, b = 2Δ) is eq. 3.2.12.
    """
    spline = SectorSpline(k, placement)
    a, b = end_spans(spline)
    rng = np.random.default_rng(200 + k)
    z = rng.uniform(-2.0, 2.0, (spline.n_control, DOF))
    c = spline.reduced_to_control @ z
    q0, dq0, ddq0 = z[0], z[1], z[2]
    q1, dq1, ddq1 = z[-1], z[-2], z[-3]
    tol = dict(rtol=0, atol=1e-12)
    assert_allclose(c[0], q0, **tol)
    assert_allclose(c[1], q0 + a / 3 * dq0, **tol)
    assert_allclose(c[2], q0 + (a + b) / 3 * dq0 + a * b / 6 * ddq0, **tol)
    assert_allclose(c[-3], q1 - (a + b) / 3 * dq1 + a * b / 6 * ddq1, **tol)
    assert_allclose(c[-2], q1 - a / 3 * dq1, **tol)
    assert_allclose(c[-1], q1, **tol)


# --- derivatives -----------------------------------------------------------------------

@pytest.mark.parametrize('r', (0, 1, 2))
@pytest.mark.parametrize('k', (1, 2, 4, 8))
def test_derivative_rows_are_the_central_difference_of_the_lower_order(r, k):
    """A_{r+1}(s) = d/ds A_r(s), checked by (A_r(s+h) − A_r(s−h)) / 2h at points at least
    2h from every knot (A_2 is only piecewise linear, A_3 jumps at the knots).

    A_r is a polynomial of degree 3 − r on each span, so the truncation error is
    h²/6 · A_r''' ≤ h²/6 · max|A_3| (zero for r ≥ 1) and rounding is ~eps·max|A_r|/h;
    with h = 1e-5 both stay below 1e-7 · max|A_{r+1}|, the stated tolerance.
    """
    spline = SectorSpline(k)
    rng = np.random.default_rng(300 + 10 * k + r)
    h = 1e-5
    s = rng.uniform(2 * h, 1 - 2 * h, 400)
    s = s[np.min(np.abs(s[:, None] - spline.knots[None, :]), axis=1) > 2 * h]
    assert len(s) > 300
    upper = spline.evaluation_matrix(s, r + 1)
    difference = (spline.evaluation_matrix(s + h, r)
                  - spline.evaluation_matrix(s - h, r)) / (2 * h)
    assert upper.shape == (len(s), spline.n_control)
    assert_allclose(difference, upper, rtol=0, atol=1e-7 * np.abs(upper).max())


@pytest.mark.parametrize('k', (1, 4))
def test_third_derivative_is_constant_on_each_knot_span(k):
    spline = SectorSpline(k)
    interior = np.unique(spline.knots)
    for low, high in zip(interior[:-1], interior[1:]):
        s = np.linspace(low, high, 7)[1:-1]
        rows = spline.evaluation_matrix(s, 3)
        assert_allclose(rows, np.broadcast_to(rows[0], rows.shape), rtol=0,
                        atol=1e-9 * np.abs(rows).max())


# --- convex hull -----------------------------------------------------------------------

@pytest.mark.parametrize('r', (0, 1, 2, 3))
@pytest.mark.parametrize('k', INTERIOR_COUNTS)
def test_derivative_lies_in_the_hull_of_its_control_points(r, k):
    spline = SectorSpline(k)
    rng = np.random.default_rng(400 + 10 * k + r)
    z = rng.uniform(-2.0, 2.0, (spline.n_control, DOF))
    hull = spline.hull_matrix(r) @ z
    assert hull.shape == (spline.n_control - r, DOF)
    values = spline.evaluation_matrix(np.linspace(0.0, 1.0, 2001), r) @ z
    tol = 1e-9 * np.abs(hull).max()
    assert np.all(values >= hull.min(axis=0) - tol)
    assert np.all(values <= hull.max(axis=0) + tol)
    # Clamped: the first and last hull points are the end values themselves, so the hull
    # bound is attained and is not trivially loose.
    ends = spline.evaluation_matrix(np.array([0.0, 1.0]), r) @ z
    if r < 3:
        assert_allclose(ends, hull[[0, -1]], rtol=0, atol=tol)


@pytest.mark.parametrize('k', INTERIOR_COUNTS)
def test_evaluation_matrix_is_basis_times_hull_points(k):
    """A_r = N_r D_r Z: evaluating the hull points with the order-(p − r) basis on the
    knots u[r:n − r] gives the same values."""
    spline = SectorSpline(k)
    s = random_s(np.random.default_rng(500 + k), 50)
    for r in range(ORDER):
        knots = spline.knots[r:len(spline.knots) - r]
        expected = basis_matrix(knots, ORDER - r, s) @ spline.hull_matrix(r)
        assert_allclose(spline.evaluation_matrix(s, r), expected, rtol=0, atol=1e-12)


# --- initial guess ---------------------------------------------------------------------



def test_an_evaluation_matrix_is_kept_read_only_for_equal_splines_and_its_own_points():
    """The cache of ``evaluation_matrix`` is keyed by the points themselves: equal
    splines share a matrix, other points (even a rounding apart) get their own, and no
    caller can change a shared one."""
    s = np.linspace(0.0, 1.0, 41)
    first = SectorSpline(4).evaluation_matrix(s, 1)
    assert SectorSpline(4).evaluation_matrix(s.copy(), 1) is first
    with pytest.raises(ValueError):
        first[0, 0] = 1.0
    nudged = s.copy()
    nudged[20] = np.nextafter(nudged[20], 1.0)
    other = SectorSpline(4).evaluation_matrix(nudged, 1)
    assert other is not first
    knots = SectorSpline(4).knots[1:-1]
    assert_allclose(other, basis_matrix(knots, ORDER - 1, nudged) @
                    SectorSpline(4).hull_matrix(1), rtol=0, atol=1e-12)
    assert SectorSpline(4).evaluation_matrix(s, 2) is not first
@pytest.mark.parametrize('k', INTERIOR_COUNTS)
def test_initial_interior_follows_the_quintic_through_the_boundary_rows(k):
    """From rest to rest, the guess is the minimum-jerk motion 10s³ − 15s⁴ + 6s⁵ within
    what k control points can represent (the error shrinks as k grows)."""
    spline = SectorSpline(k)
    z_start = np.zeros((3, 1))
    z_end = np.array([[0.0], [0.0], [1.0]])             # [q̈₁, q̇₁, q₁]
    z = np.concatenate([z_start, spline.initial_interior(z_start, z_end), z_end])
    s = np.linspace(0.0, 1.0, 101)
    error = np.abs(spline.evaluation_matrix(s, 0) @ z - (10 * s ** 3 - 15 * s ** 4
                                                           + 6 * s ** 5)[:, None]).max()
    assert error <= {0: 0.03, 1: 0.02, 2: 4e-3, 4: 7e-4, 8: 1e-4}[k]


def test_initial_interior_leaves_the_boundary_conditions_intact():
    spline = SectorSpline(5)
    rng = np.random.default_rng(700)
    z_start, z_end = rng.uniform(-1, 1, (3, DOF)), rng.uniform(-1, 1, (3, DOF))
    z = np.concatenate([z_start, spline.initial_interior(z_start, z_end), z_end])
    for r in range(BOUNDARY_ROWS):
        ends = spline.evaluation_matrix(np.array([0.0, 1.0]), r) @ z
        assert_allclose(ends, [z_start[r], z_end[-1 - r]], rtol=0, atol=1e-10)


@pytest.mark.parametrize('k', (-1, -5))
def test_negative_interior_count_raises(k):
    with pytest.raises(ValueError, match='n_interior'):
        SectorSpline(k)


def test_control_point_count():
    assert SectorSpline(0).n_control == 6
    assert SectorSpline(8).n_control == 14
