"""PSSA as a pymoo decision-making method: the paper's four Table III picks and pymoo's conventions."""

import numpy as np
import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.optimize import minimize
from pymoo.problems import get_problem

from optimizers import PSSA

# The paper's Table III rows P1..P4 plus a fifth candidate (docs/specification.md section 3).
TABLE_III = np.array(
    [
        [3.32, 231.03, 1.69],
        [2.76, 398.03, 2.59],
        [4.26, 188.59, 1.11],
        [4.30, 208.72, 1.06],
        [3.00, 300.00, 2.00],
    ]
)


@pytest.mark.parametrize(
    ("preferences", "measure", "pick"),
    [
        ((10, 2, 1), "belief", 0),
        ((10, 2, 1), "plausibility", 1),
        ((1, 2, 10), "belief", 2),
        ((1, 2, 10), "plausibility", 3),
    ],
)
def test_the_papers_four_picks(preferences, measure, pick):
    assert PSSA(preferences=preferences, measure=measure).do(TABLE_III) == pick
    xi = {"belief": 0.25, "plausibility": 0.75}[measure]
    assert PSSA(preferences=preferences, xi=xi).do(TABLE_III) == pick
    matrix = np.array(preferences)[:, None] / np.array(preferences)[None, :]
    assert PSSA(pairwise=matrix, xi=xi).do(TABLE_III) == pick


def test_global_evaluations_are_returned_and_belief_is_below_plausibility():
    best, belief = PSSA(preferences=(10, 2, 1), xi=0.25).do(TABLE_III, return_global_evaluation=True)
    _, plaus = PSSA(preferences=(10, 2, 1), xi=0.75).do(TABLE_III, return_global_evaluation=True)
    assert best == int(np.argmax(belief)) and belief.shape == (5,)
    assert np.all(belief <= plaus + 1e-12)


def test_plausibility_picks_the_extreme_of_the_preferred_objective():
    rng = np.random.default_rng(0)
    t = rng.random(40)
    F = np.column_stack([t, 1 - t, (1 - t) ** 2])  # a trade-off front
    pick = PSSA(preferences=(10, 2, 1), measure="plausibility").do(F)
    assert pick == int(np.argmin(F[:, 0]))


def test_sugeno_integral_option():
    best, scores = PSSA(preferences=(10, 2, 1), xi=0.75, integral="sugeno").do(
        TABLE_III, return_global_evaluation=True
    )
    assert best == 1 and np.all((scores >= 0) & (scores <= 1))


def test_custom_capacity():
    cap = {frozenset(): 0, frozenset([0]): 1, frozenset([1]): 0, frozenset([0, 1]): 1}
    F = np.array([[1.0, 5.0], [2.0, 1.0]])
    assert PSSA(capacity=cap).do(F) == 0  # only objective 0 counts


def test_ideal_and_nadir_normalisation_are_honoured():
    F = np.array([[1.0, 10.0], [2.0, 5.0]])
    # with bounds that make objective 0's spread tiny relative to its range, objective 1 decides
    dm = PSSA(preferences=(1, 1), xi=0.5, ideal=np.array([0.0, 5.0]), nadir=np.array([100.0, 10.0]))
    assert dm.do(F) == 1
    assert PSSA(preferences=(1, 1), xi=0.5).do(F) in (0, 1)
    dm = PSSA(
        preferences=(1, 1),
        xi=0.5,
        zero_to_one=True,
        ideal=np.array([0.0, 5.0]),
        nadir=np.array([100.0, 10.0]),
    )
    assert dm.do(F) == 1


def test_ideal_and_nadir_given_to_do_are_used_and_checked():
    F = np.array([[1.0, 10.0], [2.0, 5.0], [50.0, 5.5]])
    dm = PSSA(preferences=(1, 1), xi=0.5)
    ideal, nadir = np.array([0.0, 5.0]), np.array([100.0, 10.0])
    by_call = dm.do(F, ideal=ideal, nadir=nadir, return_global_evaluation=True)
    by_init = PSSA(preferences=(1, 1), xi=0.5, ideal=ideal, nadir=nadir).do(F, return_global_evaluation=True)
    assert by_call[0] == by_init[0] == 1
    np.testing.assert_array_equal(by_call[1], by_init[1])
    assert not np.array_equal(by_call[1], dm.do(F, return_global_evaluation=True)[1])  # they mattered
    for bad, message in [
        (dict(ideal=[np.nan] * 2, nadir=[1.0] * 2), "ideal must be finite"),
        (dict(ideal=[-np.inf] * 2, nadir=[1.0] * 2), "ideal must be finite"),
        (dict(ideal=[1.0] * 2, nadir=[1.0] * 2), "ideal must be below nadir in every objective"),
        (dict(ideal=[0.0, 20.0], nadir=[1.0, 10.0]), "ideal must be below nadir"),
        (dict(ideal=[0.0] * 3), "ideal must have one value per objective \\(2\\)"),
        (dict(nadir=[np.inf, 1.0]), "nadir must be finite"),
    ]:
        with pytest.raises(ValueError, match=message):
            dm.do(F, **bad)


def test_ties_go_to_the_better_value_on_the_most_weighted_objective():
    F = np.array([[0.0, 1.0], [1.0, 0.0]])  # symmetric under equal weights
    assert PSSA(preferences=(1, 1), xi=0.5).do(F) == 0
    F = np.array([[1.0, 0.0], [0.0, 1.0]])
    assert PSSA(pairwise=[[1, 1], [1, 1]], xi=0.5).do(F) == 1


def test_works_on_a_pymoo_result():
    res = minimize(get_problem("zdt1", n_var=5), NSGA2(pop_size=20), ("n_gen", 20), seed=1)
    f1_first = PSSA(preferences=(5, 1), measure="belief").do(res.F)
    f2_first = PSSA(preferences=(1, 5), measure="belief").do(res.F)
    assert res.F[f1_first, 0] < np.median(res.F[:, 0]) < res.F[f2_first, 0]


def test_empty_F_returns_none_like_pymoo():
    assert PSSA(preferences=(10, 2, 1)).do(np.zeros((0, 3))) is None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"preferences": (10, 0, 1)}, "preferences must be positive"),
        ({"preferences": (10, -2, 1)}, "preferences must be positive"),
        ({"preferences": (10, 2, 1), "xi": 0.0}, r"xi must lie in \(0, 1\)"),
        ({"preferences": (10, 2, 1), "xi": 1.2}, r"xi must lie in \(0, 1\)"),
        ({"pairwise": [[1, 2], [2, 1]]}, "reciprocal"),
        ({"preferences": (1, 2), "measure": "necessity"}, "measure must be one of"),
        ({"preferences": (1, 2), "integral": "lebesgue"}, "integral must be one of"),
        ({}, "exactly one of"),
        ({"preferences": (1, 2), "pairwise": [[1, 1], [1, 1]]}, "exactly one of"),
        ({"preferences": (1, 2), "xi": 0.3, "measure": "belief"}, "not both"),
    ],
)
def test_bad_construction(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PSSA(**kwargs)


def test_bad_candidates():
    dm = PSSA(preferences=(10, 2, 1))
    with pytest.raises(ValueError, match="NaN"):
        dm.do(np.array([[1.0, np.nan, 2.0]]))
    with pytest.raises(ValueError, match="2 objectives but 3 preferences"):
        dm.do(np.ones((4, 2)))


def test_bounds_whose_range_overflows_a_float_are_refused():
    F = np.random.default_rng(0).random((10, 3))
    dm = PSSA(preferences=(1, 1, 1))
    with pytest.raises(ValueError, match="overflows a float"):
        dm.do(F, ideal=[-1e308] * 3, nadir=[1e308] * 3)
    with pytest.raises(ValueError, match="overflows a float"):
        dm.do(np.array([[1e308] * 3, [-1e308] * 3]))


def test_a_misspelt_keyword_is_refused_with_its_close_match_not_run_as_the_default():
    with pytest.raises(
        TypeError, match=r"PSSA got unexpected keyword argument\(s\) 'measur' \(did you mean 'measure'\?\)"
    ):
        PSSA(preferences=(10, 2, 1), measur="plausibility")
    PSSA(preferences=(10, 2, 1), zero_to_one=False)  # pymoo's own keywords still pass


@pytest.mark.parametrize(("xi", "end"), [(1e-300, 0), (1e-7, 0), (1 - 1e-16, 1), (1 - 1e-7, 1)])
def test_an_interaction_degree_too_close_to_0_or_1_is_named(xi, end):
    with pytest.raises(
        ValueError, match=rf"xi = {xi!r} is too close to {end} .* use xi in \[1e-06, 1 - 1e-06\]"
    ):
        PSSA(preferences=(10, 2, 1), xi=xi)
    F = np.array([[0.3, 0.423, 0.028], [0.124, 0.671, 0.647], [0.615, 0.384, 0.997]])
    assert PSSA(preferences=(10, 2, 1), xi=1e-6).do(F) in (0, 1, 2)
    assert PSSA(preferences=(10, 2, 1), xi=1 - 1e-6).do(F) in (0, 1, 2)
