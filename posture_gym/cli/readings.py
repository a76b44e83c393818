"""``posture-gym readings``: which reading of the paper's open choices gives its Table III.

See :mod:`posture_gym.experiments.reading_search` for the search and its file format.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from posture_gym.cli.arguments import (
    POP_SIZE_HELP,
    add_cluster_arguments,
    execution_from_args,
    positive,
    print_file,
)
from posture_gym.cli.commands import COMMANDS
from posture_gym.experiments.reading_report import goal_line, write_search
from posture_gym.experiments.reading_search import METHODS, SearchSpec, read_search_file, search

FLAGS = ("readings", "method", "samples", "finalists", "seed", "budget", "pop_size")


def cmd_readings(args: argparse.Namespace) -> int:
    data = read_search_file(args.file) if args.file else {}
    for key in FLAGS:
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    spec = SearchSpec.from_mapping(data, f"search file {args.file}" if args.file else "readings")
    execution = execution_from_args(args)
    started = time.perf_counter()
    result = search(spec, execution)
    seconds = time.perf_counter() - started
    written = write_search(execution.out, result, seconds)
    print_file(written[0]) if args.verbose else print(goal_line(result))
    print(
        f"{len(result.stage1)} readings scored, {len(result.stage2)} run in whole, in {seconds:.0f} s; "
        "wrote " + ", ".join(map(str, written)),
        file=sys.stderr,
    )
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser("readings", help=COMMANDS["readings"])
    p.add_argument("file", nargs="?", default=None, help="a TOML file of the search (flags override it)")
    p.add_argument("--out", default="out/readings")
    p.add_argument(
        "--readings", type=positive(int, "--readings", allow_zero=True), default=None,
        help="readings sampled from the space beside the built-in ones (default 64)",
    )  # fmt: skip
    p.add_argument("--method", choices=METHODS, default=None, help="how the space is sampled (default lhs)")
    p.add_argument(
        "--samples", type=positive(int, "--samples"), default=None,
        help="random weight vectors per reading in stage 1 (default 40)",
    )  # fmt: skip
    p.add_argument(
        "--finalists", type=positive(int, "--finalists", allow_zero=True), default=None,
        help="readings run in whole (MQEA and PSSA) in stage 2 (default 3)",
    )  # fmt: skip
    p.add_argument("--seed", type=positive(int, "--seed", allow_zero=True), default=None)
    p.add_argument(
        "--budget", type=positive(int, "--budget"), default=None, help="stage 2's evaluations (550)"
    )
    p.add_argument(
        "--pop-size", dest="pop_size", type=positive(int, "--pop-size"), default=None, help=POP_SIZE_HELP
    )
    p.add_argument("--resume", action="store_true", help="reuse the readings kept in --out/tasks")
    p.add_argument("--force", action="store_true", help="start afresh over the readings kept in --out/tasks")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--verbose", action="store_true", help="print readings.md, not just the answer")
    add_cluster_arguments(p)
    p.set_defaults(run=cmd_readings)
