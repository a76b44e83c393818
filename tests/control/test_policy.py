"""ILQRPolicy in the env: it recovers with sensible weights, falls with absurd ones, and
scores the same through SB3's evaluate_policy as through our own loop."""

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.control.discretization import discretize
from posture_gym.control.ilqr import ILQR
from posture_gym.control.policy import ILQRPolicy, Plan
from posture_gym.control.replay import replay
from posture_gym.model import FourLinkModel
from posture_gym.objectives import evaluate
from posture_gym.trajectory import Trajectory

GOOD = np.array([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])


def run_episode(env, policy, seed=0):
    obs, _ = env.reset(seed=seed)
    state, start, total, xs, us = None, True, 0.0, [obs], []
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        xs.append(obs)
        us.append(info["torque"])
        if terminated or truncated:
            return total, terminated, Trajectory(np.array(xs)[None], np.array(us)[None], env.unwrapped.dt)


def test_closed_loop_policy_recovers_from_the_papers_push():
    env = gym.make("FourLinkImpulse-v0")
    total, fell, traj = run_episode(env, ILQRPolicy(GOOD))
    assert not fell and traj.u.shape[1] == 500
    obj = evaluate(traj, env.unwrapped.model)
    assert obj.f1[0] < 1.0 and obj.f3[0] < 1.0 and not obj.fell[0]
    assert np.all(np.abs(traj.u) <= 500.0)


def test_an_absurd_weight_vector_falls():
    env = gym.make("FourLinkImpulse-v0")
    absurd = np.r_[np.zeros(8), np.full(4, 1e3)]  # no reason to stand, every reason not to push
    total, fell, traj = run_episode(env, ILQRPolicy(absurd))
    assert fell and traj.u.shape[1] < 100
    assert evaluate(traj, env.unwrapped.model).fell[0]


def test_open_loop_replay_of_a_converged_plan_drifts_and_falls():
    """Replaying planned torques open loop (Euler plan, RK4 env) is unstable."""
    model = FourLinkModel()
    x0 = gym.make("FourLinkImpulse-v0").reset(seed=0)[0]
    solver = ILQR(discretize(model, 0.01), horizon=500)
    res = solver.solve(x0, GOOD, max_iter=50, tol=1e-10)
    closed = evaluate(replay(model, Plan.from_result(res, solver.limits, "closed"), x0[None], 500), model)
    opened = evaluate(replay(model, Plan.from_result(res, solver.limits, "open"), x0[None], 500), model)
    assert not closed.fell[0] and opened.fell[0]


def test_predict_has_sb3_shapes_and_normalised_actions():
    env = gym.make("FourLinkImpulse-v0")
    obs, _ = env.reset(seed=0)
    policy = ILQRPolicy(GOOD)
    action, state = policy.predict(obs, episode_start=True)
    assert action.shape == (4,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
    assert env.action_space.contains(action) and state.tolist() == [1]
    batch = np.stack([obs, obs])
    actions, states = policy.predict(batch, state=np.array([5, 0]), episode_start=[False, True])
    assert actions.shape == (2, 4) and states.tolist() == [1, 1]  # the plan changed size: both replanned
    np.testing.assert_allclose(actions[0], actions[1])
    raw = ILQRPolicy(GOOD, normalize_actions=False).predict(obs)[0]
    np.testing.assert_allclose(raw / 500.0, action, rtol=1e-6)


def test_replay_equals_stepping_the_env():
    env = gym.make("FourLinkImpulse-v0")
    policy = ILQRPolicy(GOOD)
    _, _, traj = run_episode(env, policy)
    again = replay(env.unwrapped.model, policy.plan, traj.x[:, 0], traj.u.shape[1])
    # the env receives float32 actions (rounding ~1e-7 of the torque); replay keeps float64
    np.testing.assert_allclose(again.x, traj.x, rtol=0, atol=1e-5)
    np.testing.assert_allclose(again.u, traj.u, rtol=0, atol=1e-2)


def test_sb3_evaluate_policy_gives_our_return():
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    ours, _, _ = run_episode(gym.make("FourLinkImpulse-v0"), ILQRPolicy(GOOD), seed=3)
    venv = DummyVecEnv([lambda: Monitor(gym.make("FourLinkImpulse-v0"))])
    venv.seed(3)
    mean, std = evaluation.evaluate_policy(ILQRPolicy(GOOD), venv, n_eval_episodes=1, deterministic=True)
    assert mean == pytest.approx(ours, rel=1e-9)


def test_bad_weights_raise_value_error():
    with pytest.raises(ValueError, match=r"weights must have shape \(12,\)"):
        ILQRPolicy(np.ones(11))
    with pytest.raises(ValueError, match="finite and >= 0"):
        ILQRPolicy(-np.ones(12))
    with pytest.raises(ValueError, match="loop must be one of"):
        ILQRPolicy(GOOD, loop="half")
