"""Reinforcement-learning baselines with stable-baselines3 (the ``rl`` extra).

Agents train on ``FourLinkImpulse-v0`` with randomised pushes (:data:`TRAINING_PUSH`:
10-30 N at the shoulder for 0.2-0.6 s, drawn per episode with the env's seeded
``np_random``), on the native vector env wrapped as an SB3 ``VecEnv`` (one numpy call
steps every robot), and are then scored like the ILQR controllers with
:func:`posture_gym.tuning.scoring.score`.

:func:`learn_to` trains to a total number of steps, hands the agent to a ``save`` hook
at whole rollouts (periodically, and on Ctrl-C or SIGTERM) and continues a loaded agent
(:func:`resume_agent`) where it stopped; :func:`posture_gym.experiments.train_agent`
(``posture-gym train-rl``) writes those checkpoints and resumes from them.

Needs ``pip install torch==2.13.0`` then ``pip install "posture-gym[rl]"``.
"""

from __future__ import annotations

import csv
import json
import signal
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvWrapper

from posture_gym._checks import integer
from posture_gym._signals import TermAsInterrupt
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

SaveHook = Callable[[BaseAlgorithm, int], None]
"""``save(agent, episodes)``: called with the agent at a whole rollout and the number of
episodes the training env's monitor had logged by then."""


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by Ctrl-C (SIGINT) or SIGTERM, after the ``save`` hook (if any) kept
    the agent at ``steps``, its last whole rollout."""

    def __init__(self, steps: int, signum: int) -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name} at {steps} steps")
        self.steps = steps
        self.signum = signum
        self.checkpoint: Path | None = None  # where the save hook kept the agent, if it says


def training_robots(n_envs: int, scenarios: ScenarioSet | str | None = None) -> int:
    """How many robots a training env of ``n_envs`` has: ``n_envs``, or with ``scenarios``
    the whole number per scenario that gives at least ``n_envs``."""
    if scenarios is None:
        return n_envs
    per_scenario = len(ScenarioSet.parse(scenarios))
    return -(-n_envs // per_scenario) * per_scenario


def make_training_env(
    n_envs: int,
    seed: int,
    monitor_file: Path | None = None,
    push: PushSpec | dict[str, Any] | None = None,
    scenarios: ScenarioSet | str | None = None,
    append: bool = False,
    push_mode: str = "unactuated",
) -> VecMonitor:
    """The training env as an SB3 VecEnv with episode logging: the native vector env with
    randomised pushes (:data:`TRAINING_PUSH`, or ``push``), or with ``scenarios`` a
    :class:`ScenarioVecEnv` of at least ``n_envs`` robots spread evenly over the set.

    With ``append``, the episodes are added to an existing ``monitor_file`` (a resumed
    run), its time column continuing from its last row; otherwise the file is started afresh.
    ``push_mode``: the envs' push reading (``"actuated"``: the agent acts during the push).
    """
    if scenarios is not None:
        scenario_set = ScenarioSet.parse(scenarios)
        env: VecEnv = ScenarioVecEnv(scenario_set, -(-n_envs // len(scenario_set)), push_mode=push_mode)
    else:
        venv = FourLinkImpulseVectorEnv(
            num_envs=n_envs, push=push or TRAINING_PUSH, autoreset_mode="same_step", push_mode=push_mode
        )
        env = NativeVecEnv(venv)
    env.seed(seed)
    monitor = VecMonitor(env)  # SB3's VecMonitor always truncates its file: the writer is ours
    if monitor_file is not None:
        append = append and Path(monitor_file).is_file()
        if append:
            monitor.t_start -= _last_time(Path(monitor_file))
        monitor.results_writer = ResultsWriter(
            str(monitor_file),
            header={"t_start": monitor.t_start, "env_id": "None"},
            override_existing=not append,
        )
    return monitor


def _last_time(monitor_file: Path) -> float:
    """The time column (s since the start) of a monitor file's last episode, 0 if none."""
    with open(monitor_file, encoding="utf-8") as f:
        rows = f.read().splitlines()[2:]
    try:
        return float(rows[-1].split(",")[2]) if rows else 0.0
    except (IndexError, ValueError):
        return 0.0


def ppo_rollout(steps: int, robots: int) -> int:
    """PPO's rollout on each robot for a budget of ``steps``: its default, or for a small
    budget one rollout rounded up (3000 steps on 16 robots: 188 each, not two of 94), at
    least 8 steps."""
    return max(8, min(ALGORITHMS["ppo"][1]["n_steps"], -(-steps // robots)))


def planned_steps(algo: str, steps: int, robots: int) -> int:
    """The environment steps a training of ``steps`` on ``robots`` robots runs: SB3 runs
    whole updates (PPO's rollouts of :func:`ppo_rollout` on every robot, SAC's one step of
    every robot), so a budget is rounded up to a multiple of one."""
    update = ppo_rollout(steps, robots) * robots if algo == "ppo" else robots
    return -(-steps // update) * update


def new_agent(algo: str, steps: int, env: VecEnv, seed: int = 0) -> BaseAlgorithm:
    """A fresh ``algo`` agent ("ppo" or "sac") on ``env`` with posture-gym's settings, its
    rollouts and warm-up cut down to fit a budget of ``steps`` environment steps."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown RL algorithm {algo!r}; choose from {sorted(ALGORITHMS)}")
    cls, kwargs, _ = ALGORITHMS[algo]
    if algo == "ppo":
        kwargs = {**kwargs, "n_steps": ppo_rollout(steps, env.num_envs)}
        rollout = kwargs["n_steps"] * env.num_envs
        batch = min(kwargs["batch_size"], rollout)
        while rollout % batch:  # SB3 warns of a truncated last mini-batch
            batch -= 1
        kwargs["batch_size"] = batch
    else:
        kwargs = {**kwargs, "learning_starts": min(kwargs["learning_starts"], steps // 2)}
    return cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)


def resume_agent(path: Path, env: VecEnv, seed: int = 0, replay_buffer: Path | None = None) -> BaseAlgorithm:
    """The agent saved at ``path`` (a checkpoint) on ``env``, with SAC's ``replay_buffer``,
    ready for :func:`learn_to`; its random generators are seeded with ``seed`` plus the
    steps already done, so the continuation is seeded too. A file that does not load is a
    ``ValueError`` naming it."""
    path = Path(path)
    cls = ALGORITHMS[algorithm_of(path)][0]
    try:
        model = cls.load(path, env=env, device="cpu")
        if replay_buffer is not None:
            model.load_replay_buffer(replay_buffer)  # type: ignore[attr-defined]
    except Exception as exc:
        raise ValueError(f"{path} does not resume ({_reason(exc)}); --force starts afresh") from None
    model.set_random_seed((seed + model.num_timesteps) % 2**32)
    return model


def steps_per_update(model: BaseAlgorithm) -> int:
    """The environment steps SB3 runs at a time: PPO's whole rollouts (``n_steps`` on each
    robot), SAC's one step of every robot; a budget is rounded up to a multiple of it."""
    if isinstance(model, PPO):
        return int(model.n_steps * model.n_envs)
    return int(model.n_envs)


class _Checkpoints(BaseCallback):
    """Calls ``save`` at the start of a rollout (the agent has learnt from every step it
    counts) once ``every`` steps or ``seconds`` have passed since the last save; remembers
    that point so an interrupted agent can be put back to it."""

    def __init__(self, save: SaveHook, every: int | None, seconds: float | None) -> None:
        super().__init__()
        self.save, self.every, self.seconds = save, every, seconds
        self.boundary: tuple[int, int] | None = None  # (steps, episodes) at the last whole rollout
        self.collecting = False
        self.saved_steps, self.saved_time = 0, time.monotonic()

    def _episodes(self) -> int:
        env = self.model.get_env()
        while not isinstance(env, VecMonitor) and isinstance(env, VecEnvWrapper):
            env = env.venv
        return env.episode_count if isinstance(env, VecMonitor) else 0

    def _on_training_start(self) -> None:
        self.saved_steps, self.saved_time = self.model.num_timesteps, time.monotonic()
        self.boundary = (self.model.num_timesteps, self._episodes())

    def _on_rollout_start(self) -> None:
        self.boundary = (self.model.num_timesteps, self._episodes())
        self.collecting = True
        due_steps = self.every is not None and self.model.num_timesteps - self.saved_steps >= self.every
        due_time = self.seconds is not None and time.monotonic() - self.saved_time >= self.seconds
        if due_steps or due_time:
            self.save(self.model, self.boundary[1])
            self.saved_steps, self.saved_time = self.model.num_timesteps, time.monotonic()

    def _on_rollout_end(self) -> None:
        self.collecting = False

    def _on_step(self) -> bool:
        return True

    def rollback(self) -> int:
        """Put an interrupted agent back to its last whole rollout (a partly collected one is
        lost anyway); the episodes logged by then."""
        if self.boundary is None:
            return 0
        if self.collecting:
            self.model.num_timesteps = self.boundary[0]
            return self.boundary[1]
        return self._episodes()  # interrupted while learning from a whole rollout: it counts


def learn_to(
    model: BaseAlgorithm,
    steps: int,
    save: SaveHook | None = None,
    every: int | None = None,
    seconds: float | None = None,
    callback: BaseCallback | None = None,
) -> BaseAlgorithm:
    """Train ``model`` until it has run ``steps`` environment steps in all (a resumed agent
    runs the rest; SB3 rounds up to :func:`steps_per_update`).

    Args:
        model: a fresh (:func:`new_agent`) or resumed (:func:`resume_agent`) agent.
        steps: the total budget of environment steps.
        save: called with the agent at whole rollouts, every ``every`` steps or ``seconds``
            seconds (whichever comes first), and on Ctrl-C or SIGTERM.
        every, seconds: the checkpoint period; neither means only on an interrupt.
        callback: further SB3 callbacks (a progress bar, a test's interruption).

    Raises:
        TrainingInterrupted: on Ctrl-C or SIGTERM, after ``save`` kept the agent.
    """
    steps = integer("steps", steps, minimum=1)
    if model.num_timesteps >= steps:
        return model
    checkpoints = None if save is None else _Checkpoints(save, every, seconds)
    callbacks = CallbackList([c for c in (checkpoints, callback) if c is not None])
    with TermAsInterrupt() as term:
        try:
            model.learn(
                total_timesteps=steps - model.num_timesteps, callback=callbacks, reset_num_timesteps=False
            )
        except KeyboardInterrupt:
            term.restore()  # a second SIGTERM while saving ends the process: the writes are atomic
            if checkpoints is not None and save is not None:
                save(model, checkpoints.rollback())
            raise TrainingInterrupted(model.num_timesteps, term.signum) from None
    return model


def train(
    algo: str,
    steps: int,
    out: Path,
    seed: int = 0,
    n_envs: int | None = None,
    scenarios: ScenarioSet | str | None = None,
    callback: BaseCallback | None = None,
    push_mode: str = "unactuated",
) -> Path:
    """Train ``algo`` ("ppo" or "sac") for ``steps`` env steps; save ``out/<algo>.zip``.

    The training env is the native vector env with randomised pushes, or with
    ``scenarios`` (a set or its name) a :class:`ScenarioVecEnv`. The learning curve
    (episode returns against steps) is logged to ``out/<algo>.monitor.csv``. This
    overwrites an earlier agent and keeps no checkpoints: ``posture-gym train-rl``
    (:func:`posture_gym.experiments.train_agent`) refuses to overwrite, checkpoints and resumes.
    ``push_mode``: the push reading trained in (see ``FourLinkImpulse-v0``).
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown RL algorithm {algo!r}; choose from {sorted(ALGORITHMS)}")
    integer("steps", steps, minimum=1)
    n_envs = integer("n_envs", ALGORITHMS[algo][2] if n_envs is None else n_envs, minimum=1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    monitor = out / f"{algo}.monitor.csv"
    env = make_training_env(n_envs, seed, monitor, scenarios=scenarios, push_mode=push_mode)
    try:
        model = learn_to(new_agent(algo, steps, env, seed), steps, callback=callback)
        path = out / f"{algo}.zip"
        model.save(path)
    finally:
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
    raise ValueError(f"{path} holds a policy of {module}; posture-gym loads PPO and SAC agents")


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
    like ``FourLinkImpulse-v0`` on ``model`` (a Box of ``2n`` observations, ``n`` torques as
    fractions of the limits in [-1, 1])."""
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
    low, high = agent.action_space.low, agent.action_space.high
    if not (np.allclose(low, env.action_space.low) and np.allclose(high, env.action_space.high)):
        raise ValueError(
            f"{path} acts in [{low.min():g}, {high.max():g}]; the env's actions are fractions of the "
            f"torque limits in [{env.action_space.low.min():g}, {env.action_space.high.max():g}] "
            "(an agent trained with normalize_actions=False?)"
        )


def learning_curve(monitor_file: Path) -> tuple[np.ndarray, np.ndarray]:
    """(cumulative env steps, episode return) from a VecMonitor CSV."""
    steps, returns = [], []
    with open(monitor_file, encoding="utf-8") as f:
        next(f)  # the JSON header line
        for row in csv.DictReader(f):
            steps.append(float(row["l"]))
            returns.append(float(row["r"]))
    return np.cumsum(steps), np.array(returns)
