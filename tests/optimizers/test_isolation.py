"""optimizers.isolation: weights and personal bests against hand-worked cases."""

import numpy as np
import pytest
from pymoo.core.population import Population

from optimizers.isolation import RHO, isolation_weights, personal_bests, ranking_keys, tchebycheff


def _pop(F, cv=None):
    F = np.asarray(F, dtype=float)
    cv = np.zeros(len(F)) if cv is None else np.asarray(cv, dtype=float)
    return Population.new("F", F, "CV", cv[:, None], "X", np.arange(len(F))[:, None])


def test_two_objective_weights_are_evenly_spaced_with_both_extremes():
    w = isolation_weights(2, 5)
    assert w[:, 0] == pytest.approx([1e-6, 0.25, 0.5, 0.75, 1.0])
    assert w[:, 1] == pytest.approx([1.0, 0.75, 0.5, 0.25, 1e-6])


@pytest.mark.parametrize("n_obj", [3, 4])
def test_many_objective_weights_lie_on_the_simplex_and_differ(n_obj):
    w = isolation_weights(n_obj, 10)
    assert w.shape == (10, n_obj) and np.all(w > 0)
    assert w.sum(axis=1) == pytest.approx(np.ones(10), abs=1e-5)
    assert len(np.unique(w.round(6), axis=0)) == 10
    assert np.array_equal(w, isolation_weights(n_obj, 10))  # seeded


def test_weights_refuse_zero_objectives_or_individuals():
    with pytest.raises(ValueError, match="n_obj must be an integer >= 1"):
        isolation_weights(0, 3)
    with pytest.raises(ValueError, match="n_individuals must be an integer >= 1"):
        isolation_weights(2, True)


@pytest.mark.parametrize(("n_obj", "n"), [(3, 1), (3, 2), (4, 3)])
def test_fewer_individuals_than_objectives_still_get_weights(n_obj, n):
    w = isolation_weights(n_obj, n)
    assert w.shape == (n, n_obj) and np.all(w > 0) and len(np.unique(w, axis=0)) == n


def test_augmented_tchebycheff_by_hand():
    pop = _pop([[1.0, 3.0], [2.0, 1.0]])
    g = tchebycheff(pop, np.array([[0.5, 0.5]]), ideal=np.array([1.0, 1.0]), span=np.array([1.0, 2.0]))
    assert g[0, 0] == pytest.approx(max(0.0, 0.5) + RHO * (0.0 + 0.5))
    assert g[0, 1] == pytest.approx(max(0.5, 0.0) + RHO * 0.5)


def test_ranking_keys_put_feasible_first_then_violations_in_order_then_nan():
    """Tiny violations stay ordered and a feasible member with huge objectives still ranks
    before every infeasible one; NaN objectives rank last."""
    pop = _pop([[1e13, 0.0], [0.0, 0.0], [0.0, 0.0], [np.nan, 0.0]], cv=[0.0, 5e-5, 1e-6, 0.0])
    g = tchebycheff(pop, np.array([[0.5, 0.5]]), ideal=np.zeros(2), span=np.ones(2))
    keys = ranking_keys(pop, g)[0]
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
    assert order.tolist() == [0, 2, 1, 3]


def test_a_weakly_dominated_best_is_replaced():
    w = isolation_weights(2, 1)  # (0.5, 0.5)... one individual: equal weights
    population = _pop([[0.0, 1.0], [1.0, 0.0]])
    best, _ = personal_bests(w, None, _pop([[0.9, 0.9]]), _pop([[0.9, 0.9]]), 1)
    best, _ = personal_bests(w, best, _pop([[0.1, 0.9]]), population, 1)
    assert best[0].F.tolist() == [0.1, 0.9]


def test_nan_objectives_neither_normalise_nor_win():
    w = isolation_weights(2, 2)
    population = _pop([[0.0, 4.0], [4.0, 0.0], [2.0, 2.0], [np.nan, np.nan]])
    obs = _pop([[3.0, 1.0], [np.nan, 3.0], [1.0, 3.5], [3.5, 1.0]])
    best, not_worse = personal_bests(w, None, obs, population, 2)
    assert best[0].F.tolist() == [4.0, 0.0] and best[1].F.tolist() == [0.0, 4.0]
    best2, _ = personal_bests(w, best, _pop([[np.nan, np.nan]] * 4), population, 2)
    assert best2[0].F.tolist() == [4.0, 0.0] and best2[1].F.tolist() == [0.0, 4.0]


def test_personal_bests_by_hand():
    """Two individuals, weights ~(0, 1) and ~(1, 0), two observations each. The
    population spans [0, 4] in both objectives."""
    w = isolation_weights(2, 2)  # row 0 ~ (0, 1): cares about f2; row 1 ~ (1, 0): f1
    population = _pop([[0.0, 4.0], [4.0, 0.0], [2.0, 2.0]])
    obs = _pop([[3.0, 1.0], [1.0, 3.0], [1.0, 3.5], [3.5, 1.0]])
    best, not_worse = personal_bests(w, None, obs, population, 2)
    # individual 0 (f2): best own observation has f2 = 1, the population's has f2 = 0
    assert best[0].F.tolist() == [4.0, 0.0]
    # individual 1 (f1): own best f1 = 1 is beaten by the population's f1 = 0
    assert best[1].F.tolist() == [0.0, 4.0]
    assert not not_worse.any()
    # next generation: an old best is kept unless something beats it under its own weight
    obs2 = _pop([[4.0, 0.0], [3.0, 3.0], [3.0, 3.0], [3.0, 3.0]])
    best2, not_worse2 = personal_bests(w, best, obs2, population, 2)
    assert best2[0].F.tolist() == [4.0, 0.0] and best2[1].F.tolist() == [0.0, 4.0]
    assert not_worse2.tolist() == [[True, False], [False, False]]


def test_a_feasible_observation_displaces_an_infeasible_best():
    w = isolation_weights(2, 1)
    population = _pop([[5.0, 5.0]], cv=[1.0])
    best, _ = personal_bests(w, None, _pop([[9.0, 9.0]], cv=[2.0]), population, 1)
    assert best[0].F.tolist() == [5.0, 5.0]  # the least violation wins among infeasible ones
    best, not_worse = personal_bests(w, best, _pop([[9.0, 9.0]]), population, 1)
    assert best[0].F.tolist() == [9.0, 9.0] and not_worse.tolist() == [[True]]
