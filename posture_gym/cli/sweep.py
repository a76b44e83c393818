"""``posture-gym sweep``: a grid of whole optimization runs, one Dask task each.

See :mod:`posture_gym.experiments.sweeps` for the grid's file format and what is written.
"""

from __future__ import annotations

import argparse
import sys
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
from posture_gym.experiments.sweeps import KEYS, READING_KWARGS, SweepSpec, read_sweep_file, sweep
from posture_gym.push import PushSpec


def push_argument(text: str) -> PushSpec:
    """argparse type: ``--push force=20,duration=0.5`` or ``--push impulse=8``."""
    try:
        return PushSpec.from_text(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def cmd_sweep(args: argparse.Namespace) -> int:
    data = read_sweep_file(args.file) if args.file else {}
    for key in KEYS:
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    spec = SweepSpec.from_mapping(data, f"sweep file {args.file}" if args.file else "sweep")
    _, written = sweep(spec, execution_from_args(args))
    print_file(written[0])
    print("wrote " + ", ".join(map(str, written)), file=sys.stderr)
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser("sweep", help=COMMANDS["sweep"])
    p.add_argument("file", nargs="?", default=None, help="a TOML file of the grid (flags override it)")
    p.add_argument("--out", default="out/sweep")
    p.add_argument(
        "--seeds",
        nargs="+",
        type=positive(int, "--seeds", allow_zero=True),
        default=None,
        help="the seeds themselves, e.g. --seeds 1 2 3 (compare-optimizers' --seeds is a count)",
    )
    p.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=None)
    p.add_argument("--readings", nargs="+", choices=list(READING_KWARGS), default=None)
    p.add_argument(
        "--push",
        dest="pushes",
        action="append",
        type=push_argument,
        default=None,
        help="a push of the grid, force=F,duration=D or impulse=P (repeat for more)",
    )
    p.add_argument("--budget", type=positive(int, "--budget"), default=None, help="evaluations per run")
    p.add_argument(
        "--pop-size", dest="pop_size", type=positive(int, "--pop-size"), default=None, help=POP_SIZE_HELP
    )
    p.add_argument("--resume", action="store_true", help="reuse the finished runs kept in --out/tasks")
    p.add_argument("--force", action="store_true", help="start afresh over the runs kept in --out/tasks")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_cluster_arguments(p)
    p.set_defaults(run=cmd_sweep)
