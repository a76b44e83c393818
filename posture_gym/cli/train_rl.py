"""``posture-gym train-rl``: train a stable-baselines3 agent on ``FourLinkImpulse-v0`` (rl extra).

See :mod:`posture_gym.experiments.train_rl`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from posture_gym.cli.arguments import dpi_type, positive
from posture_gym.cli.commands import COMMANDS
from posture_gym.envs.vector_env import MAX_ENVS
from posture_gym.experiments.train_rl import CHECKPOINT_EVERY, CHECKPOINT_SECONDS, DEFAULT_STEPS, train_agent
from posture_gym.push import PUSH_MODES
from posture_gym.tuning.scenarios import SCENARIO_SETS


def scenario_set_name(value: str) -> str:
    """argparse type: the name of a shipped scenario set."""
    if value not in SCENARIO_SETS:
        raise argparse.ArgumentTypeError(
            f"unknown scenario set {value!r}; choose from {sorted(SCENARIO_SETS)}"
        )
    return value


def cmd_train_rl(args: argparse.Namespace) -> int:
    try:
        result = train_agent(
            args.algorithm,
            args.steps,
            args.out,
            args.seed,
            args.n_envs,
            args.scenarios,
            args.dpi,
            resume=args.resume,
            force=args.force,
            checkpoint_every=args.checkpoint_every,
            push_mode=args.push_mode,
        )
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: the agent so far is a checkpoint
        checkpoint = getattr(exc, "checkpoint", None)
        if checkpoint is None:  # before training began, or a second interrupt while saving
            print(
                f"posture-gym train-rl: interrupted; a checkpoint already in {args.out} is kept "
                "(--resume continues it)",
                file=sys.stderr,
            )
            return 128 + int(getattr(exc, "signum", 2))
        steps = getattr(exc, "steps", "?")
        print(
            f"posture-gym train-rl: interrupted at {steps} steps; the agent so far is {checkpoint} "
            "(--models loads it), --resume continues its training",
            file=sys.stderr,
        )
        return 128 + int(getattr(exc, "signum", 2))
    name = args.algorithm.upper()
    ran = f"{result.steps} steps" + (f" ({result.note})" if result.note else "")
    print(f"trained {name}, {ran}: {result.episodes} episodes, final mean return {result.final_return:.1f}")
    print(f"wrote {result.agent}, {result.monitor}, {result.curve}")
    return 0


def add_parser(sub: Any) -> None:
    t = sub.add_parser("train-rl", help=COMMANDS["train-rl"])
    t.add_argument(
        "--algorithm", choices=tuple(DEFAULT_STEPS), default="ppo", help="the SB3 agent (default: ppo)"
    )
    defaults = ", ".join(f"{steps} for {algo}" for algo, steps in DEFAULT_STEPS.items())
    t.add_argument(
        "--steps",
        type=positive(int, "--steps"),
        default=None,
        help=f"environment steps in all (default: {defaults}; with --resume, the checkpoint's)",
    )
    t.add_argument("--out", default="out/rl")
    t.add_argument("--seed", type=positive(int, "--seed", allow_zero=True), default=0)
    t.add_argument(
        "--n-envs",
        type=positive(int, "--n-envs", upper=MAX_ENVS),
        default=None,
        help="robots in the native vector env (default: 16; with --resume, the checkpoint's)",
    )
    t.add_argument(
        "--scenarios",
        type=scenario_set_name,
        default=None,
        help=f"train on a named scenario set ({', '.join(SCENARIO_SETS)}) instead of randomised pushes: "
        "robots spread evenly over its scenarios, with their robots, noise and delays",
    )
    t.add_argument(
        "--push-mode",
        choices=PUSH_MODES,
        default="unactuated",
        help="the push reading trained in: joints limp during a force push (the paper's, default) "
        "or the agent acting in it",
    )
    t.add_argument(
        "--checkpoint-every",
        type=positive(int, "--checkpoint-every"),
        default=None,
        metavar="STEPS",
        help=f"save a checkpoint every STEPS environment steps (default: every {CHECKPOINT_EVERY} "
        f"steps or {CHECKPOINT_SECONDS:g} s, whichever comes first)",
    )
    t.add_argument(
        "--resume", action="store_true", help="continue the latest checkpoint in --out to --steps in all"
    )
    t.add_argument(
        "--force", action="store_true", help="start afresh over an earlier agent and checkpoints in --out"
    )
    t.add_argument("--dpi", type=dpi_type(), default=110)
    t.set_defaults(run=cmd_train_rl)
