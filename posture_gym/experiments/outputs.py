"""Where an experiment writes: its output folder, atomic files (text, JSON, figures, GIFs),
JSON-ready values, versions."""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import secrets
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym._version import __version__
from posture_gym.envs import render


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


class OutputWriteError(OSError):
    """An output file that could not be written: the message names the file and says what
    was left in its place (``str`` of it is the message alone, fit for a one-line error)."""

    def __str__(self) -> str:
        return self.strerror if isinstance(self.strerror, str) else super().__str__()


def _write_error(path: Path, exc: OSError, existed: bool) -> OutputWriteError:
    """``exc`` (raised while writing ``path``) as a message that says what is intact."""
    reason = exc.strerror or str(exc)
    kept = f"the earlier {path} is intact (nothing was replaced)" if existed else "no file was written"
    return OutputWriteError(exc.errno, f"cannot write {path}: {reason}; {kept}", str(path))


def _sync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same folder, same extension) to write into; when
    the block ends it is synced to disk and renamed over ``path``, so a kill or a full disk
    at any moment leaves either the old file or the new one, never a part of one.

    Args:
        path: the file to write.

    Yields:
        The temporary file's path (not yet created); the block writes it.

    Raises:
        OutputWriteError: an ``OSError`` while writing, syncing or renaming, as a message
            naming ``path`` and saying the earlier file is intact (or that none was
            written); the temporary file is removed.
    """
    path = Path(path)
    existed = path.exists()
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        yield tmp
        _sync(tmp)
        os.replace(tmp, path)
    except OutputWriteError:
        raise
    except OSError as exc:
        raise _write_error(path, exc, existed) from exc
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def atomic_write(path: str | Path, payload: bytes) -> Path:
    """Write ``payload`` to ``path`` so that a kill at any moment leaves either the old file
    or the new one: a temporary file in the same folder, fsync, rename (see
    :func:`replacing`; a failure is an :class:`OutputWriteError` naming the file)."""
    with replacing(path) as tmp, open(tmp, "xb") as f:
        f.write(payload)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """``text`` written atomically to ``path`` as UTF-8 (see :func:`atomic_write`)."""
    return atomic_write(path, text.encode("utf-8"))


def write_json(path: str | Path, record: Any, sort_keys: bool = True) -> Path:
    """``record`` (made JSON-ready by :func:`clean`) written atomically to ``path``."""
    text = json.dumps(clean(record), indent=1, sort_keys=sort_keys) + "\n"
    return write_text(path, text)


def save_figure(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """A matplotlib figure saved atomically to ``path``, in the format of its extension
    (``format=`` overrides it); ``kwargs`` go to ``Figure.savefig``."""
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".") or None)
    with replacing(path) as tmp:
        fig.savefig(tmp, **kwargs)
    return path


def save_gif(frames: Sequence[Any], path: str | Path, fps: float) -> Path:
    """RGB frames written atomically as a looping GIF (see
    :func:`posture_gym.envs.render.save_gif`)."""
    path = Path(path)
    with replacing(path) as tmp:
        render.save_gif(frames, tmp, fps)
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
