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
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from posture_gym.model import FourLinkModel, PlanarChain
from posture_gym.scenarios import ScenarioSet
from posture_gym.vector_env import FourLinkImpulseVectorEnv

TRAINING_PUSH: dict[str, tuple[float, float]] = {"force": (10.0, 30.0), "duration": (0.2, 0.6)}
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


class ScenarioVecEnv(VecEnv):
    """Robots spread evenly over the scenarios of a :class:`~posture_gym.scenarios.ScenarioSet`,
    behind SB3's ``VecEnv`` interface: a training env for robust agents.

    Each scenario's ``robots_per_scenario`` robots are one :class:`NativeVecEnv` with the
    scenario's robot (masses, lengths, push point) and push. A scenario's sensor noise is
    added to the observations the agent sees (fresh Gaussian noise every step, from the
    env's seeded generator; falls are judged on the true state) and its torque delay of
    ``k`` steps holds each robot's actions in a queue, empty (zero torque) at the start of
    every episode.
    """

    def __init__(
        self, scenarios: ScenarioSet, robots_per_scenario: int, model: PlanarChain | None = None
    ) -> None:
        nominal = FourLinkModel() if model is None else model
        self.scenarios = ScenarioSet.parse(scenarios)
        m = int(robots_per_scenario)
        if m < 1:
            raise ValueError(f"robots_per_scenario must be >= 1, got {robots_per_scenario!r}")
        self.parts = [
            NativeVecEnv(
                FourLinkImpulseVectorEnv(
                    num_envs=m, model=s.robot(nominal), push=s.push, autoreset_mode="same_step"
                )
            )
            for s in self.scenarios.scenarios
        ]
        self.scenarios.check_delays(self.parts[0].venv.max_episode_steps, "episode")
        n = nominal.n
        self._noise = [
            np.repeat(np.broadcast_to(np.asarray(s.sensor_noise, float), (2,)), n)
            for s in self.scenarios.scenarios
        ]
        self._queues = [np.zeros((s.torque_delay, m, n), dtype=np.float32) for s in self.scenarios.scenarios]
        self._m = m
        self._rng = np.random.default_rng(0)
        first = self.parts[0]
        super().__init__(m * len(self.parts), first.observation_space, first.action_space)
        self._actions: np.ndarray | None = None

    def _noisy(self, j: int, obs: np.ndarray) -> np.ndarray:
        """What robot group ``j`` measures: ``obs`` plus its noise, inside the observation box."""
        std = self._noise[j]
        if not np.any(std > 0):
            return obs
        space = self.observation_space
        return np.clip(obs + self._rng.normal(size=obs.shape) * std, space.low, space.high)

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        self._rng = np.random.default_rng(seed)
        obs = []
        for j, part in enumerate(self.parts):
            if seed is not None:
                part.seed(seed + j)
            self._queues[j][:] = 0.0
            obs.append(self._noisy(j, part.reset()))
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self.parts[0].venv.task.torques(actions, self.num_envs)  # shape, NaN and range, before any queue
        self._actions = np.asarray(actions, dtype=np.float32)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        m = self._m
        obs, rewards, dones, infos = [], [], [], []
        for j, part in enumerate(self.parts):
            act = self._actions[j * m : (j + 1) * m]
            queue = self._queues[j]
            if len(queue):  # the oldest queued actions act now; this step's join the queue
                applied = queue[0].copy()
                queue[:-1] = queue[1:].copy()
                queue[-1] = act
                act = applied
            o, r, done, info = part.step(act)
            if len(queue):
                queue[:, done] = 0.0
            for i in np.flatnonzero(done):
                info[i]["terminal_observation"] = self._noisy(j, info[i]["terminal_observation"])
            obs.append(self._noisy(j, o))
            rewards.append(r)
            dones.append(done)
            infos += info
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), infos

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.parts[i // self._m].venv, attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for part in self.parts:
            setattr(part.venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise NotImplementedError("the native vector envs have no per-robot sub-envs")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


def make_training_env(
    n_envs: int,
    seed: int,
    monitor_file: Path | None = None,
    push: dict[str, Any] | None = None,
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
    if isinstance(steps, bool) or not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    cls, kwargs, default_envs = ALGORITHMS[algo]
    n_envs = default_envs if n_envs is None else n_envs
    if isinstance(n_envs, bool) or not (isinstance(n_envs, (int, np.integer)) and n_envs >= 1):
        raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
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
    """ "ppo" or "sac": read from the saved agent's own record (its policy class), not its
    file name; anything else, or a file that is not an SB3 save, is a ``ValueError``."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            module = json.loads(archive.read("data"))["policy_class"]["__module__"]
    except (zipfile.BadZipFile, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path} is not an agent saved by stable-baselines3 ({exc})") from None
    if module.startswith("stable_baselines3.sac"):
        return "sac"
    if module == "stable_baselines3.common.policies":  # the actor-critic policy of PPO
        return "ppo"
    raise ValueError(f"{path.name} holds a {module} policy; posture-gym loads PPO and SAC agents")


def load_agent(path: Path) -> BaseAlgorithm:
    """Load a saved PPO or SAC agent (the algorithm is read from the file)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    cls = ALGORITHMS[algorithm_of(path)][0]
    return cls.load(path, device="cpu")


def learning_curve(monitor_file: Path) -> tuple[np.ndarray, np.ndarray]:
    """(cumulative env steps, episode return) from a VecMonitor CSV."""
    steps, returns = [], []
    with open(monitor_file) as f:
        next(f)  # the JSON header line
        for row in csv.DictReader(f):
            steps.append(float(row["l"]))
            returns.append(float(row["r"]))
    return np.cumsum(steps), np.array(returns)
