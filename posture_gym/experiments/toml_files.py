"""TOML input files (sweeps, readings, searches) read in one way: a missing file, bad
encoding or bad TOML is one ``ValueError`` naming the file."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TOMLDecodeError = tomllib.TOMLDecodeError


def loads(text: str, source: str) -> dict[str, Any]:
    """The table of TOML ``text``; bad TOML is a ``ValueError`` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source} is not valid TOML: {exc}") from None


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The table of the TOML file at ``path`` (a ``what`` file: "sweep", "search", ...)."""
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"no {what} file at {path}")
    try:
        text = file.read_text(encoding="utf-8-sig")  # a BOM is no error
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read the {what} file {path}: {exc}") from None
    return loads(text, str(path))
