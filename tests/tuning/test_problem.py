"""PostureProblem: one batched solve per population, penalised falls, pymoo compatibility."""

import numpy as np
import pytest
from pymoo.optimize import minimize

from optimizers import MQEA
from posture_gym.control.ilqr import ILQR
from posture_gym.tuning.problem import EXTRAS, LOWER, UPPER, PostureProblem


def test_bounds_are_the_papers():
    p = PostureProblem()
    assert p.n_var == 12 and p.n_obj == 3
    np.testing.assert_array_equal(p.xl, LOWER)
    np.testing.assert_array_equal(UPPER, [3000] * 4 + [5] * 4 + [1e-5] * 4)


def test_population_is_evaluated_in_one_batched_solve(monkeypatch):
    calls = []
    original = ILQR.solve

    def counting(self, x0, weights, *args, **kwargs):
        calls.append(np.shape(weights))
        return original(self, x0, weights, *args, **kwargs)

    monkeypatch.setattr(ILQR, "solve", counting)
    p = PostureProblem(horizon=150)
    X = np.random.default_rng(0).uniform(p.xl, p.xu, (7, 12))
    out = p.evaluate(X, return_values_of=["F"], return_as_dictionary=True)
    assert calls == [(7, 12)]
    assert out["F"].shape == (7, 3) and np.all(np.isfinite(out["F"]))
    assert len(p.history) == 1 and p.history[0]["X"].shape == (7, 12)


def test_a_falling_individual_is_penalised_and_flagged_not_fatal():
    p = PostureProblem(horizon=200)
    good = np.r_[np.full(4, 2000.0), np.full(4, 2.0), np.full(4, 2e-6)]
    nothing = np.zeros(12)  # no cost on the state: zero torque, the robot falls
    obj, res, traj = p.simulate(np.stack([good, nothing]))
    assert obj.fell.tolist() == [False, True]
    assert np.all(np.isfinite(obj.F))
    assert np.all(obj.F[1] > obj.F[0])


def test_extras_travel_with_the_population():
    p = PostureProblem(horizon=150)
    res = minimize(p, MQEA(pop_size=10, n_observations=1), ("n_gen", 2), seed=0)
    for key in EXTRAS:
        assert res.pop.get(key).shape == (10,)
    assert set(np.unique(res.pop.get("fell"))) <= {0.0, 1.0}


def test_settings_are_recorded_and_bad_ones_rejected():
    p = PostureProblem(max_iter=2, loop="open", push={"impulse": 5.0})
    assert p.settings["max_iter"] == 2 and p.settings["loop"] == "open"
    assert p.push.kind == "impulse" and p.settings["push"]["kind"] == "impulse"
    with pytest.raises(ValueError, match="loop must be one of"):
        PostureProblem(loop="sideways")
    with pytest.raises(ValueError, match="max_iter"):
        PostureProblem(max_iter=0)
    with pytest.raises(ValueError, match="masses must be positive"):
        PostureProblem(model_kwargs={"masses": -1.0})


def test_simulate_refuses_weights_outside_the_bounds_and_evaluate_clips_only_rounding_strays():
    p = PostureProblem(horizon=100)
    w = np.r_[np.full(4, 2000.0), np.full(4, 2.0), np.full(4, 2e-6)]
    inside, _, _ = p.simulate(w[None])
    assert np.all(np.isfinite(inside.F))
    with pytest.raises(ValueError, match=r"weight r_torque\[0\] of individual 1 is 0.01, outside .*1e-05"):
        p.simulate(np.stack([w, np.r_[w[:8], 1e-2, w[9:]]]))
    with pytest.raises(ValueError, match=r"weight q_angle\[0\] of individual 0 is nan"):
        p.simulate(np.full((1, 12), np.nan))
    # pymoo's path clips a rounding stray (it never ends a run): r4 = -1e-12 scores as 0
    stray = p.evaluate(np.r_[w[:11], -1e-12][None], return_values_of=["F"])
    clipped, _, _ = p.simulate(np.r_[w[:11], 0.0][None])
    np.testing.assert_array_equal(stray, clipped.F)
    # and refuses a weight further out, negative or huge, instead of scoring it as the bound
    for far, shown in ((-w, "-2000"), (1e300 * w, "2e[+]303")):
        with pytest.raises(
            ValueError, match=rf"weight q_angle\[0\] of individual 0 is {shown}, outside its bounds"
        ):
            p.evaluate(far[None])


def test_a_five_link_chain_is_tuned_with_weights_sized_from_it():
    from tests.test_model import FIVE_LINK

    p = PostureProblem(model=FIVE_LINK, horizon=120)
    assert p.n_var == 15
    np.testing.assert_array_equal(p.xu, [3000] * 5 + [5] * 5 + [1e-5] * 5)
    assert p.settings["model"] == FIVE_LINK.to_dict()
    X = np.random.default_rng(1).uniform(p.xl, p.xu, (4, 15))
    out = p.evaluate(X, return_values_of=["F", "fell"], return_as_dictionary=True)
    assert out["F"].shape == (4, 3) and np.all(np.isfinite(out["F"]))
    with pytest.raises(ValueError, match=r"weights must have shape \(P, 15\)"):
        p.simulate(np.zeros((2, 12)))


def test_a_misspelt_keyword_is_refused_naming_the_close_match():
    with pytest.raises(TypeError, match=r"'feasiblity' \(did you mean 'feasibility'\?\)"):
        PostureProblem(feasiblity=True)
    with pytest.raises(ValueError, match="init must be one of"):
        PostureProblem(init="warm")
    assert PostureProblem(strict=True, record_history=False).n_var == 12  # pymoo's own keywords pass


def test_a_weight_bound_past_floats_range_is_a_value_error_not_an_overflow():
    from posture_gym.tuning.problem import weight_bounds

    with pytest.raises(ValueError, match="weight_upper must be finite numbers, got one past float's range"):
        weight_bounds(4, [10**400, 1, 1])
