"""Where an experiment writes: its output folder, atomic files, JSON-ready values, versions."""

from __future__ import annotations

import json
import math
import os
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym._version import __version__


def listed(what: str, value: Any) -> tuple[Any, ...]:
    """A sequence of names or paths as a tuple; one (a string or a path) is a tuple of one,
    not its characters."""
    if isinstance(value, (str, Path)):
        return (value,)
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{what} must be a list, got {value!r}")
    return tuple(value)


def output_dir(path: str | Path) -> Path:
    """The output folder, created if needed; a path that is a file, or one that cannot be
    made, is a ``ValueError``."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"the output folder (--out) {str(path)!r} is a file, not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(
            f"cannot make the output folder (--out) {str(path)!r}: {exc.strerror or exc}"
        ) from None
    return out


def atomic_write(path: Path, payload: bytes) -> None:
    """Write ``payload`` to ``path`` so that a kill at any moment leaves either the old file
    or the new one: a temporary file in the same folder, fsync, rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, record: Any, sort_keys: bool = True) -> Path:
    """``record`` (made JSON-ready by :func:`clean`) written atomically to ``path``."""
    text = json.dumps(clean(record), indent=1, sort_keys=sort_keys) + "\n"
    atomic_write(path, text.encode())
    return path


def versions() -> dict[str, str]:
    """The versions of Python and the packages a run's numbers depend on."""
    out = {"python": platform.python_version(), "posture-gym": __version__}  # the code that ran
    for dist in ("numpy", "scipy", "pymoo", "gymnasium", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def clean(value: Any) -> Any:
    """JSON-ready: arrays to lists, NaN and inf to None."""
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return clean(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
