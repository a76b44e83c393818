"""Training a stable-baselines3 agent and drawing its learning curve (``posture-gym train-rl``).

``ppo`` or ``sac`` trains on ``FourLinkImpulse-v0`` with randomised pushes (10-30 N for
0.2-0.6 s) on the native vector env, or on a scenario set's robots, pushes, noise and
delays; the agent, its monitor file and its learning curve are written to the output
folder. Needs the ``rl`` extra.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from posture_gym._checks import choice, integer
from posture_gym.experiments.figures import check_dpi, new_figure
from posture_gym.experiments.outputs import output_dir
from posture_gym.tuning.scenarios import ScenarioSet

DEFAULT_STEPS = {"ppo": 1_000_000, "sac": 400_000}
"""Environment steps of each agent's training by default (the budgets at which each
matched the other on the held-out pushes; see docs/baselines.md)."""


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
    """What :func:`train_agent` wrote, and the learning curve's last tenth."""

    agent: Path
    monitor: Path
    curve: Path
    steps: int
    episodes: int
    final_return: float


def train_agent(
    algorithm: str = "ppo",
    steps: int | None = None,
    out: str | Path = "out/rl",
    seed: int = 0,
    n_envs: int | None = None,
    scenarios: str | None = None,
    dpi: int = 110,
) -> Training:
    """Train ``algorithm`` for ``steps`` environment steps (default :data:`DEFAULT_STEPS`)
    with ``n_envs`` robots (default: the agent's own), on randomised pushes or the named
    ``scenarios`` set; write the agent, its monitor file and its learning curve."""
    choice("algorithm", algorithm, tuple(DEFAULT_STEPS))
    steps = integer("steps", DEFAULT_STEPS[algorithm] if steps is None else steps, minimum=1)
    seed = integer("seed", seed, minimum=0, maximum=2**32 - 1)
    if n_envs is not None:
        integer("n_envs", n_envs, minimum=1)
    check_dpi(dpi)
    rl = rl_module()
    if scenarios is not None:
        ScenarioSet.parse(scenarios)  # an unknown set is refused before anything is written
    folder = output_dir(out)
    path = rl.train(algorithm, steps, folder, seed=seed, n_envs=n_envs, scenarios=scenarios)
    monitor = folder / f"{algorithm}.monitor.csv"
    x, returns = rl.learning_curve(monitor)
    where = "randomised pushes" if scenarios is None else f"scenario set {scenarios!r}"
    curve = learning_curve_figure(
        x,
        returns,
        f"{algorithm.upper()} on FourLinkImpulse-v0, {where}",
        folder / f"{algorithm}_learning_curve.png",
        dpi,
    )
    tail = returns[-max(1, len(returns) // 10) :].mean() if len(returns) else float("nan")
    return Training(path, monitor, curve, steps, len(returns), float(tail))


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
    fig.savefig(path)
    return path
