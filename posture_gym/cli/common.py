"""Argument types and output handling shared by the subcommands."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def output_dir(path: str) -> Path:
    """The output directory, created if needed; a path that is a file is an error."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {path!r} is a file, not a directory")
    out.mkdir(parents=True, exist_ok=True)
    return out


def positive(kind: type, name: str, allow_zero: bool = False) -> Callable[[str], Any]:
    """An argparse type: a number of ``kind`` that is > 0 (or >= 0)."""

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a {kind.__name__}, got {text!r}") from None
        if value < 0 or (value == 0 and not allow_zero):
            raise argparse.ArgumentTypeError(
                f"{name} must be {'>= 0' if allow_zero else 'positive'}, got {text}"
            )
        return value

    return parse
