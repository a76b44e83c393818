"""TOML input files (sweeps, readings, searches) read in one way: a missing file, bad
encoding or bad TOML is one ``ValueError`` naming the file; so is a table that is not one,
holds an unknown key or a bad value (:func:`from_table`)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TOMLDecodeError = tomllib.TOMLDecodeError
T = TypeVar("T")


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


def from_table(
    build: Callable[..., T],
    data: Any,
    keys: Iterable[str],
    source: str,
    what: str,
    noun: str = "key",
    listing: str | None = None,
) -> T:
    """``build(**data)`` of a TOML table or the flags. Not a table (``what`` says what it
    should be), an unknown ``noun`` (``listing`` names the known ones; default "expected
    ...") or a value ``build`` refuses is one ``ValueError`` naming ``source``."""
    keys = list(keys)
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: {what}, got {data!r:.60}")
    unknown = sorted(set(data) - set(keys))
    if unknown:
        listing = f"expected {', '.join(keys)}" if listing is None else listing
        raise ValueError(f"{source}: unknown {noun} {unknown[0]!r} ({listing})")
    try:
        return build(**data)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None
