"""RL baselines (stable-baselines3): the SB3 adapter of the native vector env, a PPO smoke run."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv

import posture_gym
from posture_gym import rl
from posture_gym.envs.vector_env import FourLinkImpulseVectorEnv
from posture_gym.objectives import evaluate
from posture_gym.push import PAPER_PUSH
from posture_gym.tuning.scoring import score


def test_native_vec_env_matches_sb3_dummy_vec_env_step_for_step():
    n, push = 3, {"force": 25.0, "duration": 0.3}
    native = rl.NativeVecEnv(FourLinkImpulseVectorEnv(num_envs=n, push=push, autoreset_mode="same_step"))
    dummy = DummyVecEnv([lambda: gym.make("FourLinkImpulse-v0", push=push)] * n)
    a, b = native.reset(), dummy.reset()
    np.testing.assert_allclose(a, b, atol=1e-12)
    rng = np.random.default_rng(0)
    done_seen = False
    for _ in range(60):  # small random torques: the robots fall and restart
        actions = rng.uniform(-0.05, 0.05, (n, 4)).astype(np.float32)
        oa, ra, da, ia = native.step(actions)
        ob, rb, db, ib = dummy.step(actions)
        np.testing.assert_allclose(oa, ob, atol=1e-9)
        np.testing.assert_allclose(ra, rb, rtol=1e-6)
        np.testing.assert_array_equal(da, db)
        for i in np.flatnonzero(da):
            done_seen = True
            np.testing.assert_allclose(
                ia[i]["terminal_observation"], ib[i]["terminal_observation"], atol=1e-9
            )
            assert ia[i]["TimeLimit.truncated"] == ib[i]["TimeLimit.truncated"]
    assert done_seen
    with pytest.raises(ValueError, match="same_step"):
        rl.NativeVecEnv(FourLinkImpulseVectorEnv(num_envs=2))


def test_ppo_trains_a_few_thousand_steps_and_is_scored_with_evaluate(tmp_path):
    path = rl.train("ppo", 4096, tmp_path, seed=0, n_envs=8)
    assert path.is_file() and (tmp_path / "ppo.monitor.csv").is_file()
    steps, returns = rl.learning_curve(tmp_path / "ppo.monitor.csv")
    assert len(returns) > 10 and steps[-1] <= 4096
    agent = rl.load_agent(path)
    objectives, traj, ret = score(agent, [PAPER_PUSH, {"impulse": 3.0}])
    assert objectives.F.shape == (2, 3) and np.all(np.isfinite(objectives.F))
    assert traj.x.shape == (2, 501, 8)
    np.testing.assert_allclose(evaluate(traj, posture_gym.FourLinkModel()).F, objectives.F)


def test_training_is_seeded(tmp_path):
    a = rl.load_agent(rl.train("ppo", 1024, tmp_path / "a", seed=3, n_envs=4))
    b = rl.load_agent(rl.train("ppo", 1024, tmp_path / "b", seed=3, n_envs=4))
    obs = np.zeros((1, 8))
    np.testing.assert_array_equal(
        a.predict(obs, deterministic=True)[0], b.predict(obs, deterministic=True)[0]
    )


def test_bad_input(tmp_path):
    with pytest.raises(ValueError, match="unknown RL algorithm"):
        rl.train("dqn", 100, tmp_path)
    with pytest.raises(FileNotFoundError, match="no model file"):
        rl.load_agent(tmp_path / "missing.zip")


def test_scenario_vec_env_runs_each_scenarios_robot_push_noise_and_delay():
    from posture_gym.tuning.scenarios import Scenario, ScenarioSet

    scenarios = ScenarioSet(
        (
            Scenario({"force": 20.0, "duration": 0.5}),
            Scenario({"force": 20.0, "duration": 0.5}, mass_scale=(1.0, 1.0, 1.2, 1.0)),
            Scenario({"force": 20.0, "duration": 0.5}, sensor_noise=0.01, seed=4),
            Scenario({"force": 20.0, "duration": 0.5}, torque_delay=3),
        )
    )
    env = rl.ScenarioVecEnv(scenarios, robots_per_scenario=2)
    assert env.num_envs == 8
    env.seed(0)
    obs = env.reset()
    np.testing.assert_array_equal(obs[0], obs[1])  # a scenario's robots start alike
    assert not np.allclose(obs[0], obs[4])  # noise is on what the agent sees
    assert np.abs(obs[0] - obs[4]).max() < 0.1
    push_only = rl.NativeVecEnv(
        FourLinkImpulseVectorEnv(
            num_envs=1, push={"force": 20.0, "duration": 0.5}, autoreset_mode="same_step"
        )
    )
    push_only.seed(0)
    start = push_only.reset()[0]
    heavy = FourLinkImpulseVectorEnv(
        num_envs=1,
        model=scenarios.scenarios[1].robot(posture_gym.FourLinkModel()),
        push=scenarios.scenarios[1].push,
    ).reset()[0][0]
    np.testing.assert_allclose(obs[0], start)
    np.testing.assert_allclose(obs[2], heavy)
    assert not np.allclose(start, heavy)  # the heavier torso moves differently under the push
    action = np.full((8, 4), 0.3, dtype=np.float32)
    delayed = [env.step(action)[0] for _ in range(4)]
    reference = [push_only.step(action[:1])[0][0] for _ in range(4)]
    np.testing.assert_allclose(delayed[-1][0], reference[-1])  # no delay: acts at once
    free = rl.NativeVecEnv(
        FourLinkImpulseVectorEnv(
            num_envs=1, push={"force": 20.0, "duration": 0.5}, autoreset_mode="same_step"
        )
    )
    free.seed(0)
    free.reset()
    late = [free.step(np.zeros((1, 4), np.float32))[0][0] for _ in range(3)]
    late.append(free.step(action[:1])[0][0])
    np.testing.assert_allclose(delayed[2][6], late[2])  # three steps of zero torque, then the first action
    np.testing.assert_allclose(delayed[3][6], late[3])


def test_ppo_trains_on_a_named_scenario_set(tmp_path):
    path = rl.train("ppo", 1024, tmp_path, seed=0, n_envs=10, scenarios="robust")
    assert path.is_file()
    _, returns = rl.learning_curve(tmp_path / "ppo.monitor.csv")
    assert len(returns) > 0 and np.all(np.isfinite(returns))
    with pytest.raises(ValueError, match="unknown scenario set"):
        rl.train("ppo", 100, tmp_path, scenarios="nope")


def test_sac_at_its_defaults_trains_and_saves(tmp_path):
    path = rl.train("sac", 400, tmp_path, seed=0, n_envs=4)
    agent = rl.load_agent(path)
    assert agent.learning_starts == 200 and agent.gradient_steps == 2 and agent.n_envs == 4
    assert agent.num_timesteps >= 400
    objectives, _, _ = score(agent, [PAPER_PUSH])
    assert np.all(np.isfinite(objectives.F))


def test_the_algorithm_is_read_from_the_saved_agent_not_its_name(tmp_path):
    import shutil
    import zipfile

    path = rl.train("ppo", 256, tmp_path, seed=0, n_envs=4)
    renamed = shutil.copy(path, tmp_path / "sac_but_really_ppo.zip")
    assert type(rl.load_agent(renamed)).__name__ == "PPO"
    with zipfile.ZipFile(tmp_path / "ppo_not_an_agent.zip", "w") as z:
        z.writestr("data", "{}")
    with pytest.raises(ValueError, match="not an agent saved by stable-baselines3"):
        rl.load_agent(tmp_path / "ppo_not_an_agent.zip")
    from posture_gym.cli import main

    run = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "run.json"
    argv = ["robustness", str(run), "--out", str(tmp_path / "r"), "--models"]
    (tmp_path / "b").mkdir()
    assert main([*argv, str(path), str(shutil.copy(path, tmp_path / "b" / "ppo.zip"))]) == 2
    assert main([*argv, str(tmp_path / "ppo_not_an_agent.zip")]) == 2


def test_scenario_vec_env_refuses_bad_actions_at_once_and_delays_past_the_episode():
    from posture_gym.tuning.scenarios import Scenario, ScenarioSet

    delayed = ScenarioSet((Scenario(torque_delay=3), Scenario()))
    env = rl.ScenarioVecEnv(delayed, robots_per_scenario=1)
    env.reset()
    for bad, match in (
        (np.zeros((5, 4), np.float32), "shape"),
        (np.full((2, 4), np.nan, np.float32), "NaN"),
        (np.full((2, 4), 2.0, np.float32), "out of range"),
    ):
        with pytest.raises(ValueError, match=match):
            env.step(bad)
    with pytest.raises(ValueError, match="a torque delay of at least the episode"):
        rl.ScenarioVecEnv(ScenarioSet((Scenario(torque_delay=500),)), robots_per_scenario=1)
