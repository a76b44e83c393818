"""argparse as the ``posture-gym`` command line uses it: a one-line error, no abbreviated
flags, and a negative number read as a value."""

from __future__ import annotations

import argparse
import re
from typing import Any


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit status 2, and no abbreviated
    flags (``--algo`` is not ``--algorithm``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        """End with ``PROG: error: MESSAGE`` on stderr and exit status 2."""
        self.exit(2, f"{self.prog}: error: {message}\n")


NEGATIVE_NUMBER = re.compile(r"-(\d+\.?\d*|\.\d+)(e[+-]?\d+)?|-(inf|infinity|nan)", re.IGNORECASE)
"""What argparse takes for a negative number, a value rather than a flag: its own rule
(``-5``, ``-0.5``) and scientific notation and the IEEE words too (``-1e3``, ``-inf``), so
that a flag's own check answers them."""


def negative_numbers_as_values(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``parser`` and its subcommands' parsers reading every argument that
    :data:`NEGATIVE_NUMBER` matches as a value (argparse's own rule misses ``-1e3``, and
    ``--push-force -1e3`` was "expected one argument"); returns ``parser``."""
    matcher = re.compile(f"^(?:{NEGATIVE_NUMBER.pattern})$", NEGATIVE_NUMBER.flags)
    parser._negative_number_matcher = matcher  # type: ignore[attr-defined]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                negative_numbers_as_values(sub)
    return parser
