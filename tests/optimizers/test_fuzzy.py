"""Lambda-measures and fuzzy integrals against docs/specification.md section 3's check values."""

import numpy as np
import pytest

from optimizers.fuzzy import (
    LambdaMeasure,
    check_capacity,
    check_pairwise,
    choquet,
    densities_for_lambda,
    lambda_for_densities,
    lambda_from_xi,
    pairwise_matrix,
    partial_evaluations,
    sugeno,
    weights_from_pairwise,
)

CASE1 = (10, 2, 1)


def test_weights_from_preference_ratios():
    w = weights_from_pairwise(pairwise_matrix(CASE1))
    np.testing.assert_allclose(w, [0.769231, 0.153846, 0.076923], atol=1e-6)
    # a consistent matrix gives weights proportional to the ratios
    np.testing.assert_allclose(w / w[-1], [10, 2, 1])


def test_weights_from_an_inconsistent_but_reciprocal_matrix():
    a = np.array([[1, 3, 5], [1 / 3, 1, 2], [1 / 5, 1 / 2, 1]])
    w = weights_from_pairwise(a)
    np.testing.assert_allclose(w, a.sum(1) / a.sum())
    assert w.sum() == pytest.approx(1.0)


@pytest.mark.parametrize(("xi", "lam"), [(0.25, 8.0), (0.5, 0.0), (0.75, -8.0 / 9.0)])
def test_lambda_from_interaction_degree(xi, lam):
    assert lambda_from_xi(xi) == pytest.approx(lam, abs=1e-15)


@pytest.mark.parametrize(
    ("xi", "scale", "g", "g12", "g13", "g23"),
    [
        (0.25, 0.516209, (0.397084, 0.079417, 0.039708), 0.728782, 0.562933, 0.144353),
        (0.75, 1.248266, (0.960204, 0.192041, 0.096020), 0.988335, 0.974270, 0.271670),
    ],
)
def test_check_values_of_densities_and_subset_measures(xi, scale, g, g12, g13, g23):
    w = weights_from_pairwise(pairwise_matrix(CASE1))
    measure = LambdaMeasure.from_weights(w, xi)
    np.testing.assert_allclose(measure.densities / w, scale, atol=1e-6)
    np.testing.assert_allclose(measure.densities, g, atol=1e-6)
    assert measure([0, 1]) == pytest.approx(g12, abs=1e-6)
    assert measure([0, 2]) == pytest.approx(g13, abs=1e-6)
    assert measure([1, 2]) == pytest.approx(g23, abs=1e-6)
    assert measure([0, 1, 2]) == pytest.approx(1.0, abs=1e-12)
    assert measure([]) == 0.0


@pytest.mark.parametrize("xi", [0.1, 0.25, 0.4, 0.6, 0.75, 0.9])
def test_lambda_for_densities_inverts_densities_for_lambda(xi):
    w = weights_from_pairwise(pairwise_matrix((3, 5, 1, 2)))
    lam = lambda_from_xi(xi)
    g = densities_for_lambda(w, lam)
    assert lambda_for_densities(g) == pytest.approx(lam, rel=1e-9)
    assert (g.sum() < 1) == (lam > 0)  # belief: sub-additive densities


def test_lambda_for_densities_that_sum_to_one_is_zero():
    assert lambda_for_densities([0.2, 0.3, 0.5]) == 0.0


def test_additive_case_reduces_choquet_to_the_weighted_mean():
    w = weights_from_pairwise(pairwise_matrix(CASE1))
    measure = LambdaMeasure.from_weights(w, 0.5)
    h = np.random.default_rng(0).random((20, 3))
    np.testing.assert_allclose(choquet(h, measure), h @ w, rtol=1e-12)


def test_belief_measure_is_below_plausibility_on_the_same_data():
    w = weights_from_pairwise(pairwise_matrix(CASE1))
    belief, plaus = LambdaMeasure.from_weights(w, 0.25), LambdaMeasure.from_weights(w, 0.75)
    for subset in ([0], [1], [2], [0, 1], [0, 2], [1, 2]):
        assert belief(subset) < plaus(subset)
    h = np.random.default_rng(1).random((50, 3))
    assert np.all(choquet(h, belief) <= choquet(h, plaus) + 1e-12)
    assert np.all(sugeno(h, belief) <= sugeno(h, plaus) + 1e-12)


def test_choquet_with_a_dict_capacity_and_a_callable():
    mu = {frozenset(): 0.0, frozenset([0]): 0.3, frozenset([1]): 0.5, frozenset([0, 1]): 1.0}
    h = np.array([0.2, 0.8])
    # sorted: 0.2 (criterion 0) then 0.8 (criterion 1): 0.2 * g({0, 1}) + 0.6 * g({1})
    assert choquet(h, mu) == pytest.approx(0.2 + 0.6 * 0.5)
    assert choquet(h, lambda s: mu[s]) == pytest.approx(0.2 + 0.6 * 0.5)
    # Sugeno: max(min(0.2, 1), min(0.8, 0.5)) = 0.5
    assert sugeno(h, mu) == pytest.approx(0.5)


def test_choquet_of_a_constant_is_that_constant_and_it_is_monotone_in_h():
    mu = LambdaMeasure.from_weights([0.5, 0.3, 0.2], 0.3)
    assert choquet(np.full(3, 0.4), mu) == pytest.approx(0.4)
    h = np.random.default_rng(2).random((30, 3))
    assert np.all(choquet(np.minimum(h + 0.1, 1), mu) >= choquet(h, mu))


def test_partial_evaluations_normalise_to_one_is_best():
    F = np.array([[1.0, 10.0, 5.0], [3.0, 20.0, 5.0], [2.0, 15.0, 5.0]])
    h = partial_evaluations(F)
    np.testing.assert_allclose(h, [[1, 1, 1], [0, 0, 1], [0.5, 0.5, 1]])
    np.testing.assert_allclose(partial_evaluations(F, [0, 0, 0], [4, 40, 10])[0], [0.75, 0.75, 0.5])


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        ([[1, 2], [0.4, 1]], "reciprocal"),
        ([[1, -2], [-0.5, 1]], "positive"),
        ([[1, 2, 3], [0.5, 1, 1]], "square"),
        ([[1, np.nan], [1, 1]], "positive finite"),
    ],
)
def test_bad_pairwise_matrices(matrix, message):
    with pytest.raises(ValueError, match=message):
        check_pairwise(matrix)


@pytest.mark.parametrize("prefs", [(10, 0, 1), (10, -2, 1), (), (1, np.inf)])
def test_bad_preference_vectors(prefs):
    with pytest.raises(ValueError, match="preferences must"):
        pairwise_matrix(prefs)


@pytest.mark.parametrize("xi", [0.0, 1.0, -0.2, 1.5])
def test_xi_outside_the_open_unit_interval(xi):
    with pytest.raises(ValueError, match=r"xi must lie in \(0, 1\)"):
        lambda_from_xi(xi)


@pytest.mark.parametrize(
    ("capacity", "message"),
    [
        ({frozenset(): 0.1, frozenset([0]): 0.5, frozenset([1]): 0.5, frozenset([0, 1]): 1.0}, "empty"),
        (
            {frozenset(): 0.0, frozenset([0]): 0.5, frozenset([1]): 0.5, frozenset([0, 1]): 0.9},
            "all criteria",
        ),
        ({frozenset(): 0.0, frozenset([0]): 0.5, frozenset([1]): 1.2, frozenset([0, 1]): 1.0}, "monotone"),
        ({frozenset(): 0.0, frozenset([0]): 0.5, frozenset([0, 1]): 1.0}, "no value for the subset"),
    ],
)
def test_bad_capacities(capacity, message):
    with pytest.raises(ValueError, match=message):
        check_capacity(capacity, 2)
    with pytest.raises(ValueError, match=message):
        choquet([0.3, 0.6], capacity)
