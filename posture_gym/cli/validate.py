"""``posture-gym validate RUN.json``: a run's selected controllers on a real foot, in MuJoCo.

See :mod:`posture_gym.experiments.validate` for what is computed and written.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from posture_gym._checks import distinct
from posture_gym.cli.arguments import dpi_type, positive, print_file
from posture_gym.cli.commands import COMMANDS
from posture_gym.experiments.validate import (
    DEFAULT_ENVELOPE_ITERATIONS,
    MAX_ENVELOPE_ITERATIONS,
    validate_run,
)


def cmd_validate(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    experiments = list(distinct(args.experiment)) if args.experiment else None  # each validated once
    result = validate_run(
        args.run_json, args.out, experiments, args.envelope_iterations, args.dpi, not args.no_animations
    )
    print_file(result.table)
    print(f"validated in {time.perf_counter() - started:.1f} s:")
    for path in result.written:
        print(f"  {path}")
    return 0


def add_output_arguments(p: argparse.ArgumentParser) -> None:
    """``--envelope-iterations``, ``--no-animations`` and ``--dpi``, as validate and reproduce share them."""
    p.add_argument(
        "--envelope-iterations",
        type=positive(int, "--envelope-iterations", allow_zero=True, upper=MAX_ENVELOPE_ITERATIONS),
        default=DEFAULT_ENVELOPE_ITERATIONS,
        help=f"bisection steps of the push envelopes (0: none; default {DEFAULT_ENVELOPE_ITERATIONS})",
    )
    p.add_argument("--no-animations", action="store_true")
    p.add_argument("--dpi", type=dpi_type(), default=110)


def add_parser(sub: Any) -> None:
    p = sub.add_parser("validate", help=COMMANDS["validate"])
    p.add_argument("run_json", help="a run record (run.json of posture-gym reproduce)")
    p.add_argument("--out", default=None, help="output directory (default: validation/ beside RUN_JSON)")
    p.add_argument(
        "--experiment",
        action="append",
        default=None,
        help="an experiment of the record (paper, one_iteration, feasible, robust); repeatable; default all",
    )
    add_output_arguments(p)
    p.set_defaults(run=cmd_validate)
