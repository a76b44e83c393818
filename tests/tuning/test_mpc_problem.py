"""PostureProblem(controller="mpc"): a population of replanning controllers, closed loop."""

import numpy as np
import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.optimize import minimize

from posture_gym.control.mpc import DEFAULT_WEIGHTS
from posture_gym.control.observer import PushObserver
from posture_gym.objectives import evaluate
from posture_gym.push import PAPER_PUSH
from posture_gym.tuning.problem import FEASIBLE_WEIGHT_UPPER, PostureProblem
from posture_gym.tuning.scoring import run_episode

W = np.array([DEFAULT_WEIGHTS, 0.5 * np.array(DEFAULT_WEIGHTS)])


def mpc_problem(**kw):
    return PostureProblem(
        controller="mpc", feasibility=True, weight_upper=FEASIBLE_WEIGHT_UPPER, record_history=False, **kw
    )


@pytest.mark.parametrize(
    "push_mode, observer", [("unactuated", True), ("actuated", None), ("actuated", {"gain": 0.2})]
)
def test_the_population_replanning_together_is_each_controller_in_the_env(push_mode, observer):
    problem = mpc_problem(horizon=150, push_mode=push_mode, mpc={"observer": observer})
    objectives, run, traj = problem.simulate(W)
    assert not run.diverged.any() and run.policy.timing()["replans"] == 149  # one batched replan a step
    for i, w in enumerate(W):
        episode, _, fell = run_episode(problem.mpc_policy(w), PAPER_PUSH, steps=150, push_mode=push_mode)
        assert fell == objectives.fell[i]
        np.testing.assert_allclose(episode.x[0], traj.x[i], rtol=0, atol=1e-9)
        np.testing.assert_allclose(evaluate(episode, problem.model).F[0], objectives.F[i], atol=1e-9)


def test_the_mpc_problem_in_the_twin_is_the_mujoco_envs_episode():
    problem = mpc_problem(horizon=100, simulator="mujoco", push_mode="actuated")
    out = problem.evaluate_batch(W[:1])
    _, _, trial = problem.simulate(W[:1])
    episode, _, fell = run_episode(
        problem.mpc_policy(W[0]), PAPER_PUSH, steps=100, simulator="mujoco", push_mode="actuated"
    )
    assert not fell and out["fell"][0] == 0.0 and out["G"].shape == (1, 3)
    np.testing.assert_allclose(episode.x[0], trial.x[0], atol=1e-4)


def test_an_mpc_problem_is_recorded_rebuilt_and_optimised_by_any_pymoo_algorithm():
    problem = mpc_problem(horizon=40, mpc={"horizon": 0.2, "period": 2})
    assert problem.settings["controller"] == "mpc"
    expected = {
        "horizon": 0.2,
        "iterations": 2,
        "period": 2,
        "start_iterations": None,
        "terminal": "lqr",
        "observer": {"gain": 0.5, "limit": 500.0, "min_fit": 0.9, "window": 5},
    }
    assert problem.settings["mpc"] == expected
    rebuilt = PostureProblem.from_settings(problem.settings)
    assert rebuilt.mpc == problem.mpc and rebuilt.mpc_policy(W[0]).horizon_steps == 20
    assert rebuilt.mpc_policy(W[0]).observer == PushObserver()
    blind = mpc_problem(horizon=40, mpc={"horizon": 0.2, "observer": None})
    assert blind.settings["mpc"]["observer"] is None
    assert PostureProblem.from_settings(blind.settings).mpc_policy(W[0]).observer is None
    # a record made before MPCs had an observer rebuilds the MPC it tuned: without one
    old = {**problem.settings, "mpc": {k: v for k, v in expected.items() if k != "observer"}}
    assert PostureProblem.from_settings(old).mpc_policy(W[0]).observer is None
    res = minimize(problem, NSGA2(pop_size=4), ("n_gen", 1), seed=1)
    assert res.pop.get("F").shape == (4, 3) and np.isfinite(res.pop.get("F")).all()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"controller": "lqr"}, "controller must be one of"),
        ({"mpc": {"horizon": 0.5}}, "mpc settings are for controller='mpc'"),
        ({"controller": "mpc", "mpc": {"horizn": 0.5}}, r"unknown mpc setting\(s\) \['horizn'\]"),
        ({"controller": "mpc", "mpc": [0.5]}, "mpc settings must be a dict"),
        ({"controller": "mpc", "mpc": {"observer": {"gian": 0.1}}}, r"unknown observer option\(s\)"),
        ({"controller": "mpc", "mpc": {"observer": {"gain": 1.5}}}, "gain must be a finite number > 0"),
        ({"controller": "mpc", "mpc": {"observer": "yes"}}, "observer must be a PushObserver"),
    ],
)
def test_bad_mpc_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PostureProblem(**kwargs)


def test_a_horizon_longer_than_the_episode_or_a_problem_without_mpc_is_refused():
    with pytest.raises(ValueError, match="horizon must be at most the episode"):
        mpc_problem(horizon=30, mpc={"horizon": 0.5}).mpc_policy(W[0])
    with pytest.raises(ValueError, match="controller='ilqr'"):
        PostureProblem().mpc_policy(W[0])


@pytest.mark.parametrize(
    "mpc", [{"horizon": float("nan")}, {"period": 0}, {"iterations": 2.5}, {"horizon": 0.505}]
)
def test_mpc_settings_are_checked_when_the_problem_is_built_not_at_its_first_evaluation(mpc):
    with pytest.raises(ValueError, match=r"horizon|period|iterations"):
        PostureProblem(controller="mpc", mpc=mpc)
    with pytest.raises(ValueError, match="horizon must be at most the episode"):
        PostureProblem(controller="mpc", horizon=20)
