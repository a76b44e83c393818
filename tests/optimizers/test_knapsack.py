"""The multi-objective 0/1 knapsack: generator, greedy repair (hand-computed cases), and
MQEA on its binary variables directly."""

import numpy as np
import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.operators.crossover.pntx import TwoPointCrossover
from pymoo.operators.mutation.bitflip import BitflipMutation
from pymoo.operators.sampling.rnd import BinaryRandomSampling
from pymoo.optimize import minimize

from optimizers import MQEA
from optimizers.knapsack import Knapsack, KnapsackRepair

# 2 knapsacks, 4 items; capacities 50 and 50 (half the total weights).
# best profit/weight ratio per item: [max(1, 2), max(3, 1), max(1, .5), max(1, 2)] = [2, 3, 1, 2],
# so the repair drops item 2 first, then 0, then 3, then 1.
SMALL = Knapsack(
    weights=[[10, 20, 30, 40], [40, 30, 20, 10]],
    profits=[[10, 60, 30, 40], [80, 30, 10, 20]],
)


def test_capacities_and_removal_order_of_a_hand_made_instance():
    np.testing.assert_array_equal(SMALL.capacities, [50, 50])
    np.testing.assert_array_equal(SMALL.removal_order, [2, 0, 3, 1])


@pytest.mark.parametrize(
    ("x", "repaired"),
    [
        ([1, 1, 1, 1], [0, 1, 0, 0]),  # weights 100/100: drop 2 (70/80), 0 (60/40), 3 (20/30)
        ([1, 1, 0, 0], [0, 1, 0, 0]),  # 30/70: item 2 is not in, so item 0 goes (20/30)
        ([0, 0, 1, 1], [0, 0, 0, 1]),  # 70/30: item 2 goes (40/10)
        ([0, 1, 1, 0], [0, 1, 1, 0]),  # 50/50: fits exactly, unchanged
        ([0, 0, 0, 0], [0, 0, 0, 0]),
    ],
)
def test_greedy_repair_matches_hand_computed_cases(x, repaired):
    out = SMALL.repair(np.array([x]))
    np.testing.assert_array_equal(out[0], np.array(repaired, dtype=bool))
    both = SMALL.evaluate(np.array([x], dtype=bool), return_values_of=["F", "G"])
    np.testing.assert_array_equal(both[0][0], -np.array(repaired) @ SMALL.profits.T)
    assert (np.max(both[1]) <= 0) == (x == repaired)  # G: the violation of what was given


def test_the_generator_follows_zitzler_and_thiele():
    p = Knapsack.generate(n_items=500, n_knapsacks=3, seed=4)
    assert p.n_var == 500 and p.n_obj == 3 and p.n_ieq_constr == 3
    for a in (p.weights, p.profits):
        assert a.min() >= 10 and a.max() <= 100 and np.all(a == np.round(a))
        assert abs(a.mean() - 55) < 2  # uniform on 10..100
    np.testing.assert_array_equal(p.capacities, p.weights.sum(axis=1) / 2)
    np.testing.assert_array_equal(Knapsack.generate(500, 3, seed=4).profits, p.profits)
    with pytest.raises(ValueError, match="n_items must be an integer >= 1"):
        Knapsack.generate(0)
    with pytest.raises(ValueError, match="must have one shape"):
        Knapsack([[1, 2]], [[1, 2, 3]])


def test_repair_of_random_solutions_is_feasible_idempotent_and_greedy():
    p = Knapsack.generate(n_items=250, n_knapsacks=4, seed=2)
    X = np.random.default_rng(0).random((64, 250)) < 0.8
    R = p.repair(X)
    assert np.all(R @ p.weights.T <= p.capacities)  # every knapsack fits
    assert np.all(R <= X)  # only removes
    np.testing.assert_array_equal(p.repair(R), R)
    # greedy: putting back the last item dropped would overflow some knapsack
    for x, r in zip(X[:8], R[:8], strict=True):
        dropped = [j for j in p.removal_order if x[j] and not r[j]]
        if dropped:
            back = r.copy()
            back[dropped[-1]] = True
            assert np.any(back @ p.weights.T > p.capacities)


class Recording(Knapsack):
    """A knapsack that remembers how infeasible every solution it was given was."""

    def _evaluate(self, X, out, *args, **kwargs):
        super()._evaluate(X, out, *args, **kwargs)
        self.worst = max(getattr(self, "worst", -np.inf), float(np.max(out["G"])))
        self.seen = getattr(self, "seen", 0) + len(X)


def test_mqea_on_binary_variables_never_evaluates_an_unrepaired_solution():
    base = Knapsack.generate(n_items=100, n_knapsacks=2, seed=3)
    problem = Recording(base.weights, base.profits)
    res = minimize(problem, MQEA(repair=KnapsackRepair()), ("n_eval", 500), seed=1)
    assert problem.seen == 500 and problem.worst <= 0
    assert res.X.dtype == bool and res.X.shape[1] == 100  # one Q-bit per item, no decoding
    assert np.all(res.X @ base.weights.T <= base.capacities)
    np.testing.assert_array_equal(res.F, -base.profit(res.X))


def test_mqea_and_nsga2_run_on_the_same_knapsack():
    problem = Knapsack.generate(n_items=80, n_knapsacks=2, seed=5)
    nsga2 = NSGA2(
        pop_size=50,
        sampling=BinaryRandomSampling(),
        crossover=TwoPointCrossover(),
        mutation=BitflipMutation(),
        repair=KnapsackRepair(),
        eliminate_duplicates=True,
    )
    for algorithm in (nsga2, MQEA(repair=KnapsackRepair())):
        res = minimize(problem, algorithm, ("n_eval", 1000), seed=2)
        g = problem.normalised(res.F)
        assert np.all((0 <= g) & (g <= 1)) and len(res.F) >= 1


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: Knapsack([[True, False]], [[1, 2]]), "weights must be numbers"),
        (lambda: Knapsack([["1", "2"]], [[1, 2]]), "weights must be numbers"),
        (lambda: Knapsack([[1, 2]], [[1, 2]], capacities=["x"]), "capacities must be numbers"),
        (lambda: Knapsack.generate(5, 2, seed=-1), "seed must be an integer >= 0"),
        (lambda: Knapsack.generate(5, 2, seed=1.5), "seed must be an integer >= 0"),
        (lambda: SMALL.repair(np.array([[0.3, 1, 0, 1]])), "must be 0/1"),
        (lambda: SMALL.profit(np.array([[np.nan, 1, 0, 1]])), "must be 0/1"),
        (lambda: SMALL.repair(np.ones((2, 3))), r"shape \(P, 4\)"),
    ],
)
def test_bad_instances_and_solutions_are_refused(build, message):
    with pytest.raises(ValueError, match=message):
        build()
