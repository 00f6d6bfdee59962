"""Gauss–Legendre quadrature on [0, 1] (thesis 3.3): weights, nodes and the rule's order."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from energy_planner.trajectory.quadrature import DEFAULT_POINTS, GaussLegendre

POINT_COUNTS = (1, 2, 3, 5, 8, 13, 25, DEFAULT_POINTS, 35)


def exact_monomial_integral(degree: int) -> float:
    """∫₀¹ s^d ds."""
    return 1.0 / (degree + 1)


def gauss_error_of_monomial(n: int) -> float:
    """∫₀¹ s^{2n} ds − Σ w_k s_k^{2n} for the n-point rule on [0, 1].

    The Gauss–Legendre remainder on [a, b] is (b − a)^{2n+1} (n!)⁴ / ((2n + 1) ((2n)!)³)
    f^{(2n)}(ξ); for f = s^{2n}, f^{(2n)} = (2n)! is constant, so the error is exactly
    (n!)⁴ / ((2n + 1) ((2n)!)²) > 0.
    """
    return math.factorial(n) ** 4 / ((2 * n + 1) * math.factorial(2 * n) ** 2)


@pytest.mark.parametrize('n', POINT_COUNTS)
def test_weights_sum_to_one_and_are_positive(n):
    rule = GaussLegendre(n)
    assert rule.weights.shape == (n,)
    assert np.all(rule.weights > 0)
    # ∫₀¹ 1 ds = 1.
    assert_allclose(rule.weights.sum(), 1.0, rtol=0, atol=1e-14)


@pytest.mark.parametrize('n', POINT_COUNTS)
def test_nodes_are_sorted_inside_the_open_interval(n):
    nodes = GaussLegendre(n).nodes
    assert nodes.shape == (n,)
    assert np.all(nodes > 0.0) and np.all(nodes < 1.0)
    assert np.all(np.diff(nodes) > 0)
    # The rule is symmetric about s = 1/2: nodes s ↔ 1 − s with equal weights.
    assert_allclose(nodes, 1.0 - nodes[::-1], rtol=0, atol=1e-14)
    assert_allclose(GaussLegendre(n).weights, GaussLegendre(n).weights[::-1], rtol=0,
                    atol=1e-14)


def test_one_point_rule_is_the_midpoint_rule():
    rule = GaussLegendre(1)
    assert_allclose(rule.nodes, [0.5], rtol=0, atol=1e-15)
    assert_allclose(rule.weights, [1.0], rtol=0, atol=1e-15)


def test_default_is_inside_the_range_the_thesis_found_adequate():
    assert GaussLegendre().n_points == DEFAULT_POINTS
    assert 25 <= DEFAULT_POINTS <= 35


@pytest.mark.parametrize('n', POINT_COUNTS)
def test_exact_for_every_monomial_up_to_degree_2n_minus_1(n):
    rule = GaussLegendre(n)
    for degree in range(2 * n):
        approx = rule.weights @ rule.nodes ** degree
        assert_allclose(approx, exact_monomial_integral(degree), rtol=0, atol=1e-12,
                        err_msg=f'n={n}, degree={degree}')


@pytest.mark.parametrize('n', POINT_COUNTS)
def test_exact_for_a_random_polynomial_of_degree_2n_minus_1(n):
    # Shifted-Legendre coefficients keep the polynomial of order one on [0, 1] even at
    # degree 69, so an absolute tolerance of 1e-12 is meaningful.
    rng = np.random.default_rng(1000 + n)
    poly = np.polynomial.Legendre(rng.uniform(-1, 1, 2 * n), domain=[0, 1])
    exact = poly.integ(lbnd=0)(1.0)
    rule = GaussLegendre(n)
    assert_allclose(rule.weights @ poly(rule.nodes), exact, rtol=0, atol=1e-12)


@pytest.mark.parametrize('n', (1, 2, 3, 4, 5, 6, 8))
def test_not_exact_for_degree_2n_and_error_matches_the_remainder(n):
    """Degree 2n is where the rule stops being exact: the n-point rule has order 2n."""
    rule = GaussLegendre(n)
    error = exact_monomial_integral(2 * n) - rule.weights @ rule.nodes ** (2 * n)
    expected = gauss_error_of_monomial(n)
    # n ≤ 8 keeps the remainder (≥ 3.5e-10) well above rounding (~1e-16).
    assert expected > 1e-10
    assert_allclose(error, expected, rtol=1e-5)


@pytest.mark.parametrize('n', (0, -1, -30))
def test_fewer_than_one_point_raises(n):
    with pytest.raises(ValueError, match='at least one point'):
        GaussLegendre(n)
