"""Reinforcement-learning baselines with stable-baselines3 (the ``rl`` extra).

Agents train on ``FourLinkImpulse-v0`` with randomised pushes (:data:`TRAINING_PUSH`:
10-30 N at the shoulder for 0.2-0.6 s, drawn per episode with the env's seeded
``np_random``), on the native vector env wrapped as an SB3 ``VecEnv`` (one numpy call
steps every robot), and are then scored like the ILQR controllers with
:func:`posture_gym.scoring.score`.

Needs ``pip install torch==2.13.0`` then ``pip install "posture-gym[rl]"``.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from posture_gym.vector_env import FourLinkImpulseVectorEnv

TRAINING_PUSH: dict[str, tuple[float, float]] = {"force": (10.0, 30.0), "duration": (0.2, 0.6)}
"""The randomised pushes of training: magnitude and duration drawn per episode."""

ALGORITHMS: dict[str, tuple[type[BaseAlgorithm], dict[str, Any], int]] = {
    # class, keyword arguments, parallel envs
    "ppo": (PPO, {"n_steps": 256, "batch_size": 512, "n_epochs": 5, "gae_lambda": 0.95, "gamma": 0.99}, 16),
    "sac": (SAC, {"learning_starts": 1000, "batch_size": 256, "gamma": 0.99}, 1),
}


class NativeVecEnv(VecEnv):
    """:class:`FourLinkImpulseVectorEnv` behind SB3's ``VecEnv`` interface.

    The native env runs in ``same_step`` autoreset, so a finished episode restarts in
    the step that ended it and its last observation goes into
    ``infos[i]["terminal_observation"]``, with ``"TimeLimit.truncated"`` for time-outs.
    """

    def __init__(self, venv: FourLinkImpulseVectorEnv) -> None:
        if venv.metadata["autoreset_mode"].value != "SameStep":
            raise ValueError("NativeVecEnv needs the vector env in autoreset_mode='same_step'")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": bool(t and not d)} for t, d in zip(truncated, terminated, strict=True)
        ]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise NotImplementedError("the native vector env has no per-robot sub-envs")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


def make_training_env(
    n_envs: int, seed: int, monitor_file: Path | None = None, push: dict[str, Any] | None = None
) -> VecMonitor:
    """The native vector env with randomised pushes, as an SB3 VecEnv with episode logging."""
    venv = FourLinkImpulseVectorEnv(num_envs=n_envs, push=push or TRAINING_PUSH, autoreset_mode="same_step")
    env = NativeVecEnv(venv)
    env.seed(seed)
    return VecMonitor(env, filename=None if monitor_file is None else str(monitor_file))


def train(algo: str, steps: int, out: Path, seed: int = 0, n_envs: int | None = None) -> Path:
    """Train ``algo`` ("ppo" or "sac") for ``steps`` env steps; save ``out/<algo>.zip``.

    The learning curve (episode returns against steps) is logged to
    ``out/<algo>.monitor.csv``.
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown RL algorithm {algo!r}; choose from {sorted(ALGORITHMS)}")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    cls, kwargs, default_envs = ALGORITHMS[algo]
    env = make_training_env(n_envs or default_envs, seed, out / f"{algo}.monitor.csv")
    if algo == "ppo":
        kwargs = {**kwargs, "n_steps": max(8, min(kwargs["n_steps"], steps // env.num_envs))}
        kwargs["batch_size"] = min(kwargs["batch_size"], kwargs["n_steps"] * env.num_envs)
    model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    model.learn(total_timesteps=steps)
    path = out / f"{algo}.zip"
    model.save(path)
    env.close()
    return path


def load_agent(path: Path) -> BaseAlgorithm:
    """Load a saved agent; the algorithm is read from the file name (``ppo*.zip``, ``sac*.zip``)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    name = path.stem.lower()
    for algo, (cls, _, _) in ALGORITHMS.items():
        if name.startswith(algo):
            return cls.load(path, device="cpu")
    raise ValueError(f"cannot tell the algorithm of {path.name}: name it ppo*.zip or sac*.zip")


def learning_curve(monitor_file: Path) -> tuple[np.ndarray, np.ndarray]:
    """(cumulative env steps, episode return) from a VecMonitor CSV."""
    steps, returns = [], []
    with open(monitor_file) as f:
        next(f)  # the JSON header line
        for row in csv.DictReader(f):
            steps.append(float(row["l"]))
            returns.append(float(row["r"]))
    return np.cumsum(steps), np.array(returns)
