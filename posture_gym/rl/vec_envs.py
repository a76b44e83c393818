"""The native vector envs behind stable-baselines3's ``VecEnv`` interface.

:class:`NativeVecEnv` wraps :class:`~posture_gym.envs.vector_env.FourLinkImpulseVectorEnv` (one
numpy call steps every robot); :class:`ScenarioVecEnv` spreads robots over a scenario
set's robots and pushes, with its sensor noise and torque delays.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from posture_gym._checks import integer
from posture_gym.envs.vector_env import MAX_ENVS, FourLinkImpulseVectorEnv
from posture_gym.model import FourLinkModel, PlanarChain
from posture_gym.tuning.scenarios import ScenarioSet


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
        """Set an attribute of the native vector env: one object for all its robots, so
        ``indices`` must name every robot (or be None)."""
        if sorted(set(self._get_indices(indices))) != list(range(self.num_envs)):
            raise ValueError(
                f"{attr_name!r} belongs to the native vector env, shared by all {self.num_envs} robots: "
                "set it for all of them (indices=None)"
            )
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise NotImplementedError("the native vector env has no per-robot sub-envs")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class ScenarioVecEnv(VecEnv):
    """Robots spread evenly over the scenarios of a :class:`~posture_gym.tuning.scenarios.ScenarioSet`,
    behind SB3's ``VecEnv`` interface: a training env for robust agents.

    Each scenario's ``robots_per_scenario`` robots are one :class:`NativeVecEnv` with the
    scenario's robot (masses, lengths, push point) and push. A scenario's sensor noise is
    added to the observations the agent sees (fresh Gaussian noise every step, from the
    env's seeded generator; falls are judged on the true state) and its torque delay of
    ``k`` steps holds each robot's actions in a queue, empty (zero torque) at the start of
    every episode. ``push_mode``: the robots' push reading (see ``FourLinkImpulse-v0``).
    """

    def __init__(
        self,
        scenarios: ScenarioSet,
        robots_per_scenario: int,
        model: PlanarChain | None = None,
        push_mode: str = "unactuated",
    ) -> None:
        nominal = FourLinkModel() if model is None else model
        self.scenarios = ScenarioSet.parse(scenarios)
        m = integer("robots_per_scenario", robots_per_scenario, minimum=1)
        if m * len(self.scenarios) > MAX_ENVS:
            raise ValueError(
                f"{m} robots on each of {len(self.scenarios)} scenarios is more than {MAX_ENVS:,} robots"
            )
        self.parts = [
            NativeVecEnv(
                FourLinkImpulseVectorEnv(
                    num_envs=m,
                    model=s.robot(nominal),
                    push=s.push,
                    autoreset_mode="same_step",
                    push_mode=push_mode,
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
        """Set an attribute of the scenarios' vector envs holding the robots ``indices``; each
        is shared by its scenario's robots, so ``indices`` must cover whole scenarios."""
        chosen = set(self._get_indices(indices))
        parts = sorted({i // self._m for i in chosen})
        split = [p for p in parts if not set(range(p * self._m, (p + 1) * self._m)) <= chosen]
        if split:
            raise ValueError(
                f"{attr_name!r} belongs to a scenario's vector env, shared by its {self._m} robots: "
                f"indices cover only part of scenario {split[0]} (robots {split[0] * self._m}-"
                f"{(split[0] + 1) * self._m - 1})"
            )
        for p in parts:
            setattr(self.parts[p].venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise NotImplementedError("the native vector envs have no per-robot sub-envs")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))
