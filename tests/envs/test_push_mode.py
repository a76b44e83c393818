"""push_mode="actuated": the episode starts before a force push and the controller acts in it.

The same switch in the chain env, the native vector env and the MuJoCo env; under zero
torque the actuated episode passes through the unactuated episode's start state.
"""

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.envs.vector_env import FourLinkImpulseVectorEnv
from posture_gym.model import FourLinkModel
from posture_gym.task import post_push

ZERO = np.zeros(4, dtype=np.float32)


@pytest.mark.parametrize("env_id", ["FourLinkImpulse-v0", "FourLinkImpulseMuJoCo-v0"])
def test_an_unknown_push_mode_is_refused(env_id):
    with pytest.raises(ValueError, match="push_mode must be one of"):
        gym.make(env_id, push_mode="limp")


def test_under_zero_torque_the_actuated_push_ends_where_the_unactuated_episode_starts():
    push = {"force": 20.0, "duration": 0.5}
    env = gym.make("FourLinkImpulse-v0", push=push, push_mode="actuated")
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs, FourLinkModel().upright_state)  # the push is yet to come
    assert info["time"] == 0.0
    for _ in range(50):
        obs, _, terminated, _, info = env.step(ZERO)
        assert not terminated
    after, _ = post_push(FourLinkModel(), push, 0.01)
    np.testing.assert_allclose(obs, after[0], rtol=0, atol=1e-12)
    assert env.unwrapped._push_force == 0.0  # the drawing shows the push over


def test_a_step_partly_under_the_push_is_split_so_the_push_lasts_exactly_its_duration():
    push = {"force": 20.0, "duration": 0.355}  # 35.5 control steps
    coarse = gym.make("FourLinkImpulse-v0", push=push, push_mode="actuated", substeps=2)
    fine = gym.make("FourLinkImpulse-v0", push=push, push_mode="actuated", dt=0.005)
    coarse.reset(seed=0)
    fine.reset(seed=0)
    for _ in range(36):  # the 36th: 5 ms pushed and 5 ms free, as the fine env's 71st and 72nd
        obs, *_ = coarse.step(ZERO)
    for _ in range(72):
        fine_obs, *_ = fine.step(ZERO)
    np.testing.assert_allclose(obs, fine_obs, rtol=0, atol=1e-12)
    longer, _ = post_push(FourLinkModel(), {"force": 20.0, "duration": 0.36}, 0.005)
    assert not np.allclose(obs, longer[0], atol=1e-3)  # a whole last step pushed is another state


def test_the_controller_acts_during_an_actuated_push():
    push = {"force": 20.0, "duration": 0.3}
    limp = gym.make("FourLinkImpulse-v0", push=push, push_mode="actuated")
    stiff = gym.make("FourLinkImpulse-v0", push=push, push_mode="actuated")
    limp.reset(seed=0)
    stiff.reset(seed=0)
    action = np.array([-0.05, 0.0, 0.0, 0.0], dtype=np.float32)
    for _ in range(10):
        a, *_ = limp.step(ZERO)
        b, *_, info = stiff.step(action)
    assert info["torque"][0] == pytest.approx(-25.0)
    assert a[4] != pytest.approx(b[4], abs=1e-3)  # the ankle torque changed the ankle's speed


def test_an_impulse_reads_the_same_in_both_modes():
    push = {"impulse": 8.0}
    a, _ = gym.make("FourLinkImpulse-v0", push=push).reset(seed=0)
    b, _ = gym.make("FourLinkImpulse-v0", push=push, push_mode="actuated").reset(seed=0)
    np.testing.assert_array_equal(a, b)


def test_a_fall_during_an_actuated_push_is_flagged():
    env = gym.make("FourLinkImpulse-v0", push={"force": 80.0, "duration": 2.0}, push_mode="actuated")
    env.reset(seed=0)
    for _ in range(200):
        _, _, terminated, _, info = env.step(ZERO)
        if terminated:
            break
    assert terminated and info["fell_during_push"]


def test_the_vector_env_equals_single_envs_in_the_actuated_reading():
    push = {"force": (10.0, 30.0), "duration": (0.2, 0.555)}
    venv = FourLinkImpulseVectorEnv(num_envs=3, push=push, push_mode="actuated")
    obs, _ = venv.reset(seed=1)
    pending = zip(venv._force, venv._force_duration, strict=True)
    drawn = [{"force": float(f), "duration": float(d)} for f, d in pending]
    assert len({p["force"] for p in drawn}) == 3  # three different pushes
    singles = [gym.make("FourLinkImpulse-v0", push_mode="actuated") for _ in range(3)]
    ref = np.stack([e.reset(options={"push": p})[0] for e, p in zip(singles, drawn, strict=True)])
    np.testing.assert_array_equal(obs, ref)
    rng = np.random.default_rng(0)
    alive = np.ones(3, dtype=bool)
    for _ in range(40):
        actions = rng.uniform(-0.05, 0.05, (3, 4)).astype(np.float32)
        obs, rew, term, _, info = venv.step(actions)
        for i in np.flatnonzero(alive):
            o, r, t, _, single = singles[i].step(actions[i])
            np.testing.assert_allclose(obs[i], o, rtol=0, atol=1e-12)
            assert rew[i] == pytest.approx(r, abs=1e-12) and term[i] == t
            assert info["fell_during_push"][i] == single["fell_during_push"]
            alive[i] = not t
    assert not alive.all()  # one of the three fell: the comparison covered a fall too


def test_the_vector_envs_autoreset_starts_the_next_actuated_push_before_it():
    venv = FourLinkImpulseVectorEnv(num_envs=2, push={"force": 80.0, "duration": 2.0}, push_mode="actuated")
    venv.reset(seed=0)
    for _ in range(200):
        obs, _, term, _, info = venv.step(np.zeros((2, 4), dtype=np.float32))
        if term.any():
            break
    assert term.all() and info["fell_during_push"].all()
    obs, *_ = venv.step(np.zeros((2, 4), dtype=np.float32))  # NEXT_STEP: this step resets them
    np.testing.assert_array_equal(obs, np.tile(FourLinkModel().upright_state, (2, 1)))
    np.testing.assert_array_equal(venv._force_duration, [2.0, 2.0])


def test_the_mujoco_env_pushes_during_the_episode_in_the_actuated_reading():
    limp = gym.make("FourLinkImpulseMuJoCo-v0")
    acting = gym.make("FourLinkImpulseMuJoCo-v0", push_mode="actuated")
    after, _ = limp.reset(seed=0)
    obs, info = acting.reset(seed=0)
    np.testing.assert_allclose(obs, FourLinkModel().upright_state, atol=1e-3)  # on a settling foot
    for _ in range(50):
        obs, _, terminated, _, info = acting.step(ZERO)
        assert not terminated
    # the same 20 N for 0.5 s under zero torque: the same state as the unactuated start
    np.testing.assert_allclose(obs, after, atol=2e-2)
    assert not info["fell_during_push"]
