"""FourLinkImpulseMuJoCo-v0: the chain env's spaces and checks, a real foot under any controller."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import posture_gym  # noqa: F401
from posture_gym.control.policy import ILQRPolicy
from posture_gym.model import FourLinkModel
from posture_gym.twin.simulator import MuJoCoTwin


def test_the_mujoco_env_has_the_chain_envs_spaces_and_passes_gymnasiums_checks():
    env = gym.make("FourLinkImpulseMuJoCo-v0")
    ref = gym.make("FourLinkImpulse-v0")
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    obs_ref, _ = ref.reset(seed=0)
    assert np.abs(obs - obs_ref).max() < 0.02  # the same push on a flat foot: the same state
    assert {"foot", "contact_force", "cop", "cop_margin", "tipped", "slipped"} <= set(info)
    assert info["contact_force"][1] > 0 and info["cop_margin"] > 0
    with pytest.raises(ValueError, match="out of range"):
        env.step(np.full(4, 2.0, dtype=np.float32))
    env.close()


def test_an_ilqr_policy_runs_in_the_mujoco_env_unchanged_and_a_high_gain_one_tips_the_foot():
    env = gym.make("FourLinkImpulseMuJoCo-v0")
    weights = [2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6]  # within the paper's bounds
    policy = ILQRPolicy(weights)
    obs, _ = env.reset(seed=0)
    state, tipped = None, False
    for t in range(60):
        action, state = policy.predict(obs, state, episode_start=t == 0)
        obs, reward, terminated, truncated, info = env.step(action)
        tipped |= info["tipped"]
        if terminated:
            break
    assert tipped and terminated  # 500 N m at the ankle: no foot holds it
    env.close()


def test_a_robot_at_rest_and_a_push_of_nothing_are_fine():
    chain = FourLinkModel()
    twin = MuJoCoTwin(chain)  # the foot starts resting in the floor: it carries the weight at once
    assert twin.contact().fz[0] == pytest.approx(twin.total_mass * chain.gravity, rel=1e-6)
    touching = MuJoCoTwin(chain, settle=False)  # just touching: MuJoCo excludes that contact
    contact = touching.contact()
    assert contact.fz[0] == 0.0 and np.isnan(contact.cop[0])
    for push in (None, {"force": 0.0, "duration": 0.5}):
        env = gym.make("FourLinkImpulseMuJoCo-v0", push=push)
        obs, info = env.reset(seed=0)
        assert info["contact_force"][1] == pytest.approx(twin.total_mass * chain.gravity, rel=1e-6)
        _, _, terminated, _, info = env.step(np.zeros(4, dtype=np.float32))
        assert not terminated and info["contact_force"][1] > 0.5 * twin.total_mass * chain.gravity
    # joints past their stops: the limit forces are not ground reaction
    twin.reset(np.r_[chain.joint_ranges[:, 1] + 0.3, np.zeros(4)])
    assert twin.data.nefc > 0 and twin.contact().fz[0] == 0.0


def test_a_push_shorter_than_a_mujoco_step_keeps_its_impulse():
    """20 N for 0.4 ms (less than the twin's 1 ms step) used to vanish: the robot stood."""
    short = gym.make("FourLinkImpulseMuJoCo-v0", push={"force": 20.0, "duration": 0.0004})
    same = gym.make("FourLinkImpulseMuJoCo-v0", push={"force": 8.0, "duration": 0.001})
    a, _ = short.reset(seed=0)
    b, _ = same.reset(seed=0)
    assert abs(a[-1]) > 0 or abs(a[-2]) > 0  # the push moved the robot
    np.testing.assert_allclose(a, b, atol=1e-12)  # the same impulse, 8 mN s, in one step
    for _ in range(500):
        _, _, terminated, _, _ = short.step(np.zeros(4))
        if terminated:
            break
    assert terminated  # under zero torque it falls, as in the chain env


def test_a_push_that_blows_the_twin_up_is_refused_not_reset_silently():
    env = gym.make("FourLinkImpulseMuJoCo-v0", push={"impulse": 1e6})
    with pytest.raises(ValueError, match="made MuJoCo's simulation unstable"):
        env.reset(seed=0)
    env = gym.make("FourLinkImpulseMuJoCo-v0")
    obs, info = env.reset(seed=0)
    assert info["unstable"] is False
