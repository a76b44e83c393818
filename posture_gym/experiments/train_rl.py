"""Training a stable-baselines3 agent and drawing its learning curve (``posture-gym train-rl``).

``ppo`` or ``sac`` trains on ``FourLinkImpulse-v0`` with randomised pushes (10-30 N for
0.2-0.6 s) on the native vector env, or on a scenario set's robots, pushes, noise and
delays; the agent, its monitor file and its learning curve are written to the output
folder. Needs the ``rl`` extra.

Training keeps checkpoints in the output folder: ``<algo>.checkpoint-<steps>.zip`` (an
agent ``--models`` loads; for SAC with its replay buffer,
``<algo>.checkpoint-<steps>.replay.pkl``), every :data:`CHECKPOINT_EVERY` steps or
:data:`CHECKPOINT_SECONDS` seconds (or every ``checkpoint_every`` steps), at the end, and
on Ctrl-C or SIGTERM. ``<algo>.checkpoint.json`` names the latest and records the
settings it was trained with; it is written last, each file atomically, so a run killed
at any moment leaves a checkpoint that loads. ``resume`` continues the latest checkpoint
to the total ``steps`` (the monitor file continues too), refusing other settings; a fresh
start refuses to overwrite an earlier agent or checkpoint without ``force``.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from posture_gym._checks import choice, flag, integer
from posture_gym._version import __version__
from posture_gym.experiments.checkpoint import refuse_fresh_start, remove
from posture_gym.experiments.figures import check_dpi, new_figure
from posture_gym.experiments.folders import output_dir
from posture_gym.experiments.outputs import atomic_write, save_figure, write_json
from posture_gym.push import check_push_mode
from posture_gym.tuning.scenarios import ScenarioSet

DEFAULT_STEPS = {"ppo": 1_000_000, "sac": 400_000}
"""Environment steps of each agent's training by default (the budgets at which each
matched the other on the held-out pushes; see docs/baselines.md)."""

CHECKPOINT_EVERY = 50_000
"""Environment steps between checkpoints by default (or :data:`CHECKPOINT_SECONDS`, whichever
comes first)."""
CHECKPOINT_SECONDS = 120.0
"""Seconds between checkpoints by default (or :data:`CHECKPOINT_EVERY` steps, whichever comes first)."""

MAX_OVERSHOOT = 100
"""A training refused up front when SB3's whole updates would run this many times the steps
asked (and 100,000 more): ``--n-envs 100000 --steps 64`` would run 800,000 steps."""
MAX_STEPS = 10**10
"""The longest training (ten billion steps, years on this machine)."""

SETTINGS = {
    "algorithm": "--algorithm",
    "seed": "--seed",
    "n_envs": "--n-envs",
    "scenarios": "--scenarios",
    "push_mode": "--push-mode",
}
"""The settings a checkpoint was trained with and a resumed run must repeat, and their flags."""


def rl_module() -> ModuleType:
    """:mod:`posture_gym.rl`, or a ``ValueError`` saying how to install the ``rl`` extra."""
    try:
        from posture_gym import rl  # stable-baselines3 and torch: an optional, heavy import
    except ImportError as exc:
        raise ValueError(
            f"the RL baselines need the rl extra ({exc.name} is missing): "
            "pip install torch==2.13.0 && pip install 'posture-gym[rl]'"
        ) from None
    return rl


@dataclass
class Training:
    """What :func:`train_agent` wrote, and the learning curve's last tenth.

    ``steps`` is what the agent ran in all (``model.num_timesteps``), ``asked`` what was
    asked for: SB3 rounds up to whole updates (``note`` says how), ``robots`` the robots
    trained on and ``resumed_at`` the steps of the checkpoint resumed (0 for a fresh start).
    """

    agent: Path
    monitor: Path
    curve: Path
    steps: int
    episodes: int
    final_return: float
    asked: int = 0
    robots: int = 0
    resumed_at: int = 0
    note: str = ""


def record_path(folder: Path, algorithm: str) -> Path:
    """The training record beside the checkpoints: ``<algo>.checkpoint.json``."""
    return Path(folder) / f"{algorithm}.checkpoint.json"


def earlier_run(folder: Path, algorithm: str) -> list[Path]:
    """What a fresh start would overwrite: the agent, the training record, the checkpoints."""
    folder = Path(folder)
    found = [folder / f"{algorithm}.zip", record_path(folder, algorithm)]
    return found + sorted(folder.glob(f"{algorithm}.checkpoint-*")) if folder.is_dir() else found


def _flag_value(key: str, value: Any) -> str:
    return f"no {SETTINGS[key]}" if value is None else f"{SETTINGS[key]} {value}"


def resumable(folder: Path, algorithm: str, settings: dict[str, Any], steps: int | None) -> dict[str, Any]:
    """The training record of the latest checkpoint in ``folder``, checked against this
    run's ``settings`` and ``steps``; nothing to resume, or a mismatch, is a one-line
    ``ValueError`` naming the file and the setting."""
    path = record_path(folder, algorithm)
    if not path.is_file():
        other = [a for a in DEFAULT_STEPS if a != algorithm and record_path(folder, a).is_file()]
        hint = f" (there is a {other[0]} one: --algorithm {other[0]})" if other else ""
        raise ValueError(f"--resume: nothing to resume, no {path}{hint}; run without --resume")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        if isinstance(record, dict):  # a record from before the switch trained unactuated
            record.setdefault("push_mode", "unactuated")
        missing = [k for k in (*SETTINGS, "steps", "monitor_rows", "replay_buffer") if k not in record]
        if missing:
            raise ValueError(f"no {', '.join(missing)}")
        checkpoint, done = Path(folder) / record["agent"], integer("num_timesteps", record["num_timesteps"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(
            f"--resume: {path} is not a training record ({exc}); --force starts afresh"
        ) from None
    for key, value in settings.items():
        if record[key] != value:
            raise ValueError(
                f"--resume: {checkpoint} was trained with {key} {record[key]!r}, not {value!r}: "
                f"pass {_flag_value(key, record[key])} to resume it, or --force to start afresh"
            )
    if not checkpoint.is_file():
        raise ValueError(f"--resume: {path} names {checkpoint}, which is missing; --force starts afresh")
    if steps is not None and steps < done and steps != record["steps"]:
        raise ValueError(f"--resume: {checkpoint} has run {done} steps already, more than --steps {steps}")
    return record


def save_checkpoint(folder: Path, model: Any, record: dict[str, Any], monitor_rows: int) -> Path:
    """Write ``model`` as the latest checkpoint (with SAC's replay buffer), then the training
    record naming it, each atomically; remove the checkpoints it replaces. Returns its path."""
    algorithm, n = record["algorithm"], int(model.num_timesteps)
    agent = folder / f"{algorithm}.checkpoint-{n}.zip"
    atomic_write(agent, agent_bytes(model))
    replay = None
    if getattr(model, "replay_buffer", None) is not None:
        replay = folder / f"{algorithm}.checkpoint-{n}.replay.pkl"
        buffer = io.BytesIO()
        model.save_replay_buffer(buffer)
        atomic_write(replay, buffer.getvalue())
    write_json(
        record_path(folder, algorithm),
        {
            **record,
            "num_timesteps": n,
            "agent": agent.name,
            "replay_buffer": None if replay is None else replay.name,
            "monitor_rows": monitor_rows,
            "posture-gym": __version__,
        },
    )
    for stale in folder.glob(f"{algorithm}.checkpoint-*"):
        if stale not in (agent, replay):
            stale.unlink(missing_ok=True)
    return agent


def agent_bytes(model: Any) -> bytes:
    """The SB3 save of ``model`` (a ``.zip``), for an atomic write."""
    buffer = io.BytesIO()
    model.save(buffer)
    return buffer.getvalue()


def keep_monitor_rows(monitor: Path, rows: int) -> int:
    """Cut the monitor file back to its header and first ``rows`` episodes (those of the
    checkpoint resumed; the rest are run again); the rows kept."""
    if not monitor.is_file():
        return 0
    lines = monitor.read_text(encoding="utf-8").splitlines(keepends=True)
    kept = lines[: 2 + rows]
    atomic_write(monitor, "".join(kept).encode())
    return max(0, len(kept) - 2)


def _learn(
    rl: ModuleType,
    folder: Path,
    settings: dict[str, Any],
    steps: int,
    resume: dict[str, Any] | None,
    every: int | None,
) -> Any:
    """Train (or resume) the agent to ``steps``, checkpointing; write the agent. Returns it."""
    algorithm = settings["algorithm"]
    for stale in folder.glob(f".{algorithm}.*.tmp*"):  # left by a run killed mid-write
        stale.unlink(missing_ok=True)
    monitor = folder / f"{algorithm}.monitor.csv"
    base_rows = 0 if resume is None else keep_monitor_rows(monitor, resume["monitor_rows"])
    env = rl.make_training_env(
        settings["n_envs"],
        settings["seed"],
        monitor,
        scenarios=settings["scenarios"],
        append=resume is not None,
        push_mode=settings["push_mode"],
    )
    record = {**settings, "steps": steps, "robots": env.num_envs}
    latest: list[Path] = []

    def save(model: Any, episodes: int) -> None:
        latest.append(save_checkpoint(folder, model, record, base_rows + episodes))

    try:
        if resume is None:
            model = rl.new_agent(algorithm, steps, env, settings["seed"])
        else:
            replay = resume["replay_buffer"]
            model = rl.resume_agent(
                folder / resume["agent"], env, settings["seed"], None if replay is None else folder / replay
            )
        period = (CHECKPOINT_EVERY, CHECKPOINT_SECONDS) if every is None else (every, None)
        try:
            rl.learn_to(model, steps, save, *period)
        except rl.TrainingInterrupted as exc:
            exc.checkpoint = latest[-1] if latest else None
            raise
        save(model, env.episode_count)
        atomic_write(folder / f"{algorithm}.zip", agent_bytes(model))
    finally:
        env.close()
    return model


def _start_line(
    algorithm: str,
    robots: int,
    n_envs: int,
    scenarios: str | None,
    steps: int,
    folder: Path,
    resume: dict[str, Any] | None,
    push_mode: str = "unactuated",
    planned: int | None = None,
) -> str:
    """What the run is about to do, saying when the robots are more than asked for."""
    name = algorithm.upper()
    asked = ""
    if robots != n_envs:
        count = len(ScenarioSet.parse(scenarios))
        asked = f" ({n_envs} asked: a whole number for each of the {count} scenarios of {scenarios!r})"
    if push_mode == "actuated":
        asked += ", acting during the push"
    if planned is not None and planned > steps:
        steps_text = f"{steps} steps ({planned} will run: whole updates)"
    else:
        steps_text = f"{steps} steps"
    if resume is not None:
        return (
            f"resuming {name} on {robots} robots{asked} at {resume['num_timesteps']} of {steps} steps "
            f"from {folder / resume['agent']}"
        )
    return f"training {name} on {robots} robots{asked} for {steps_text} into {folder}"


def rounding_note(rl: ModuleType, model: Any, asked: int) -> str:
    """Why the agent ran more steps than asked for (SB3 runs whole updates), or ``""``."""
    if model.num_timesteps <= asked:
        return ""
    update = rl.steps_per_update(model)
    if model.__class__.__name__ == "PPO":
        how = f"PPO runs whole rollouts of {update} steps, {model.n_steps} on each of {model.n_envs} robots"
    else:
        how = f"SAC steps all {model.n_envs} robots at once"
    return f"{asked} asked: {how}"


def _fresh_folder(out: Path, algorithm: str, force: bool) -> Path:
    """The output folder of a fresh start, an earlier run's agent and checkpoints removed
    (only with ``force``, and only once everything else is checked)."""
    earlier = refuse_fresh_start(earlier_run(out, algorithm), force)
    folder = output_dir(out)
    remove(earlier)
    return folder


def _planned_steps(rl: ModuleType, algorithm: str, steps: int, robots: int) -> int:
    """The steps SB3 will run for ``steps`` on ``robots``; a ``ValueError`` if that is absurdly
    more (over :data:`MAX_OVERSHOOT` times and 100,000 more)."""
    planned = rl.planned_steps(algorithm, steps, robots)
    if planned > MAX_OVERSHOOT * steps and planned - steps > 100_000:
        raise ValueError(
            f"{robots} robots run at least {planned} steps for --steps {steps} ({algorithm.upper()} "
            f"runs whole updates of every robot): lower --n-envs or raise --steps"
        )
    return planned


def train_agent(
    algorithm: str = "ppo",
    steps: int | None = None,
    out: str | Path = "out/rl",
    seed: int = 0,
    n_envs: int | None = None,
    scenarios: str | None = None,
    dpi: int = 110,
    resume: bool = False,
    force: bool = False,
    checkpoint_every: int | None = None,
    push_mode: str = "unactuated",
) -> Training:
    """Train ``algorithm`` for ``steps`` environment steps (default :data:`DEFAULT_STEPS`, or
    the checkpoint's when resuming) with ``n_envs`` robots (default: the agent's own), on
    randomised pushes or the named ``scenarios`` set; write the agent, its checkpoints
    (every ``checkpoint_every`` steps; see the module docstring), its monitor file and its
    learning curve. ``resume`` continues the latest checkpoint; ``force`` starts afresh
    over an earlier run's agent and checkpoints. ``push_mode``: the push reading trained in
    (``"actuated"``: the agent acts during the push; see ``FourLinkImpulse-v0``)."""
    choice("algorithm", algorithm, tuple(DEFAULT_STEPS))
    if steps is not None:
        steps = integer("steps", steps, minimum=1, maximum=MAX_STEPS)
    seed = integer("seed", seed, minimum=0, maximum=2**32 - 1)
    if flag("resume", resume) and flag("force", force):
        raise ValueError("--resume continues a training and --force starts afresh: ask for one of them")
    if checkpoint_every is not None:
        checkpoint_every = integer("checkpoint_every", checkpoint_every, minimum=1)
    check_dpi(dpi)
    rl = rl_module()
    asked_envs = n_envs
    n_envs = integer("n_envs", rl.ALGORITHMS[algorithm][2] if n_envs is None else n_envs, minimum=1)
    if scenarios is not None:
        ScenarioSet.parse(scenarios)  # an unknown set is refused before anything is written
    settings = {"algorithm": algorithm, "seed": seed, "n_envs": n_envs, "scenarios": scenarios}
    settings["push_mode"] = check_push_mode(push_mode)
    record = None
    if resume:  # the robots, like the steps, are the checkpoint's unless given
        check = {k: v for k, v in settings.items() if k != "n_envs" or asked_envs is not None}
        record = resumable(Path(out), algorithm, check, steps)
        n_envs = settings["n_envs"] = integer("n_envs", record["n_envs"], minimum=1)
        steps = record["steps"] if steps is None else steps
    else:
        steps = DEFAULT_STEPS[algorithm] if steps is None else steps
    robots = rl.training_robots(n_envs, scenarios)
    planned = _planned_steps(rl, algorithm, steps, robots)
    folder = Path(out) if resume else _fresh_folder(Path(out), algorithm, force)
    line = _start_line(
        algorithm, robots, n_envs, scenarios, steps, folder, record, settings["push_mode"], planned
    )
    print(line, flush=True)
    model = _learn(rl, folder, settings, steps, record, checkpoint_every)
    monitor = folder / f"{algorithm}.monitor.csv"
    x, returns = rl.learning_curve(monitor)
    where = ("randomised pushes" if scenarios is None else f"scenario set {scenarios!r}") + (
        ", acting during the push" if push_mode == "actuated" else ""
    )
    curve = learning_curve_figure(
        x,
        returns,
        f"{algorithm.upper()} on FourLinkImpulse-v0, {where}",
        folder / f"{algorithm}_learning_curve.png",
        dpi,
    )
    tail = returns[-max(1, len(returns) // 10) :].mean() if len(returns) else float("nan")
    return Training(
        folder / f"{algorithm}.zip",
        monitor,
        curve,
        int(model.num_timesteps),
        len(returns),
        float(tail),
        asked=steps,
        robots=robots,
        resumed_at=0 if record is None else int(record["num_timesteps"]),
        note=rounding_note(rl, model, steps),
    )


def learning_curve_figure(x: np.ndarray, returns: np.ndarray, title: str, path: Path, dpi: int = 110) -> Path:
    """Episode returns against environment steps, with a running mean of 1/50 of them."""
    fig = new_figure(6, 3.5, dpi=dpi)
    ax = fig.add_subplot()
    ax.plot(x, returns, lw=0.5, color="0.7")
    window = max(1, len(returns) // 50)
    if len(returns) >= window:
        smooth = np.convolve(returns, np.ones(window) / window, mode="valid")
        ax.plot(x[window - 1 :], smooth, color="k", label=f"mean of {window} episodes")
        ax.legend(fontsize=8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    return path
