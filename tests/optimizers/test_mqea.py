"""MQEA on pymoo's problems: it optimises, is reproducible, resumes exactly, handles constraints.

The hypervolume floors are below what MQEA reaches with these seeds (measured: ZDT1 0.72,
ZDT2 0.34, ZDT3 1.08, DTLZ2 0.40) and far above what random sampling of the same budget
reaches on the ZDT problems (0.0, 0.0, 0.06).
"""

import pickle

import numpy as np
import pytest
from pymoo.core.problem import Problem
from pymoo.indicators.hv import HV
from pymoo.optimize import minimize
from pymoo.problems import get_problem
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from optimizers import MQEA


class CountingZDT1(Problem):
    """ZDT1 that records the batch size of every evaluation call."""

    def __init__(self, n_var=6):
        super().__init__(n_var=n_var, n_obj=2, xl=0.0, xu=1.0)
        self.calls = []
        self._zdt = get_problem("zdt1", n_var=n_var)

    def _evaluate(self, X, out, *args, **kwargs):
        self.calls.append(len(X))
        out["F"] = self._zdt.evaluate(X)


class Constrained(Problem):
    """Two objectives, feasible only where x0 + x1 >= 1 (the unconstrained optimum is infeasible)."""

    def __init__(self):
        super().__init__(n_var=2, n_obj=2, n_ieq_constr=1, xl=0.0, xu=1.0)

    def _evaluate(self, X, out, *args, **kwargs):
        out["F"] = np.column_stack([X[:, 0] ** 2 + X[:, 1] ** 2, (X[:, 0] - 1) ** 2 + X[:, 1] ** 2])
        out["G"] = 1.0 - X[:, 0] - X[:, 1]


@pytest.mark.parametrize(
    ("name", "kwargs", "ref", "min_hv"),
    [
        ("zdt1", {"n_var": 10}, [1.1, 1.1], 0.6),
        ("zdt2", {"n_var": 10}, [1.1, 1.1], 0.2),
        ("zdt3", {"n_var": 10}, [1.1, 1.1], 0.8),
        ("dtlz2", {"n_var": 7, "n_obj": 3}, [1.1, 1.1, 1.1], 0.35),
    ],
)
def test_mqea_approaches_known_fronts(name, kwargs, ref, min_hv):
    problem = get_problem(name, **kwargs)
    res = minimize(problem, MQEA(), ("n_eval", 3000), seed=1)
    assert res.F.shape[1] == problem.n_obj
    assert HV(ref_point=np.array(ref))(res.F) > min_hv
    # res is the archive: mutually non-dominated
    assert len(NonDominatedSorting().do(res.F, only_non_dominated_front=True)) == len(res.F)


def test_improves_over_generations_and_evaluates_each_generation_in_one_call():
    problem = CountingZDT1()
    res = minimize(problem, MQEA(), ("n_gen", 11), seed=3, save_history=True)
    assert problem.calls == [50] * 11  # the paper's 550 evaluations, one batch per generation
    hv = HV(ref_point=np.array([5.0, 5.0]))
    first, last = hv(res.history[0].opt.get("F")), hv(res.F)
    assert last > first


def test_same_seed_same_front_and_different_seed_different_front():
    problem = get_problem("zdt1", n_var=8)
    a = minimize(problem, MQEA(), ("n_gen", 15), seed=7).F
    b = minimize(problem, MQEA(), ("n_gen", 15), seed=7).F
    c = minimize(problem, MQEA(), ("n_gen", 15), seed=8).F
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_checkpoint_mid_run_resumes_to_the_uninterrupted_front(tmp_path):
    problem = get_problem("zdt2", n_var=6)
    algo = MQEA(use_h_epsilon=True)
    algo.setup(problem, termination=("n_gen", 20), seed=5)
    ckpt = tmp_path / "mqea.pkl"
    while algo.has_next():
        algo.next()
        if algo.n_gen == 9:
            ckpt.write_bytes(pickle.dumps(algo))
    full = algo.result().F
    resumed = pickle.loads(ckpt.read_bytes())
    while resumed.has_next():
        resumed.next()
    np.testing.assert_array_equal(resumed.result().F, full)


def test_constrained_problem_ends_feasible():
    res = minimize(Constrained(), MQEA(), ("n_gen", 20), seed=2)
    assert res.F is not None and np.all(res.G <= 1e-9)
    assert np.all(res.X.sum(axis=1) >= 1.0 - 1e-9)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"reference": "sorted-groups"},
        {"use_h_epsilon": True, "epsilon": 0.02},
        {"gray": True, "n_bits": 12},
        {"dtheta": 0.05 * np.pi},
        {"pop_size": 30, "n_subpops": 3, "subpop_size": 2, "n_observations": 4},
    ],
)
def test_switches_run_and_optimise(kwargs):
    res = minimize(get_problem("zdt1", n_var=6), MQEA(**kwargs), ("n_eval", 1500), seed=1)
    assert HV(ref_point=np.array([1.1, 1.1]))(res.F) > 0.3


def test_verbose_prints_pymoo_columns(capsys):
    minimize(get_problem("zdt1", n_var=5), MQEA(), ("n_gen", 2), seed=1, verbose=True)
    header = capsys.readouterr().out
    for col in ("n_gen", "n_eval", "n_nds", "igd"):
        assert col in header


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pop_size": 0}, "pop_size must be an integer"),
        ({"n_observations": 2.5}, "n_observations must be an integer"),
        ({"dtheta": 0.0}, "dtheta must lie in"),
        ({"reference": "best"}, "reference must be one of"),
        ({"n_bits": 64}, "n_bits must be at most 52"),
        ({"use_h_epsilon": True, "epsilon": 0.6}, "epsilon must lie in"),
        ({"variant": "mqea/i"}, "variant must be one of"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MQEA(**kwargs)


def test_unbounded_problem_is_rejected():
    class Unbounded(Problem):
        def __init__(self):
            super().__init__(n_var=2, n_obj=2)

    with pytest.raises(ValueError, match="finite lower and upper bounds"):
        minimize(Unbounded(), MQEA(), ("n_gen", 2), seed=1)


def test_the_isolation_variants_lookup_table_is_han_and_kims_on_every_case():
    """docs/mqea_sources.md / optimizers.qbits.ISOLATION_TABLE: of the eight cases
    (x, b, f(x) not worse than f(b)) only x=0,b=1 and x=1,b=0 with x worse rotate, by
    +dtheta and -dtheta (the knapsack table of Han & Kim 2002)."""
    from optimizers.qbits import ISOLATION_TABLE, table_angles

    documented = {(0, 1, False): +1, (1, 0, False): -1}
    assert len(ISOLATION_TABLE) == 8 and len({row[:3] for row in ISOLATION_TABLE}) == 8
    for x in (0, 1):
        for b in (0, 1):
            for not_worse in (False, True):
                angle = table_angles(np.array([[x]]), np.array([[b]]), np.array([not_worse]), 0.3)
                assert angle[0, 0] == pytest.approx(0.3 * documented.get((x, b, not_worse), 0))


def test_the_isolation_variant_evaluates_s_n_k_per_generation_and_its_bests_never_worsen():
    """Each individual's personal best, scored under its own weight with the normalisation
    of the generation that replaced it, is never worse than the one it replaced."""
    from optimizers.isolation import personal_bests, tchebycheff

    algorithm = MQEA(variant="isolation", n_subpops=3, subpop_size=2, n_observations=4)
    problem = get_problem("zdt1", n_var=6)
    algorithm.setup(problem, termination=("n_gen", 8), seed=3)
    while algorithm.has_next():
        before = algorithm._best
        algorithm.next()
        assert algorithm.evaluator.n_eval == 24 * (algorithm.n_gen - 1)  # pymoo counts ahead
        assert len(algorithm._best) == 6 and algorithm._not_worse.shape == (3, 2, 4)
        if before is None:
            continue
        F = algorithm.pop.get("F")
        ideal, span = F.min(axis=0), np.ptp(F, axis=0)
        w, rows = algorithm._weights, np.arange(6)
        old = tchebycheff(before, w, ideal, span)[rows, rows]
        new = tchebycheff(algorithm._best, w, ideal, span)[rows, rows]
        assert np.all(new <= old + 1e-12)
    with pytest.raises(ValueError, match="expected 6 x 4 observations"):
        personal_bests(algorithm._weights, None, algorithm.pop[:5], algorithm.pop, 4)


def test_integer_and_mixed_variable_problems_are_refused_and_bad_arguments_named():
    from pymoo.core.variable import Integer, Real

    class Ints(Problem):
        def __init__(self):
            super().__init__(n_var=3, n_obj=1, xl=0, xu=10, vtype=int)

        def _evaluate(self, X, out, *args, **kwargs):
            out["F"] = X.sum(axis=1)

    class Mixed(Problem):
        def __init__(self):
            super().__init__(vars={"a": Integer(bounds=(0, 3)), "b": Real(bounds=(0, 1))}, n_obj=1)

    with pytest.raises(ValueError, match="real \\(float\\) or binary \\(bool\\) variables"):
        minimize(Ints(), MQEA(), ("n_eval", 100), seed=1)
    with pytest.raises(ValueError, match="not a mixed-variable problem"):
        minimize(Mixed(), MQEA(), ("n_eval", 100), seed=1)
    for kwargs, message in (
        ({"pop_size": True}, "pop_size must be an integer >= 1"),
        ({"dtheta": "0.1"}, "dtheta must be a number"),
        ({"gray": "no"}, "gray must be True or False"),
        ({"repair": "x"}, "repair must be a pymoo Repair"),
        ({"use_h_epsilon": True, "epsilon": "x"}, "epsilon must be a number"),
    ):
        with pytest.raises(ValueError, match=message):
            MQEA(**kwargs)


@pytest.mark.parametrize("variant", ["paper", "isolation"])
def test_the_result_holds_each_distinct_solution_once(variant):
    res = minimize(get_problem("sphere", n_var=4), MQEA(variant=variant), ("n_eval", 600), seed=1)
    assert np.atleast_2d(res.X).shape[0] == 1  # one best, not fifty copies of it
    knap = minimize(CountingZDT1(), MQEA(variant=variant), ("n_eval", 600), seed=2).opt.get("X")
    assert len(np.unique(knap, axis=0)) == len(knap)


@pytest.mark.parametrize("termination", [("n_eval", 0), ("n_gen", 0), ("n_eval", -5)])
def test_a_budget_of_nothing_is_refused_before_pymoo_divides_by_it(termination):
    from pymoo.optimize import minimize
    from pymoo.problems import get_problem

    with pytest.raises(
        ValueError, match=f"the termination \\('{termination[0]}', {termination[1]}\\) runs nothing"
    ):
        minimize(get_problem("zdt1"), MQEA(pop_size=10), termination, seed=1)


def test_pop_size_is_the_surviving_population_and_n_offsprings_the_evaluated_one_as_in_pymoo():
    from pymoo.optimize import minimize
    from pymoo.problems import get_problem

    res = minimize(get_problem("zdt1"), MQEA(pop_size=10), ("n_gen", 3), seed=1)
    assert res.algorithm.evaluator.n_eval == 3 * 50  # Table II's s * n * K = 5 * 2 * 5 per generation
    assert len(res.algorithm.pop) == 10
    res = minimize(get_problem("zdt1"), MQEA(pop_size=10, n_offsprings=10), ("n_gen", 3), seed=1)
    assert res.algorithm.evaluator.n_eval == 30 and res.algorithm.n_observations == 1
    with pytest.raises(ValueError, match="n_offsprings must be a multiple of n_subpops \\* subpop_size = 10"):
        MQEA(n_offsprings=15)
    with pytest.raises(ValueError, match="give n_observations or n_offsprings"):
        MQEA(n_observations=2, n_offsprings=20)


@pytest.mark.parametrize(
    ("keyword", "match"), [("n_observation", "n_observations"), ("pop_sise", "pop_size")]
)
def test_a_misspelt_keyword_is_refused_with_its_close_match(keyword, match):
    with pytest.raises(
        TypeError,
        match=rf"MQEA got unexpected keyword argument\(s\) '{keyword}' \(did you mean '{match}'\?\)",
    ):
        MQEA(**{keyword: 10})
    MQEA(seed=1, verbose=False, save_history=False)  # pymoo's own keywords still pass
