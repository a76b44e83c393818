"""optimizers.isolation: weights and personal bests against hand-worked cases."""

import numpy as np
import pytest
from pymoo.core.population import Population

from optimizers.isolation import isolation_weights, personal_bests, tchebycheff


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


@pytest.mark.parametrize(("n_obj", "n"), [(3, 1), (3, 2), (4, 3)])
def test_fewer_individuals_than_objectives_still_get_weights(n_obj, n):
    w = isolation_weights(n_obj, n)
    assert w.shape == (n, n_obj) and np.all(w > 0) and len(np.unique(w, axis=0)) == n


def test_tchebycheff_by_hand_and_infeasible_last():
    pop = _pop([[1.0, 3.0], [2.0, 1.0]], cv=[0.0, 0.5])
    g = tchebycheff(pop, np.array([[0.5, 0.5]]), ideal=np.array([1.0, 1.0]), span=np.array([1.0, 2.0]))
    assert g[0, 0] == pytest.approx(max(0.5 * 0.0, 0.5 * 1.0))
    assert g[0, 1] > 1e11  # infeasible: after every feasible value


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
