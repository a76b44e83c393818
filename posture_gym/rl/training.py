"""Reinforcement-learning baselines with stable-baselines3 (the ``rl`` extra).

Agents train on ``FourLinkImpulse-v0`` with randomised pushes (:data:`TRAINING_PUSH`:
10-30 N at the shoulder for 0.2-0.6 s, drawn per episode with the env's seeded
``np_random``), on the native vector env wrapped as an SB3 ``VecEnv`` (one numpy call
steps every robot), and are then scored like the ILQR controllers with
:func:`posture_gym.tuning.scoring.score`.

Needs ``pip install torch==2.13.0`` then ``pip install "posture-gym[rl]"``.
"""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from posture_gym._checks import integer
from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.envs.vector_env import FourLinkImpulseVectorEnv
from posture_gym.model import PlanarChain
from posture_gym.push import PushSpec
from posture_gym.rl.vec_envs import NativeVecEnv, ScenarioVecEnv
from posture_gym.tuning.scenarios import ScenarioSet

TRAINING_PUSH = PushSpec.force((10.0, 30.0), (0.2, 0.6))
"""The randomised pushes of training: magnitude and duration drawn per episode."""

ALGORITHMS: dict[str, tuple[type[BaseAlgorithm], dict[str, Any], int]] = {
    # class, keyword arguments, parallel envs
    "ppo": (PPO, {"n_steps": 256, "batch_size": 512, "n_epochs": 5, "gae_lambda": 0.95, "gamma": 0.99}, 16),
    # 16 robots, 2 gradient steps per vector step (one per 8 transitions: SAC's cost is its
    # gradient steps, so more robots buy more experience per second), a lower initial
    # entropy coefficient (0.1: with rewards of at most 1 per step, SB3's default 1.0 makes
    # the first 100k steps pure exploration) and SB3's defaults otherwise
    "sac": (
        SAC,
        {
            "learning_starts": 10_000,
            "batch_size": 256,
            "buffer_size": 300_000,
            "gamma": 0.99,
            "train_freq": 1,
            "gradient_steps": 2,
            "ent_coef": "auto_0.1",
            "policy_kwargs": {"net_arch": [256, 256]},
        },
        16,
    ),
}


def make_training_env(
    n_envs: int,
    seed: int,
    monitor_file: Path | None = None,
    push: PushSpec | dict[str, Any] | None = None,
    scenarios: ScenarioSet | str | None = None,
) -> VecMonitor:
    """The training env as an SB3 VecEnv with episode logging: the native vector env with
    randomised pushes (:data:`TRAINING_PUSH`, or ``push``), or with ``scenarios`` a
    :class:`ScenarioVecEnv` of at least ``n_envs`` robots spread evenly over the set."""
    if scenarios is not None:
        scenario_set = ScenarioSet.parse(scenarios)
        env: VecEnv = ScenarioVecEnv(scenario_set, -(-n_envs // len(scenario_set)))
    else:
        venv = FourLinkImpulseVectorEnv(
            num_envs=n_envs, push=push or TRAINING_PUSH, autoreset_mode="same_step"
        )
        env = NativeVecEnv(venv)
    env.seed(seed)
    return VecMonitor(env, filename=None if monitor_file is None else str(monitor_file))


def train(
    algo: str,
    steps: int,
    out: Path,
    seed: int = 0,
    n_envs: int | None = None,
    scenarios: ScenarioSet | str | None = None,
) -> Path:
    """Train ``algo`` ("ppo" or "sac") for ``steps`` env steps; save ``out/<algo>.zip``.

    The training env is the native vector env with randomised pushes, or with
    ``scenarios`` (a set or its name) a :class:`ScenarioVecEnv`. The learning curve
    (episode returns against steps) is logged to ``out/<algo>.monitor.csv``.
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown RL algorithm {algo!r}; choose from {sorted(ALGORITHMS)}")
    integer("steps", steps, minimum=1)
    cls, kwargs, default_envs = ALGORITHMS[algo]
    n_envs = integer("n_envs", default_envs if n_envs is None else n_envs, minimum=1)
    env = make_training_env(n_envs, seed, out / f"{algo}.monitor.csv", scenarios=scenarios)
    if algo == "ppo":
        kwargs = {**kwargs, "n_steps": max(8, min(kwargs["n_steps"], steps // env.num_envs))}
        rollout = kwargs["n_steps"] * env.num_envs
        batch = min(kwargs["batch_size"], rollout)
        while rollout % batch:  # SB3 warns of a truncated last mini-batch
            batch -= 1
        kwargs["batch_size"] = batch
    else:
        kwargs = {**kwargs, "learning_starts": min(kwargs["learning_starts"], steps // 2)}
    model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    model.learn(total_timesteps=steps)
    path = out / f"{algo}.zip"
    model.save(path)
    env.close()
    return path


def algorithm_of(path: Path) -> str:
    """ "ppo" or "sac": read from the saved agent's own record (its policy class, and for the
    actor-critic policy PPO shares with A2C, PPO's own settings), not its file name; anything
    else, or a file that is not an SB3 save, is a ``ValueError``."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = data["policy_class"]["__module__"]
    except (zipfile.BadZipFile, KeyError, TypeError, ValueError, OSError) as exc:
        raise ValueError(f"{path} is not an agent saved by stable-baselines3 ({exc})") from None
    if module.startswith("stable_baselines3.sac"):
        return "sac"
    if module == "stable_baselines3.common.policies":  # the actor-critic policy of PPO and A2C
        if "clip_range" in data and "n_epochs" in data:
            return "ppo"
        raise ValueError(
            f"{path} holds an actor-critic agent without PPO's clip_range and n_epochs (A2C?); "
            "posture-gym loads PPO and SAC agents"
        )
    raise ValueError(f"{path} holds a {module} policy; posture-gym loads PPO and SAC agents")


def _reason(exc: BaseException) -> str:
    """An exception in a few words on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:120]}{'...' if len(text) > 120 else ''}"


def load_agent(path: Path, model: PlanarChain | None = None) -> BaseAlgorithm:
    """Load a saved PPO or SAC agent (the algorithm is read from the file).

    Args:
        path: the agent's ``.zip``.
        model: the robot it will control; with one, an agent for another robot (its
            observation or action shape) is refused (:func:`check_agent`).

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not a loadable PPO or SAC agent (or not one for ``model``),
            naming it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    cls = ALGORITHMS[algorithm_of(path)][0]
    try:
        agent = cls.load(path, device="cpu")
    except Exception as exc:  # a missing member, garbage weights, classes SB3 cannot rebuild
        raise ValueError(f"{path} is not a loadable stable-baselines3 agent ({_reason(exc)})") from None
    if model is not None:
        check_agent(agent, path, model)
    return agent


def check_agent(agent: BaseAlgorithm, path: Path, model: PlanarChain) -> None:
    """A ``ValueError`` naming ``path`` and both shapes unless ``agent`` observes and acts
    like ``FourLinkImpulse-v0`` on ``model`` (a Box of ``2n`` observations, ``n`` torques)."""
    env = FourLinkImpulseEnv(model=model)
    wanted = (env.observation_space.shape, env.action_space.shape)
    have = (agent.observation_space.shape, agent.action_space.shape)
    boxes = isinstance(agent.observation_space, spaces.Box) and isinstance(agent.action_space, spaces.Box)
    if not boxes or have != wanted:
        raise ValueError(
            f"{path} is an agent for observations of shape {have[0]} and actions of shape {have[1]}; "
            f"the run's {model.n}-link robot has observations of shape {wanted[0]} and actions of "
            f"shape {wanted[1]}"
        )


def learning_curve(monitor_file: Path) -> tuple[np.ndarray, np.ndarray]:
    """(cumulative env steps, episode return) from a VecMonitor CSV."""
    steps, returns = [], []
    with open(monitor_file) as f:
        next(f)  # the JSON header line
        for row in csv.DictReader(f):
            steps.append(float(row["l"]))
            returns.append(float(row["r"]))
    return np.cumsum(steps), np.array(returns)
