"""The SB3 VecEnv faces of the native vector envs honour ``indices``."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from posture_gym.envs.vector_env import FourLinkImpulseVectorEnv
from posture_gym.rl.vec_envs import NativeVecEnv, ScenarioVecEnv
from posture_gym.tuning.scenarios import ScenarioSet


def test_scenario_vec_env_sets_attributes_only_for_the_scenarios_named():
    scenarios = ScenarioSet.parse("held-out")
    env = ScenarioVecEnv(scenarios, 2)  # 2 robots per scenario
    env.set_attr("marker", "b", indices=[2, 3])  # scenario 1, whole
    assert env.get_attr("marker", indices=[2, 3]) == ["b", "b"]
    assert not hasattr(env.parts[0].venv, "marker") and not hasattr(env.parts[2].venv, "marker")
    with pytest.raises(ValueError, match="indices cover only part of scenario 2 \\(robots 4-5\\)"):
        env.set_attr("marker", "c", indices=[4])
    env.set_attr("marker", "d")
    assert set(env.get_attr("marker")) == {"d"} and len(env.get_attr("marker")) == env.num_envs


def test_native_vec_env_refuses_to_set_an_attribute_for_some_robots_only():
    env = NativeVecEnv(FourLinkImpulseVectorEnv(num_envs=4, autoreset_mode="same_step"))
    with pytest.raises(ValueError, match="shared by all 4 robots"):
        env.set_attr("marker", 1, indices=[0])
    env.set_attr("marker", 2, indices=[0, 1, 2, 3])
    assert env.get_attr("marker", indices=[1]) == [2]


def test_a_robot_count_past_memory_or_not_whole_is_refused_by_name():
    for robots, message in (
        (2.5, "an integer >= 1, got 2.5"),
        ("a", "an integer >= 1, got 'a'"),
        (10**9, "more than 1,048,576"),
    ):
        with pytest.raises(ValueError, match=message):
            ScenarioVecEnv("robust", robots)
    with pytest.raises(ValueError, match="num_envs must be an integer"):
        FourLinkImpulseVectorEnv(num_envs=10**9)
