"""``--models`` agents are read from their files and checked against the run's robot:
A2C is not PPO, a broken save is one line naming it, and an agent for another robot (or
another env) is refused naming the file and both shapes."""

import json
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import A2C, PPO

from posture_gym import rl
from posture_gym.cli import main
from posture_gym.model import FourLinkModel, PlanarChain

RUN = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "run.json"
FIVE_LINKS = PlanarChain(
    masses=(17.5, 17.5, 13.0, 13.0, 8.75),
    lengths=(0.5, 0.5, 0.5, 0.5, 1.0),
    upright_q=(1.5708, 0, 0, 0, 3.1416),
    push_link=3,
)


@pytest.fixture(scope="module")
def agents(tmp_path_factory):
    """Untrained agents saved as SB3 saves them: PPO on the paper's robot, A2C, PPO on
    Pendulum and on a five-link robot, a save with only its ``data`` and one with garbage
    weights."""
    folder = tmp_path_factory.mktemp("agents")
    paths = {}
    four = gym.make("FourLinkImpulse-v0")
    PPO("MlpPolicy", four, n_steps=64, batch_size=64, seed=0, device="cpu").save(folder / "ppo.zip")
    A2C("MlpPolicy", four, seed=0, device="cpu").save(folder / "a2c.zip")
    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=64, seed=0, device="cpu").save(
        folder / "pendulum.zip"
    )
    five = gym.make("FourLinkImpulse-v0", model=FIVE_LINKS)
    PPO("MlpPolicy", five, n_steps=64, batch_size=64, seed=0, device="cpu").save(folder / "five.zip")
    with zipfile.ZipFile(folder / "ppo.zip") as z:
        members = {name: z.read(name) for name in z.namelist()}
    with zipfile.ZipFile(folder / "data_only.zip", "w") as z:
        z.writestr("data", members["data"])
    with zipfile.ZipFile(folder / "garbage.zip", "w") as z:
        for name, payload in members.items():
            z.writestr(name, b"not a torch file" if name == "policy.pth" else payload)
    for name in ("ppo", "a2c", "pendulum", "five", "data_only", "garbage"):
        paths[name] = folder / f"{name}.zip"
    return paths


def test_a2c_is_told_apart_from_ppo_by_its_saved_settings(agents):
    assert rl.algorithm_of(agents["ppo"]) == "ppo"
    data = json.loads(zipfile.ZipFile(agents["a2c"]).read("data"))
    assert data["policy_class"]["__module__"] == "stable_baselines3.common.policies"  # as PPO's
    with pytest.raises(ValueError, match="A2C") as refused:
        rl.load_agent(agents["a2c"])
    assert str(agents["a2c"]) in str(refused.value) and "\n" not in str(refused.value)


@pytest.mark.parametrize("name", ["data_only", "garbage"])
def test_a_broken_save_is_one_line_naming_the_file(agents, name):
    with pytest.raises(ValueError, match="not a loadable stable-baselines3 agent") as refused:
        rl.load_agent(agents[name])
    message = str(refused.value)
    assert str(agents[name]) in message and "\n" not in message and len(message) < 400


@pytest.mark.parametrize(("name", "shapes"), [("pendulum", ("(3,)", "(1,)")), ("five", ("(10,)", "(5,)"))])
def test_an_agent_for_another_robot_is_refused_naming_the_file_and_both_shapes(agents, name, shapes):
    with pytest.raises(ValueError) as refused:
        rl.load_agent(agents[name], FourLinkModel())
    message = str(refused.value)
    assert str(agents[name]) in message
    assert f"observations of shape {shapes[0]} and actions of shape {shapes[1]}" in message
    assert "4-link robot has observations of shape (8,) and actions of shape (4,)" in message
    assert rl.load_agent(agents["five"], FIVE_LINKS).observation_space.shape == (10,)  # its own robot
    assert rl.load_agent(agents["ppo"], FourLinkModel()).action_space.shape == (4,)


@pytest.mark.parametrize("name", ["a2c", "data_only", "garbage", "pendulum", "five"])
def test_robustness_refuses_the_agent_in_one_line_naming_it(agents, name, tmp_path, capsys):
    argv = ["robustness", str(RUN), "--out", str(tmp_path / "r"), "--models", str(agents["ppo"])]
    assert main([*argv, str(shutil.copy(agents[name], tmp_path / f"{name}_x.zip"))]) == 2
    err = capsys.readouterr().err
    assert err.startswith("posture-gym robustness: error: ") and err.count("\n") == 1
    assert f"{name}_x.zip" in err and "Traceback" not in err
    assert not (tmp_path / "r" / "robustness.md").exists()


@pytest.mark.parametrize("name", ["data_only", "five"])
def test_compare_controllers_refuses_the_agent_in_one_line_naming_it(agents, name, tmp_path, capsys):
    argv = ["compare-controllers", "--ilqr-run", str(RUN), "--out", str(tmp_path / "c"), "--models"]
    assert main([*argv, str(agents[name])]) == 2
    err = capsys.readouterr().err
    assert err.startswith("posture-gym compare-controllers: error: ") and err.count("\n") == 1
    assert str(agents[name]) in err


def test_an_agent_acting_in_newton_metres_is_refused(tmp_path):
    from posture_gym.model import FourLinkModel
    from posture_gym.rl.training import check_agent

    unnormalised = gym.make("FourLinkImpulse-v0", normalize_actions=False)
    path = tmp_path / "unnorm.zip"
    PPO("MlpPolicy", unnormalised, n_steps=64, batch_size=64, seed=0, device="cpu").save(path)
    agent = PPO.load(path, device="cpu")
    with pytest.raises(
        ValueError, match=r"unnorm.zip acts in \[-500, 500\]; the env's actions are fractions"
    ):
        check_agent(agent, path, FourLinkModel())


def test_two_agents_of_one_name_are_refused_naming_both_files(agents, tmp_path):
    from posture_gym.experiments.controller_comparison import load_agents

    other = tmp_path / "elsewhere" / "ppo.zip"
    other.parent.mkdir()
    shutil.copy(agents["ppo"], other)
    with pytest.raises(ValueError) as info:
        load_agents([agents["ppo"], other])
    assert str(info.value).startswith(f"two agents named PPO ({agents['ppo']} and {other})")
