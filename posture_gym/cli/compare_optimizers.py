"""``posture-gym compare-optimizers``: MQEA against other pymoo algorithms on PostureProblem.

See :mod:`posture_gym.experiments.optimizer_comparison` for how they are scored.
"""

from __future__ import annotations

import argparse
from typing import Any

from posture_gym.cli.arguments import (
    POP_SIZE_HELP,
    add_cluster_arguments,
    execution_from_args,
    positive,
    print_file,
)
from posture_gym.cli.commands import COMMANDS
from posture_gym.experiments.algorithms import ALGORITHMS
from posture_gym.experiments.optimizer_comparison import ComparisonConfig, compare_optimizers

DEFAULTS = ComparisonConfig()


def cmd_compare_optimizers(args: argparse.Namespace) -> int:
    config = ComparisonConfig(tuple(args.algorithms), tuple(args.budgets), args.seeds, args.pop_size)
    written = compare_optimizers(config, execution_from_args(args))
    print_file(written[0])
    print("wrote " + ", ".join(map(str, written)))
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser("compare-optimizers", help=COMMANDS["compare-optimizers"])
    p.add_argument("--out", default="out/compare-optimizers")
    p.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=list(DEFAULTS.algorithms))
    p.add_argument(
        "--budgets",
        nargs="+",
        type=positive(int, "--budgets"),
        default=list(DEFAULTS.budgets),
        help="evaluation budgets (default: the paper's 550 and 2500)",
    )
    p.add_argument(
        "--seeds",
        type=positive(int, "--seeds"),
        default=DEFAULTS.seeds,
        help=f"how many runs of each algorithm, from seeds 0 to N-1 (default: {DEFAULTS.seeds}; sweep's "
        "--seeds lists the seeds themselves)",
    )
    p.add_argument(
        "--pop-size", type=positive(int, "--pop-size"), default=DEFAULTS.pop_size, help=POP_SIZE_HELP
    )
    p.add_argument("--resume", action="store_true", help="reuse the finished runs kept in --out/runs")
    p.add_argument("--force", action="store_true", help="start afresh over the runs kept in --out/runs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_cluster_arguments(p)
    p.set_defaults(run=cmd_compare_optimizers)
