"""mo-FourLinkImpulse-v0: MO-Gymnasium's checks, and its scalarisation is the scalar env's reward."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import posture_gym
from posture_gym.objectives import evaluate
from posture_gym.trajectory import Trajectory

mo_gym = pytest.importorskip("mo_gymnasium")


def _episode(env: gym.Env, seed: int, options: dict, actions: np.ndarray) -> tuple[list, list]:
    env.reset(seed=seed, options=options)
    rewards, infos = [], []
    for a in actions:
        _, r, terminated, truncated, info = env.step(a)
        rewards.append(r)
        infos.append(info)
        if terminated or truncated:
            break
    return rewards, infos


@pytest.mark.parametrize("weights", [None, {"angle": 2.0, "torque": 3.0, "recovery": 0.25}])
def test_linear_reward_with_the_documented_weights_is_the_scalar_envs_reward_step_for_step(weights):
    mo_env = mo_gym.make(posture_gym.MO_ENV_ID, reward_weights=weights)
    w = mo_env.unwrapped.linear_weights
    if weights is not None:
        np.testing.assert_array_equal(w, [weights["angle"], weights["torque"], weights["recovery"]])
    scalarised = mo_gym.wrappers.LinearReward(mo_env, weight=w)
    scalar = gym.make(posture_gym.ENV_ID, reward_weights={**(weights or {}), "form": "linear"})
    rng = np.random.default_rng(7)
    cases = [
        ({"push": None}, np.zeros((60, 4), dtype=np.float32)),  # upright at rest: recovered every step
        ({}, rng.uniform(-0.05, 0.05, (500, 4)).astype(np.float32)),  # the paper's push, weak torques: falls
    ]
    terms = []
    for options, actions in cases:
        ours, infos = _episode(scalarised, 3, options, actions)
        theirs, _ = _episode(scalar, 3, options, actions)
        assert len(ours) == len(theirs)
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)
        terms.append(np.array([i["vector_reward"] for i in infos]))
    standing, falling = terms
    assert np.all(standing[:, 2] == 1.0) and np.all(standing[:, :2] <= 0)
    assert len(falling) < 500 and falling[-1, 2] == 0.0  # the fall forfeits the rest
    assert np.all(falling[:, 0] < 0)


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")  # LinearReward is the point
def test_mo_gymnasiums_checks_pass_and_rewards_lie_in_the_reward_space():
    env = mo_gym.make(posture_gym.MO_ENV_ID)
    check_env(mo_gym.wrappers.LinearReward(env.unwrapped), skip_render_check=True)
    space = env.unwrapped.reward_space
    assert space.shape == (3,) and env.unwrapped.reward_dim == 3
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(100):
        _, r, terminated, truncated, _ = env.step(env.action_space.sample())
        assert r.shape == (3,) and space.contains(r)
        if terminated or truncated:
            env.reset()
    clone = pickle.loads(pickle.dumps(env))
    a, b = env.reset(seed=5)[0], clone.reset(seed=5)[0]
    np.testing.assert_array_equal(a, b)


def test_the_torque_term_is_f2s_norm():
    env = mo_gym.make(posture_gym.MO_ENV_ID, push={"impulse": 2.0})
    x0, _ = env.reset(seed=0)
    rng = np.random.default_rng(1)
    xs, us, terms = [x0], [], []
    for a in rng.uniform(-0.2, 0.2, (30, 4)).astype(np.float32):
        x, r, terminated, _, info = env.step(a)
        xs.append(env.unwrapped.state)
        us.append(info["torque"])
        terms.append(r)
        assert not terminated
    f2 = evaluate(Trajectory(np.array(xs), np.array(us), 0.01), env.unwrapped.model).f2[0]
    limit = env.unwrapped.model.torque_limits[0]
    assert f2 == pytest.approx(-np.mean(np.array(terms)[:, 1]) * limit, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"reward_weights": {"form": "exp"}}, "linear form"),
        ({"reward_weights": {"recovery": -1.0}}, "reward weight 'recovery'"),
        ({"reward_weights": {"tolerance_deg": 0.0}}, "tolerance_deg"),
        ({"reward_weights": "fast"}, "reward_weights must be"),
    ],
)
def test_bad_reward_weights_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        mo_gym.make(posture_gym.MO_ENV_ID, **kwargs)


def test_the_scalar_env_refuses_an_unknown_reward_form():
    with pytest.raises(ValueError, match="reward form"):
        gym.make(posture_gym.ENV_ID, reward_weights={"form": "quadratic"})


def test_a_reward_weights_object_gives_its_weights_to_the_linear_form():
    from posture_gym.task import RewardWeights

    env = mo_gym.make(posture_gym.MO_ENV_ID, reward_weights=RewardWeights(angle=2.0, recovery=3.0))
    np.testing.assert_array_equal(env.unwrapped.linear_weights, [2.0, 0.5, 3.0])
