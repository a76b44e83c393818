"""``posture-gym reproduce``: the paper's experiment, end to end, with its tables and figures.

See :mod:`posture_gym.experiments.reproduction` for what is computed and written.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from posture_gym.cli.arguments import (
    POP_SIZE_HELP,
    add_cluster_arguments,
    execution_from_args,
    finite,
    positive,
    print_file,
)
from posture_gym.cli.commands import COMMANDS
from posture_gym.cli.validate import add_output_arguments
from posture_gym.control.policy import LOOPS
from posture_gym.experiments.algorithms import ALGORITHMS
from posture_gym.experiments.compilation import compile_ahead
from posture_gym.experiments.reading import BUILT_IN
from posture_gym.experiments.reproduction import READING_SETS, ReproduceConfig, Reproduction, reproduce

DEFAULTS = ReproduceConfig()


def config_from_args(args: argparse.Namespace) -> ReproduceConfig:
    """The reproduction the flags describe (a flag a reading replaces, given beside
    ``--reading``, is refused even at its default value)."""
    given = [key for key in READING_SETS if getattr(args, key) is not None]
    if args.reading is not None and given:
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        raise ValueError(
            f"--reading sets what {flags} set{'s' * (len(given) == 1)}: "
            f"drop {'it' if len(given) == 1 else 'them'}"
        )
    for key in READING_SETS:
        if getattr(args, key) is None:
            setattr(args, key, getattr(DEFAULTS, key))
    return ReproduceConfig(
        seed=args.seed,
        algorithm=args.algorithm,
        generations=args.generations,
        pop_size=args.pop_size,
        max_iter=args.max_iter,
        loop=args.loop,
        tolerance=args.tolerance,
        push_force=args.push_force,
        push_duration=args.push_duration,
        com_fraction=args.com_fraction,
        reading=args.reading,
        readings=args.readings,
        feasible=args.feasible,
        robust=args.robust,
        robust_unconstrained=args.robust_unconstrained,
        mpc=args.mpc,
        validate=args.validate,
        envelope_iterations=args.envelope_iterations,
        animations=not args.no_animations,
        dpi=args.dpi,
    )


def cmd_reproduce(args: argparse.Namespace) -> int:
    config, execution = config_from_args(args), execution_from_args(args)
    command = ["posture-gym", "reproduce", *sys.argv[2:]] if sys.argv[1:2] == ["reproduce"] else None
    needed = {
        "paper": True,
        "feasible": config.feasible,
        "env": config.validate,
        "mpc": config.mpc,
        "readings": bool(config.readings),
        "solver-parts": config.feasible or bool(config.readings),
    }
    compile_ahead([path for path, used in needed.items() if used], progress=not args.quiet)
    print_summary(reproduce(config, execution, command))
    return 0


def print_summary(result: Reproduction) -> None:
    """Table III, the rank correlations, the paper's qualitative checks and what was written."""
    print_file(result.out / "table3.md")
    print(
        "rank correlations over the front (Spearman):",
        ", ".join(f"{k} {'-' if v is None else f'{v:+.2f}'}" for k, v in result.correlations.items()),
    )
    for name, ok in result.checks.items():
        print(f"  [{'x' if ok else ' '}] {name}")
    seconds = dict(result.seconds)
    total, optimization = seconds.pop("all outputs"), seconds.pop("optimization")
    stages = "".join(f"; {name} {t:.1f} s" for name, t in seconds.items())
    print(
        f"\n{result.evaluations} evaluations in {optimization:.1f} s{stages}; all outputs in {total:.1f} s:"
    )
    for path in result.written:
        print(f"  {path}")


def add_parser(sub: Any) -> None:
    p = sub.add_parser("reproduce", help=COMMANDS["reproduce"])
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--seed", type=positive(int, "--seed", allow_zero=True), default=DEFAULTS.seed)
    p.add_argument(
        "--algorithm",
        choices=ALGORITHMS,
        default=DEFAULTS.algorithm,
        help="optimiser; all run at the same evaluation budget (default: mqea)",
    )
    p.add_argument(
        "--generations",
        type=positive(int, "--generations", allow_zero=True),
        default=DEFAULTS.generations,
        help="generations after the first (Table II: 10, so 550 evaluations)",
    )
    p.add_argument(
        "--pop-size",
        type=positive(int, "--pop-size"),
        default=DEFAULTS.pop_size,
        help=POP_SIZE_HELP,
    )
    p.add_argument("--max-iter", type=positive(int, "--max-iter"), default=None)
    p.add_argument("--loop", choices=LOOPS, default=None)
    p.add_argument(
        "--tolerance",
        type=positive(float, "--tolerance"),
        default=None,
        help="recovery-time tolerance of f3, degrees",
    )
    p.add_argument("--push-force", type=finite("--push-force"), default=None, help="N at the shoulder")
    p.add_argument(
        "--push-duration",
        type=positive(float, "--push-duration", allow_zero=True),
        default=None,
    )
    p.add_argument(
        "--com-fraction",
        type=positive(float, "--com-fraction"),
        default=None,
        help="where the point masses sit along the links (1 = distal ends)",
    )
    p.add_argument(
        "--reading",
        default=None,
        metavar="NAME_OR_FILE",
        help="another reading of the paper's open choices: a built-in one ("
        + ", ".join(BUILT_IN)
        + ") or a TOML file of its choices (sets what the six flags above set)",
    )
    add_experiment_arguments(p)
    add_output_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_cluster_arguments(p)
    p.set_defaults(run=cmd_reproduce)


def add_experiment_arguments(p: argparse.ArgumentParser) -> None:
    """Resuming, and the side experiments beside the paper's (readings, feasible, robust,
    validation in the twin)."""
    p.add_argument("--resume", action="store_true", help="continue from --out/checkpoint.pkl")
    p.add_argument("--force", action="store_true", help="start afresh over the checkpoints in --out")
    p.add_argument(
        "--no-readings",
        dest="readings",
        action="store_false",
        help="skip the table of other readings of the paper",
    )
    p.add_argument(
        "--no-feasible",
        dest="feasible",
        action="store_false",
        help="skip the feasible experiment (contact constraints, same seed and budget)",
    )
    p.add_argument(
        "--robust",
        metavar="SET",
        default=None,
        help="also run the robust experiment: the feasible one scored on this scenario set "
        "(e.g. robust; see posture_gym.tuning.scenarios); off by default",
    )
    p.add_argument(
        "--robust-unconstrained",
        action="store_true",
        help="tune the robust experiment without the contact and joint-range constraints (the "
        "paper's problem on the scenario set: picks a pinned foot can execute, a real foot may not)",
    )
    p.add_argument(
        "--mpc",
        action="store_true",
        help="also run the MPC experiment: the feasible one with every controller replanning each "
        "control step (a receding-horizon ILQR); opt-in, it costs minutes (see README)",
    )
    p.add_argument(
        "--no-validate",
        dest="validate",
        action="store_false",
        help="skip replaying the picks in the MuJoCo twin",
    )
