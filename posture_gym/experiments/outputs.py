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


def output_dir(path: str | Path, name: str = "--out") -> Path:
    """The output folder, created if needed; a path that is a file is a ``ValueError``."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{name} {str(path)!r} is a file, not a directory")
    out.mkdir(parents=True, exist_ok=True)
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
    out = {"python": platform.python_version()}
    for dist in ("posture-gym", "numpy", "scipy", "pymoo", "gymnasium", "matplotlib"):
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
