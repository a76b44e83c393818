"""The ``posture-gym`` command: argparse over :mod:`posture_gym.experiments`, one module per command.

Subcommands:

* ``reproduce``: the paper's experiment (MQEA over the 12 ILQR weights, PSSA for the
  four preference settings) with its tables and figures, and more;
* ``compare-optimizers``: MQEA against NSGA-II, NSGA-III, MOEA/D and random search;
* ``sweep``: a grid of seeds x algorithms x pushes x readings, one Dask task per run;
* ``readings``: a search of the paper's open choices for the reading that gives its Table III;
* ``train-rl``, ``compare-controllers``: stable-baselines3 agents beside the ILQR
  controllers (the ``rl`` extra);
* ``validate``: a run's selected controllers replayed in the MuJoCo twin, on a real foot;
* ``robustness``: a run's selected controllers (and agents) on a scenario set;
* ``demo``: push the robot and watch it respond without a controller;
* ``compile``: compile every kernel ahead of use;
* ``docs``: build the documentation site of a checkout (the ``docs`` extra).

Bad input ends with a one-line message and exit status 2, never a traceback; a command whose
stdout's reader has gone (``posture-gym reproduce | head -1``) ends silently with status 141,
as a writer killed by ``SIGPIPE`` does. A command
that writes into a folder holds its lock (:func:`~posture_gym.experiments.folders.output_lock`)
while it runs: a second one writing there is refused.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import select
import shlex
import signal
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from posture_gym._signals import TermAsInterrupt
from posture_gym._version import __version__
from posture_gym.cli.commands import COMMANDS, module_of
from posture_gym.cli.parser import Parser, negative_numbers_as_values
from posture_gym.experiments.folders import output_lock


def build_parser(commands: Iterable[str] = COMMANDS) -> argparse.ArgumentParser:
    """The command line's parser, with the flags of ``commands`` (default: every one); the
    others are listed with their help line (:data:`~posture_gym.cli.commands.COMMANDS`)
    but take no flags, so that running one command imports its own module alone.
    ``ValueError`` for a name that is no command (a bare string counts as one name)."""
    built = {commands} if isinstance(commands, str) else set(commands)
    if unknown := sorted(built - set(COMMANDS)):
        raise ValueError(f"no such command: {', '.join(unknown)} (the commands: {', '.join(COMMANDS)})")
    parser = Parser(
        prog="posture-gym",
        description="Multi-objective tuning of ILQR balance controllers for a pushed humanoid: the "
        "paper's experiment, its baselines and their checks on a real foot.",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"posture-gym {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, help_line in COMMANDS.items():
        if name in built:
            importlib.import_module(module_of(name)).add_parser(sub)
        else:
            sub.add_parser(name, help=help_line)
    return negative_numbers_as_values(parser)


def output_folder(args: argparse.Namespace) -> Path | None:
    """The folder the parsed command writes into: its ``--out``, or for ``validate``
    without one, ``validation/`` beside the run record (``None``: a command without ``--out``)."""
    if not hasattr(args, "out"):
        return None
    if args.command == "validate" and args.out is None:
        return Path(args.run_json).parent / "validation"
    if args.out is not None and not str(args.out).strip():
        raise ValueError("--out is empty: name the output folder (e.g. --out out)")
    return None if args.out is None else Path(args.out)


CLOSED_STDOUT = 128 + signal.SIGPIPE
"""Exit status when stdout's reader has gone (141: a writer killed by ``SIGPIPE``)."""


def _stdout_flushed() -> bool:
    """Flush stdout; False when its reader has gone, stdout then pointed at the null device
    so that the interpreter's last flush reports nothing ("Exception ignored ...
    BrokenPipeError"). True without a stdout (``>&-``: Python's is None)."""
    if sys.stdout is None:
        return True
    try:
        sys.stdout.flush()
        return True
    except BrokenPipeError:
        with contextlib.suppress(OSError, ValueError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)
        return False


def _stdout_reader_gone() -> bool:
    """Whether stdout is a pipe whose reader has closed it (its write end polls as an error)."""
    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & (select.POLLERR | select.POLLHUP) for _, events in poll.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll (Windows), no file descriptor
        return False


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = argv[:1] if argv and argv[0] in COMMANDS else []  # its flags alone are built
    args = build_parser(command).parse_args(argv)  # argparse's own prints ignore a closed stdout
    term = TermAsInterrupt()
    try:
        folder = output_folder(args)
        if folder is None:
            lock: contextlib.AbstractContextManager[Any] = contextlib.nullcontext()
        else:
            lock = output_lock(folder, shlex.join(["posture-gym", *argv]))
        with lock, term:
            status = args.run(args)
            return status if _stdout_flushed() else CLOSED_STDOUT  # a closed pipe met here, not at exit
    except (ValueError, OSError) as exc:
        if isinstance(exc, BrokenPipeError) and _stdout_reader_gone():  # ``| head`` ended while it ran
            _stdout_flushed()
            return CLOSED_STDOUT
        print(f"posture-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            f"posture-gym {args.command}: error: out of memory (a horizon, population or figure too large)",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (TermAsInterrupt): the cluster closed, checkpoints kept
        print(f"posture-gym {args.command}: interrupted", file=sys.stderr)
        return 128 + int(term.signum)  # the shell's convention: 130 for Ctrl-C, 143 for SIGTERM


if __name__ == "__main__":
    sys.exit(main())
