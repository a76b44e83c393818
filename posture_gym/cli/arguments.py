"""Argument types and flag groups shared by the subcommands."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from posture_gym._deprecation import moved_names
from posture_gym.cli import parser as command_parser
from posture_gym.experiments.execution import Execution
from posture_gym.experiments.figures import MAX_DPI, MIN_DPI

__getattr__ = moved_names(__name__, command_parser, ("NEGATIVE_NUMBER", "negative_numbers_as_values"))

POP_SIZE_HELP = (
    "solutions evaluated per generation, a multiple of 10 for MQEA (Table II: 50): for MQEA both "
    "its global population N_g and its s*n*K observations (K = pop-size / 10: MQEA's pop_size and "
    "n_offsprings in Python), for NSGA-II its pop_size"
)


def positive(
    kind: type, name: str, allow_zero: bool = False, upper: float | None = None, lower: float | None = None
) -> Callable[[str], Any]:
    """An argparse type: a finite number of ``kind`` that is > 0 (or >= 0), within
    ``[lower, upper]`` where given."""
    what = "an integer" if kind is int else "a number"

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {text!r}") from None
        if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            bound = ">= 0" if allow_zero else (">= 1" if kind is int else "positive and finite")
            raise argparse.ArgumentTypeError(
                f"{name} must be {'an integer ' if kind is int else ''}{bound}, got {text}"
            )
        if upper is not None and value > upper:
            shown = f"{int(upper):,}" if kind is int else f"{upper:g}"
            raise argparse.ArgumentTypeError(f"{name} must be at most {shown}, got {text}")
        if lower is not None and value < lower:
            raise argparse.ArgumentTypeError(f"{name} must be at least {lower:g}, got {text}")
        return value

    return parse


def finite(name: str) -> Callable[[str], float]:
    """An argparse type: any finite number (NaN and inf are refused, naming the flag)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text}")
        return value

    return parse


def dpi_type() -> Callable[[str], Any]:
    """--dpi: matplotlib draws nothing legible below 20 and runs out of memory far above 600."""
    return positive(int, "--dpi", lower=MIN_DPI, upper=MAX_DPI)


def add_cluster_arguments(parser: argparse.ArgumentParser) -> None:
    """``--scheduler``, ``--workers`` and ``--dashboard``: where the tasks of a command run."""
    parser.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler, tcp://HOST:PORT (default: a local cluster, or "
        "for reproduce this process)",
    )
    parser.add_argument(
        "--workers",
        type=positive(int, "--workers", upper=1024),
        default=None,
        help="worker processes of a local Dask cluster (default: one per core; reproduce runs "
        "in its own process unless this, --scheduler or --dashboard asks for a cluster)",
    )
    parser.add_argument(
        "--dashboard", action="store_true", help="serve the local cluster's Dask dashboard on :8787"
    )


def execution_from_args(args: argparse.Namespace, out: str | None = None) -> Execution:
    """The :class:`~posture_gym.experiments.execution.Execution` of a command's flags (those
    it has: ``--out``, ``--resume``, ``--force``, ``--quiet`` and the cluster flags), once
    its ``--scheduler`` (if any) answers and has a worker: a cluster that cannot be reached
    is refused before the command makes ``--out`` or touches what is in it (a local
    cluster is started by the command itself, if it needs one)."""
    execution = Execution(
        out=Path(out if out is not None else args.out),
        resume=getattr(args, "resume", False),
        force=getattr(args, "force", False),
        quiet=getattr(args, "quiet", False),
        scheduler=getattr(args, "scheduler", None),
        workers=getattr(args, "workers", None),
        dashboard=getattr(args, "dashboard", False),
    )
    if execution.scheduler is not None:
        with execution.client():  # the preflight: ConnectionError naming the address
            pass
    return execution


def print_file(path: str | Path) -> None:
    """Print a UTF-8 file the command wrote (a table) to stdout, whatever the locale's
    encoding: a character the terminal cannot show becomes a ``?`` instead of a
    ``UnicodeEncodeError`` after the run's work is done."""
    text = Path(path).read_text(encoding="utf-8")
    encoding = getattr(sys.stdout, "encoding", None) or "utf-8"
    print(text.encode(encoding, "replace").decode(encoding))
