"""Scoring any controller on pushes and scenario sets, the same way for all."""

from pathlib import Path

import numpy as np
import pytest

from posture_gym.control.policy import ILQRPolicy
from posture_gym.push import PAPER_PUSH
from posture_gym.tuning.problem import PostureProblem
from posture_gym.tuning.runs import RunRecord
from posture_gym.tuning.scenarios import ScenarioSet
from posture_gym.tuning.scoring import run_episode

RUN = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "run.json"


def test_an_ilqr_policy_scored_as_an_agent_on_scenarios_matches_the_scenario_problem():
    """The agents' path (episodes of the env with the scenario's robot, push point and
    delay) and the problem's batched replay agree for the same controller."""
    from posture_gym.tuning.scoring import score_scenarios

    run = RunRecord.load(RUN)
    scenarios = ScenarioSet.parse(
        [
            {"push": {"force": 20.0, "duration": 0.5}, "mass_scale": [1, 1, 1.2, 1]},
            {"push": {"force": 8.0, "duration": 0.3}, "push_link": 1},
            {"torque_delay": 2},
            {"push": {"impulse": 5.0}, "length_scale": 1.1},
        ]
    )
    problem = run.problem("feasible", scenarios=scenarios)
    name, w = next(iter(run.weights("feasible").items()))
    expected, _, _ = problem.simulate_scenarios(w[None])
    policy = run.policy(name, "feasible", problem=run.problem("feasible"))
    got, returns = score_scenarios(
        policy, scenarios, problem.model, tolerance_deg=problem.tolerance_deg, dt=problem.dt
    )
    np.testing.assert_array_equal(got.fell, [o.fell[0] for o in expected])
    assert got.fell.any() and not got.fell.all()
    np.testing.assert_allclose(got.F, np.concatenate([o.F for o in expected]), rtol=1e-6, atol=1e-9)
    assert returns.shape == (4,)


def test_scoring_refuses_bad_episodes_and_takes_set_names():
    from posture_gym.control.policy import ILQRPolicy
    from posture_gym.tuning.scoring import run_episode, score, score_scenarios

    policy = ILQRPolicy([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])
    for kwargs, match in (
        ({"steps": 2.5}, "steps must be an integer"),
        ({"steps": True}, "steps must be an integer"),
        ({"steps": 10, "torque_delay": 10}, "torque_delay must be an integer >= 0 and <="),
        ({"steps": 10, "sensor_noise": [["a"] * 8] * 10}, "sensor_noise must be an array of numbers"),
        ({"steps": 10, "sensor_noise": np.zeros((9, 8))}, "sensor_noise must have shape"),
    ):
        with pytest.raises(ValueError, match=match):
            run_episode(policy, **kwargs)
    with pytest.raises(ValueError, match="at least one push"):
        score(policy, [])
    objectives, returns = score_scenarios(policy, "paper", steps=50)
    assert objectives.F.shape == (1, 3) and returns.shape == (1,)


def test_an_episode_takes_a_numpy_seed():
    from posture_gym.control import ILQRPolicy
    from posture_gym.push import PAPER_PUSH
    from posture_gym.tuning.scoring import run_episode

    policy = ILQRPolicy([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])
    a = run_episode(policy, PAPER_PUSH, steps=20, seed=np.int64(3))
    b = run_episode(policy, PAPER_PUSH, steps=20, seed=3)
    np.testing.assert_array_equal(a[0].x, b[0].x)


def test_an_ilqr_policy_planned_at_another_time_step_is_refused():
    from posture_gym.control.discretization import discretize
    from posture_gym.control.ilqr import ILQR
    from posture_gym.control.policy import ILQRPolicy
    from posture_gym.model import FourLinkModel
    from posture_gym.push import PAPER_PUSH
    from posture_gym.tuning.scoring import run_episode

    policy = ILQRPolicy(np.ones(12), ilqr=ILQR(discretize(FourLinkModel(), 0.02), horizon=50))
    with pytest.raises(ValueError, match=r"plans in steps of 0\.02 s but the env steps 0\.01 s"):
        run_episode(policy, PAPER_PUSH, steps=10)
    traj, _, _ = run_episode(policy, PAPER_PUSH, steps=10, dt=0.02)  # the same step: fine
    assert traj.x.shape[1] == 11


def test_the_actuated_problem_measures_what_an_ilqr_policy_does_in_the_actuated_env():
    problem = PostureProblem(push_mode="actuated")
    rng = np.random.default_rng(0)
    W = problem.xl + (problem.xu - problem.xl) * rng.random((2, problem.n_var))
    objectives, _, traj = problem.simulate(W)
    np.testing.assert_array_equal(traj.x[:, 0], np.tile(problem.model.upright_state, (2, 1)))
    for i, w in enumerate(W):
        policy = ILQRPolicy(w, max_iter=problem.max_iter, init=problem.init)
        episode, _, fell = run_episode(policy, PAPER_PUSH, push_mode="actuated")
        assert fell == objectives.fell[i]
        np.testing.assert_allclose(episode.x[0], traj.x[i], atol=1e-6)  # float32 actions
    unactuated, _, _ = PostureProblem().simulate(W)
    assert not np.allclose(unactuated.F, objectives.F)
    rebuilt = PostureProblem.from_settings(problem.settings)
    assert rebuilt.push_mode == "actuated" and problem.settings["push_mode"] == "actuated"
    with pytest.raises(ValueError, match="push_mode must be one of"):
        PostureProblem(push_mode="during")
