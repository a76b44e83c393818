"""Controllers replayed in the twin: outcomes, and what the replay refuses."""

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.model import FourLinkModel
from posture_gym.twin.mjcf import TwinSettings


def test_non_finite_torques_and_bad_control_steps():
    from posture_gym.control.policy import Plan
    from posture_gym.twin.replay import replay_in_twin

    chain = FourLinkModel()
    x = np.tile(chain.upright_state, (2, 31, 1))
    u = np.zeros((2, 30, 4))
    u[1, 10:] = np.nan  # the second controller's plan stops being finite at step 10
    plan = Plan(x, u, np.zeros((2, 30, 4, 8)), (-chain.torque_limits, chain.torque_limits), "open")
    trial = replay_in_twin(chain, plan, None, 30)
    assert list(trial.outcome) == ["stands", "diverged"] and trial.event_time[1] == pytest.approx(0.11)
    with pytest.raises(ValueError, match="whole multiple"):
        replay_in_twin(chain, plan, None, 30, dt=0.0015)
    with pytest.raises(ValueError, match="whole multiple"):
        gym.make("FourLinkImpulseMuJoCo-v0", dt=0.0005)
    with pytest.raises(ValueError, match="steps"):
        replay_in_twin(chain, plan, None, 2.5)
    with pytest.raises(ValueError, match="timestep"):
        TwinSettings(timestep=1.0)


def test_the_actuated_twin_replay_is_the_actuated_mujoco_envs_episode():
    from posture_gym.control.policy import ILQRPolicy
    from posture_gym.push import PAPER_PUSH
    from posture_gym.tuning.problem import PostureProblem
    from posture_gym.tuning.scoring import run_episode

    problem = PostureProblem(simulator="mujoco", push_mode="actuated", horizon=120)
    w = problem.xl + 0.5 * (problem.xu - problem.xl)
    objectives, _, trial = problem.simulate(w[None])
    policy = ILQRPolicy(w, max_iter=problem.max_iter, init=problem.init)
    episode, _, fell = run_episode(policy, PAPER_PUSH, steps=120, simulator="mujoco", push_mode="actuated")
    assert fell == objectives.fell[0] == (trial.outcome[0] != "stands")
    # the same physics, the twin's state at every step, though one is a copy among P
    np.testing.assert_allclose(episode.x[0], trial.x[0], atol=1e-4)
    limp, _, _ = PostureProblem(simulator="mujoco", horizon=120).simulate(w[None])
    assert not np.allclose(limp.F, objectives.F)
