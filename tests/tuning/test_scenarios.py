"""Scenario sets: one push is today's problem exactly, aggregates order as they must, model
error changes outcomes, and bad sets are refused by name."""

import numpy as np
import pytest
from pymoo.optimize import minimize

from optimizers import MQEA
from posture_gym.tuning.problem import PostureProblem
from posture_gym.tuning.scenarios import SCENARIO_SETS, Scenario, ScenarioSet

RNG = np.random.default_rng(0)


def _weights(problem, n):
    return problem.xl + RNG.random((n, problem.n_var)) * (problem.xu - problem.xl)


def test_a_set_of_the_paper_push_is_the_single_push_problem_exactly():
    plain = PostureProblem(record_history=False)
    one = PostureProblem(record_history=False, scenarios="paper")
    X = _weights(plain, 6)
    a, b = plain.evaluate_batch(X), one.evaluate_batch(X)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_worst_case_is_never_better_than_the_mean_and_a_quantile_lies_between():
    robust = SCENARIO_SETS["robust"]
    problems = {
        agg: PostureProblem(record_history=False, scenarios=robust.with_aggregate(agg))
        for agg in ("mean", "worst", 0.5)
    }
    X = _weights(problems["mean"], 6)
    F = {agg: p.evaluate_batch(X)["F"] for agg, p in problems.items()}
    assert np.all(F["worst"] >= F["mean"] - 1e-12)
    assert np.all(F["worst"] >= F[0.5] - 1e-12)
    assert np.any(F["worst"] > F["mean"])  # the scenarios do differ


def test_some_weights_stand_on_the_nominal_robot_and_fall_with_a_20_percent_heavier_torso():
    pair = ScenarioSet((Scenario(), Scenario(mass_scale=(1.0, 1.0, 1.2, 1.0))))
    problem = PostureProblem(record_history=False, scenarios=pair)
    objectives, _, _ = problem.simulate_scenarios(_weights(problem, 40))
    nominal, heavy = objectives[0].fell, objectives[1].fell
    assert np.any(~nominal & heavy)
    out = problem.evaluate_batch(_weights(problem, 4))
    assert set(np.unique(out["fell"])) <= {0.0, 0.5, 1.0}  # the fraction of scenarios fallen


def test_scenarios_with_feasibility_take_the_worst_constraint_and_optimise():
    problem = PostureProblem(record_history=False, scenarios="robust", feasibility=True, horizon=200)
    res = minimize(problem, MQEA(pop_size=10, n_observations=1), ("n_eval", 20), seed=1)
    assert res.pop.get("G").shape == (10, 3)
    rebuilt = PostureProblem.from_settings(problem.settings, record_history=False)
    assert rebuilt.scenarios == problem.scenarios and rebuilt.settings == problem.settings
    X = _weights(problem, 3)
    np.testing.assert_array_equal(rebuilt.evaluate_batch(X)["G"], problem.evaluate_batch(X)["G"])


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: ScenarioSet.parse("windy"), "unknown scenario set 'windy'"),
        (lambda: Scenario({"force": (10.0, 20.0)}), "fixed numbers, not ranges"),
        (lambda: Scenario(mass_scale=-1.0), "finite factors > 0"),
        (lambda: Scenario(length_scale=float("nan")), "finite factors > 0"),
        (lambda: Scenario(mass_scale=True), "a number or one number per link"),
        (lambda: Scenario({"force": 10.0, "colour": 1}), "unknown push option"),
        (lambda: ScenarioSet((), "mean"), "at least one Scenario"),
        (lambda: ScenarioSet.parse({"scenarios": [{}], "aggregate": 1.5}), r"quantile must lie in \(0, 1\]"),
        (lambda: ScenarioSet.parse({"scenarios": [{}], "aggregate": "median"}), "aggregate must be one of"),
        (lambda: ScenarioSet.parse({"scenarios": [{"mass": 2}]}), "unknown scenario key"),
        (lambda: ScenarioSet.parse({"pushes": []}), "a scenario set dict has 'scenarios'"),
        (lambda: PostureProblem(push={"force": 5.0}, scenarios="robust"), "push or scenarios, not both"),
        (
            lambda: PostureProblem(scenarios=[{"mass_scale": [1.0, 1.2]}]),
            "mass_scale has 2 factors for a 4-link robot",
        ),
    ],
)
def test_bad_scenarios_are_refused_by_name(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_named_sets_and_a_reduce_by_hand():
    assert len(SCENARIO_SETS["held-out"]) == 10 and len(SCENARIO_SETS["paper"]) == 1
    held = {s.push for s in SCENARIO_SETS["held-out"].scenarios}
    robust = {s.push for s in SCENARIO_SETS["robust"].scenarios}
    assert not held & robust  # training and held-out pushes are disjoint
    values = np.array([[[1.0], [3.0], [8.0]]])  # one individual, three scenarios
    s = ScenarioSet((Scenario(), Scenario(), Scenario()))
    assert s.reduce(values)[0, 0] == 4.0
    assert s.with_aggregate("worst").reduce(values)[0, 0] == 8.0
    assert s.with_aggregate(0.5).reduce(values)[0, 0] == 3.0


def test_noise_delay_and_push_height_each_change_the_outcome_and_zero_changes_nothing():
    base = PostureProblem(record_history=False, scenarios="paper")
    X = _weights(base, 4)
    F0 = base.evaluate_batch(X)["F"]
    for change in ({"sensor_noise": (0.01, 0.1)}, {"torque_delay": 3}):
        other = PostureProblem(record_history=False, scenarios=[change])
        assert not np.array_equal(other.evaluate_batch(X)["F"], F0), change
    small = {"force": 8.0, "duration": 0.3}
    shoulder = PostureProblem(record_history=False, scenarios=[{"push": small}])
    hip = PostureProblem(record_history=False, scenarios=[{"push": small, "push_link": 1}])
    assert not np.array_equal(hip.evaluate_batch(X)["F"], shoulder.evaluate_batch(X)["F"])
    same = PostureProblem(
        record_history=False, scenarios=[{"sensor_noise": 0.0, "torque_delay": 0, "seed": 5}]
    )
    np.testing.assert_array_equal(same.evaluate_batch(X)["F"], F0)
    noisy = Scenario(sensor_noise=0.01, seed=3)
    np.testing.assert_array_equal(noisy.noise(10, 4), Scenario(sensor_noise=0.01, seed=3).noise(10, 4))
    assert noisy.noise(10, 4).shape == (10, 8) and Scenario().noise(10, 4) is None


@pytest.mark.parametrize(
    ("scenario", "message"),
    [
        ({"torque_delay": -1}, "torque_delay must be an integer >= 0"),
        ({"torque_delay": 1.5}, "torque_delay must be an integer >= 0"),
        ({"sensor_noise": -0.1}, "sensor_noise must be one finite std >= 0"),
        ({"sensor_noise": (0.1, 0.2, 0.3)}, "sensor_noise must be one finite std >= 0"),
        ({"push_link": 7}, "push_link 7 is not a link of a 4-link robot"),
        ({"seed": -2}, "seed must be an integer >= 0"),
        ({"sensor_noise": "0.1"}, "sensor_noise must be one finite std >= 0"),
        ({"sensor_noise": [True, 0.0]}, "sensor_noise must be one finite std >= 0"),
        ({"mass_scale": [1.0, 1.0, 1.0]}, "mass_scale has 3 factors for a 4-link robot"),
        ({"mass_scale": "1.2"}, "a number or one number per link"),
        ({"torque_delay": 500}, "a torque delay of at least the horizon"),
    ],
)
def test_bad_noise_delay_and_push_links_are_refused(scenario, message):
    with pytest.raises(ValueError, match=message):
        PostureProblem(scenarios=[scenario])


def test_a_scenario_that_topples_the_robot_during_the_push_is_warned_of_and_weights_are_checked():
    with pytest.warns(UserWarning, match="topple the robot during the push"):
        PostureProblem(scenarios=[{"push": {"force": 25.0, "duration": 0.4}, "push_link": 1}])
    problem = PostureProblem(record_history=False, scenarios="paper")
    with pytest.raises(ValueError, match="outside its bounds"):
        problem.simulate_scenarios(problem.xu[None] * 2)


def test_scenarios_and_sets_are_hashable_and_equal_ones_hash_alike():
    a = Scenario({"force": 20.0, "duration": 0.5}, mass_scale=(1.0, 1.0, 1.2, 1.0))
    b = Scenario.from_dict(a.to_dict())
    assert a == b and hash(a) == hash(b)
    assert len({a, b, Scenario({"impulse": 3.0})}) == 2
    assert {ScenarioSet.parse("robust"): 1}[ScenarioSet.parse("robust")] == 1


def test_sensor_noise_may_be_a_numpy_array_like_the_factors():
    a = Scenario(sensor_noise=np.array([0.005, 0.05]), mass_scale=np.array([1.0, 1.0, 1.2, 1.0]))
    assert a == Scenario(sensor_noise=(0.005, 0.05), mass_scale=(1.0, 1.0, 1.2, 1.0))


def test_the_papers_push_spelt_as_a_dict_goes_with_scenarios_and_another_push_does_not():
    from posture_gym.tuning import PostureProblem

    problem = PostureProblem(scenarios="paper", push={"force": 20.0, "duration": 0.5}, record_history=False)
    assert problem.scenarios is not None
    with pytest.raises(ValueError, match="pass push or scenarios, not both"):
        PostureProblem(scenarios="paper", push={"impulse": 5.0}, record_history=False)


def test_a_factor_that_makes_an_unphysical_robot_is_refused_naming_the_scenario():
    from posture_gym.model import FourLinkModel

    with pytest.raises(ValueError, match="scenario 'huge' makes an unphysical robot: masses must lie in"):
        Scenario(mass_scale=1e6, name="huge").robot(FourLinkModel())
    backward = Scenario({"force": -20.0, "duration": 0.5})  # a push backward is allowed
    assert backward.push.magnitude == -20.0
