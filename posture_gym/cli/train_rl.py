"""``posture-gym train-rl``: train a stable-baselines3 agent on ``FourLinkImpulse-v0`` (rl extra).

See :mod:`posture_gym.experiments.train_rl`.
"""

from __future__ import annotations

import argparse
from typing import Any

from posture_gym.cli.arguments import dpi_type, positive
from posture_gym.experiments.train_rl import DEFAULT_STEPS, train_agent
from posture_gym.tuning.scenarios import SCENARIO_SETS


def scenario_set_name(value: str) -> str:
    """argparse type: the name of a shipped scenario set."""
    if value not in SCENARIO_SETS:
        raise argparse.ArgumentTypeError(
            f"unknown scenario set {value!r}; choose from {sorted(SCENARIO_SETS)}"
        )
    return value


def cmd_train_rl(args: argparse.Namespace) -> int:
    result = train_agent(
        args.algorithm, args.steps, args.out, args.seed, args.n_envs, args.scenarios, args.dpi
    )
    name = args.algorithm.upper()
    print(
        f"trained {name}, {result.steps} steps: {result.episodes} episodes, "
        f"final mean return {result.final_return:.1f}"
    )
    print(f"wrote {result.agent}, {result.monitor}, {result.curve}")
    return 0


def add_parser(sub: Any) -> None:
    t = sub.add_parser("train-rl", help="train a stable-baselines3 agent on FourLinkImpulse-v0 (rl extra)")
    t.add_argument(
        "--algorithm", choices=tuple(DEFAULT_STEPS), default="ppo", help="the SB3 agent (default: ppo)"
    )
    t.add_argument(
        "--steps",
        type=positive(int, "--steps"),
        default=None,
        help=f"environment steps (default: {DEFAULT_STEPS})",
    )
    t.add_argument("--out", default="out/rl")
    t.add_argument("--seed", type=positive(int, "--seed", allow_zero=True), default=0)
    t.add_argument(
        "--n-envs",
        type=positive(int, "--n-envs"),
        default=None,
        help="robots in the native vector env (default: 16)",
    )
    t.add_argument(
        "--scenarios",
        type=scenario_set_name,
        default=None,
        help=f"train on a named scenario set ({', '.join(SCENARIO_SETS)}) instead of randomised pushes: "
        "robots spread evenly over its scenarios, with their robots, noise and delays",
    )
    t.add_argument("--dpi", type=dpi_type(), default=110)
    t.set_defaults(run=cmd_train_rl)
