"""MPCPolicy: a receding-horizon ILQR that replans from the measured state."""

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.control import ILQRPolicy, MPCPolicy
from posture_gym.control.mpc import DEFAULT_WEIGHTS
from posture_gym.tuning import load_mpc_policy, load_policy

WEIGHTS = [2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6]


def episode(env, policy, steps, seed=0):
    """Actions and observations of ``steps`` steps of ``policy`` in ``env`` (stops at a fall)."""
    obs, _ = env.reset(seed=seed)
    state, start, actions, observations = None, True, [], [obs]
    for _ in range(steps):
        action, state = policy.predict(obs, state, start)
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        actions.append(action)
        observations.append(obs)
        if terminated or truncated:
            break
    return np.array(actions), np.array(observations), terminated


def test_over_the_whole_episode_without_replanning_it_is_the_one_shot_ilqr_policy():
    env = gym.make("FourLinkImpulse-v0")
    one_shot = episode(env, ILQRPolicy(WEIGHTS), 120)[0]
    mpc = MPCPolicy(
        WEIGHTS,
        horizon=5.0,
        period=None,
        feasibility=None,
        box="clamp",
        start_iterations=3,
        terminal="weights",
    )  # the paper's terminal cost: the LQR value beyond the horizon is another controller
    assert mpc.horizon_steps == 500
    np.testing.assert_allclose(episode(env, mpc, 120)[0], one_shot, rtol=0, atol=1e-12)
    assert mpc.timing()["replans"] == 0 and mpc.timing()["starts"] == 1


def replanned(horizon, iterations):
    """A plan converged from the post-push state, and the plan of a warm replan from the
    state it predicted one step on."""
    mpc = MPCPolicy(tol=1e-9, start_iterations=50, iterations=iterations, horizon=horizon)
    obs, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
    mpc.predict(obs, episode_start=True)
    u = mpc.plan.u[0].copy()
    mpc.predict(mpc.plan.x[0, 1].copy(), np.array([1]), episode_start=False)
    assert mpc.timing()["replans"] == 1
    return u, mpc.plan.u[0].copy()


def test_a_warm_replan_from_the_state_the_plan_predicted_keeps_the_plan():
    old, new = replanned(2.0, 2)
    assert np.abs(new[:-1] - old[1:]).max() < 0.1  # N m, against limits of 500
    # with a short horizon the plan moves as its horizon recedes, but two warm iterations
    # land where fifty do: the warm start is converged, not a guess
    old, warm = replanned(0.5, 2)
    _, converged = replanned(0.5, 50)
    assert np.abs(warm[:-1] - old[1:]).max() > 1.0
    np.testing.assert_allclose(warm, converged, rtol=0, atol=0.1)  # N m: 0.02 % of the limits


def test_a_batch_replans_together_as_its_robots_would_alone(threads):
    pushes = [{"force": f, "duration": 0.5} for f in (10.0, 20.0, 25.0)]
    envs = [gym.make("FourLinkImpulse-v0", push=p) for p in pushes]
    observations = np.array([e.reset(seed=0)[0] for e in envs])
    batched, alone = MPCPolicy(horizon=0.3), [MPCPolicy(horizon=0.3) for _ in envs]
    state, start = None, True
    for _ in range(6):
        actions, state = batched.predict(observations, state, start)
        singles = [p.predict(o, None, start)[0] for p, o in zip(alone, observations, strict=True)]
        np.testing.assert_allclose(actions, np.array(singles), rtol=0, atol=1e-9)
        start = False
        observations = np.array([e.step(a)[0] for e, a in zip(envs, actions, strict=True)])
    assert batched.timing()["replans"] == 5  # one batched solve per step, not one per robot
    # a new episode for one robot plans it alone, cold; the others replan warm together
    batched.predict(observations, state, np.array([False, True, False]))
    assert batched.timing()["starts"] == 2 and batched.timing()["replans"] == 6


@pytest.mark.parametrize("push_mode", ["unactuated", "actuated"])
def test_the_default_stands_on_the_papers_push_in_the_chain_and_on_a_real_foot(push_mode):
    for env_id in ("FourLinkImpulse-v0", "FourLinkImpulseMuJoCo-v0"):
        actions, observations, fell = episode(gym.make(env_id, push_mode=push_mode), MPCPolicy(), 500)
        assert not fell and len(actions) == 500, env_id
        assert np.abs(observations[-1][:4] - [np.pi / 2, 0, 0, np.pi]).max() < 0.01
    assert np.allclose(MPCPolicy().weights, DEFAULT_WEIGHTS)


def test_timing_is_kept_for_every_replan_beside_the_control_period():
    mpc = MPCPolicy(horizon=0.2, period=3)
    actions = episode(gym.make("FourLinkImpulse-v0"), mpc, 10)[0]
    timing = mpc.timing()
    assert len(actions) == 10 and timing["starts"] == 1 and timing["replans"] == 3  # steps 3, 6, 9
    assert 0 < timing["median"] <= timing["p99"] <= timing["worst"] and timing["dt"] == 0.01
    assert np.isnan(MPCPolicy().timing()["median"])


def test_a_replan_that_diverges_keeps_the_robot_on_its_last_plan(monkeypatch):
    mpc = MPCPolicy(horizon=0.2)
    obs, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
    mpc.predict(obs, episode_start=True)
    kept = mpc.plan.u[0, 1].copy()
    real = mpc.ilqr.solve

    def diverging(*args, **kwargs):
        result = real(*args, **kwargs)
        result.u[:] = np.nan
        return result

    monkeypatch.setattr(mpc.ilqr, "solve", diverging)
    action, _ = mpc.predict(obs, np.array([1]), episode_start=False)
    assert np.all(np.isfinite(action))
    np.testing.assert_allclose(mpc.plan.u[0, 1], kept)
    action, _ = mpc.predict(obs, episode_start=True)  # a cold plan that diverges: zero torque
    np.testing.assert_array_equal(action, np.zeros(4, np.float32))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon": 0.0}, "horizon must be"),
        ({"horizon": 0.004}, "at least one control step"),
        ({"horizon": 6.0}, r"at most the episode \(5 s\)"),
        ({"period": 0}, "period must be"),
        ({"period": 0.5}, "period must be"),
        ({"iterations": 0}, "iterations must be"),
        ({"weights": [1.0] * 11}, r"shape \(12,\)"),
        ({"weights": [-1.0] * 12}, "finite and >= 0"),
        ({"box": "cube"}, "box"),
        ({"model": "robot"}, "PlanarChain"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MPCPolicy(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"state": np.zeros(3), "episode_start": False}, r"state must be one whole step count per env \(2\)"),
        ({"state": [np.nan, 1]}, "state must be one whole step count"),
        ({"state": [0.7, 1.9]}, "whole step counts >= 0"),
        ({"episode_start": np.zeros(3, bool)}, r"episode_start must be one bool, or one per env \(2\)"),
        ({"episode_start": "no"}, "episode_start must be one bool"),
        ({"episode_start": [2, 0]}, "episode_start must be one bool"),
    ],
)
def test_bad_predict_arguments_are_refused_by_name(kwargs, message):
    upright = np.array([np.pi / 2, 0, 0, np.pi, 0, 0, 0, 0])
    for policy in (MPCPolicy(horizon=0.1), ILQRPolicy(WEIGHTS)):  # one check for both
        with pytest.raises(ValueError, match=message):
            policy.predict(np.tile(upright, (2, 1)), **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"normalize_actions": "no"}, "normalize_actions must be True or False"),
        ({"weights": np.ones(12) * (1 + 1j)}, "weights must be 12 real numbers"),
        ({"weights": "abc"}, "weights must be 12 real numbers"),
        ({"cost_terms": 5}, "cost_terms must be a sequence of CostTerm"),
        ({"horizon": 0.016}, "a whole number of control steps of 0.01 s"),
    ],
)
def test_more_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MPCPolicy(**kwargs)


def test_bad_observations_are_refused_by_name():
    mpc = MPCPolicy(horizon=0.1)
    with pytest.raises(ValueError, match=r"observation must have shape \(8,\)"):
        mpc.predict(np.zeros(7))
    obs = np.zeros(8)
    obs[3] = np.nan
    with pytest.raises(ValueError, match="env 0, entry 3 is nan"):
        mpc.predict(obs)
    with pytest.raises(ValueError, match=r"observation holds no env: shape \(0, 8\)"):
        mpc.predict(np.zeros((0, 8)))


def test_a_tuned_pick_is_rebuilt_from_its_run_record():
    mpc = load_mpc_policy("docs/reproduction/run.json", "Case 1 (belief)", "feasible", horizon=0.4)
    one_shot = load_policy("docs/reproduction/run.json", "Case 1 (belief)", "feasible")
    np.testing.assert_array_equal(mpc.weights, one_shot.weights)
    assert mpc.horizon_steps == 40 and mpc.feasibility is not None and mpc.tol == one_shot.tol
    with pytest.raises(ValueError, match="name must be a string"):
        load_mpc_policy("docs/reproduction/run.json", ["Case 1 (belief)"], "feasible")
    with pytest.raises(ValueError, match="has no controller 'Case 9'"):
        load_mpc_policy("docs/reproduction/run.json", "Case 9", "feasible")
    with pytest.raises(
        ValueError, match=r"run.json: experiment 'feasible', controller 'Case 1 \(belief\)': horizon"
    ):
        load_mpc_policy("docs/reproduction/run.json", "Case 1 (belief)", "feasible", horizon=9.0)


def test_the_lqr_value_beyond_the_horizon_is_the_riccati_solution_of_each_robots_weights():
    from scipy.linalg import solve_discrete_are

    W = np.array([WEIGHTS, 0.5 * np.asarray(WEIGHTS)])
    mpc = MPCPolicy(W)
    A, B = mpc.ilqr.dynamics.linearize(mpc.model.upright_state[None], np.zeros((1, 4)))
    for i, w in enumerate(W):
        P = solve_discrete_are(A[0], B[0], np.diag(w[:8]), np.diag(w[8:]))
        np.testing.assert_allclose(mpc._values[i], P, rtol=1e-8)
    assert MPCPolicy(WEIGHTS, terminal="weights")._values is None
    with pytest.raises(ValueError, match="terminal must be one of"):
        MPCPolicy(terminal="infinite")
