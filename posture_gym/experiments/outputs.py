"""Where an experiment writes: its output folder and its lock, atomic files (text, JSON,
figures, GIFs), JSON-ready values, versions."""

from __future__ import annotations

import contextlib
import contextvars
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

from posture_gym._deprecation import moved_names
from posture_gym._signals import interrupts_deferred
from posture_gym._version import __version__
from posture_gym.envs import render
from posture_gym.experiments import folders
from posture_gym.experiments.stopping import check_stopping

__getattr__ = moved_names(__name__, folders, ("output_dir", "output_lock", "LOCK_NAME"))


def listed(what: str, value: Any) -> tuple[Any, ...]:
    """A sequence of names or paths as a tuple; one (a string or a path) is a tuple of one,
    not its characters."""
    if isinstance(value, (str, Path)):
        return (value,)
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{what} must be a list, got {value!r}")
    return tuple(value)


class OutputWriteError(OSError):
    """An output file that could not be written: the message names the file and says what
    was left in its place (``str`` of it is the message alone, fit for a one-line error)."""

    def __str__(self) -> str:
        return self.strerror if isinstance(self.strerror, str) else super().__str__()


def _write_error(path: Path, exc: OSError, existed: bool, in_set: bool = False) -> OutputWriteError:
    """``exc`` (raised while writing ``path``) as a message that says what is intact."""
    reason = exc.strerror or str(exc)
    if in_set and existed:
        kept = f"the earlier outputs in {path.parent} are intact (none was replaced)"
    elif in_set:
        kept = "none of this run's outputs was written"
    elif existed:
        kept = f"the earlier {path} is intact (nothing was replaced)"
    else:
        kept = "no file was written"
    return OutputWriteError(exc.errno, f"cannot write {path}: {reason}; {kept}", str(path))


def _sync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


_PENDING: contextvars.ContextVar[list[tuple[Path, Path]] | None] = contextvars.ContextVar(
    "posture_gym_pending_outputs", default=None
)
"""The (temporary file, destination) pairs of the :func:`output_set` being written, if any."""

_REPLACING: contextvars.ContextVar[list[tuple[Path, tuple[str, ...]]] | None] = contextvars.ContextVar(
    "posture_gym_replaced_outputs", default=None
)
"""The folders (resolved) of the current output set, each with the patterns of the earlier
run's files it replaces (a nested set adds its own)."""


def _replaced(folder: Path, written: set[Path]) -> set[Path]:
    """The earlier run's files directly in ``folder`` that the current set replaces without
    writing them (``written``: resolved destinations)."""
    folder = folder.resolve()
    stale: set[Path] = set()
    for where, patterns in _REPLACING.get() or []:
        if where != folder:
            continue
        for pattern in patterns:
            for path in folder.glob(pattern):
                path = path.resolve()
                if path.parent == folder and path.is_file() and path not in written:  # not ../ or **/
                    stale.add(path)
    return stale


def _discard(pending: list[tuple[Path, Path]]) -> None:
    for tmp, _ in pending:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


@contextmanager
def output_set(folder: str | Path | None = None, replaces: Sequence[str] = ()) -> Iterator[None]:
    """Make the files written inside the block replace their earlier versions together.

    Every :func:`replacing` write (so :func:`write_text`, :func:`write_json`,
    :func:`save_figure`, :func:`save_gif`, :func:`atomic_write`) inside the block goes to
    its temporary file and is synced; only when the block ends without an exception are
    they renamed over their destinations, one after the other (renames need no disk space).
    On an exception (a full disk, a figure that cannot be drawn, a Ctrl-C) none is renamed
    and the temporary files go (a Ctrl-C among the renames is raised after the last), so a
    run's earlier tables, figures and record stay as one consistent set instead of new
    tables beside old figures. A nested block is part of the outer one (its folder and
    patterns too). A file read back inside the block is its earlier version.

    Args:
        folder: the run's output folder, with ``replaces``.
        replaces: glob patterns of the files a run of this kind writes directly in
            ``folder`` (a pattern reaching elsewhere, ``../x`` or ``**/x``, removes nothing there):
            once the set is in place, those the set did not write are an earlier run's
            (a feasible table beside a run without the feasible experiment, the GIF of a
            controller no longer picked) and are removed, so the folder holds one run.

    Raises:
        OutputWriteError: a rename that failed at the end (the files renamed before it are
            the new ones; the message names the file).
    """
    entry = None if folder is None else (Path(folder).resolve(), tuple(replaces))
    if _PENDING.get() is not None:  # nested: part of the outer set, its folder registered with it
        if entry is not None:
            _REPLACING.get().append(entry)
        yield
        return
    pending: list[tuple[Path, Path]] = []
    token = _PENDING.set(pending)
    where = _REPLACING.set([] if entry is None else [entry])
    renamed = 0
    try:
        yield
        written = {path.resolve() for _, path in pending}
        stale = {p for folder_, _ in _REPLACING.get() for p in _replaced(folder_, written)}
        with interrupts_deferred():  # a Ctrl-C among the renames waits for the last: the whole set
            for tmp, path in pending:
                try:
                    os.replace(tmp, path)
                except OSError as exc:
                    done = f"{renamed} of the {len(pending)} files were replaced before it"
                    done = done if renamed else "none was replaced"
                    raise OutputWriteError(
                        exc.errno, f"cannot write {path}: {exc.strerror or exc}; {done}", str(path)
                    ) from exc
                renamed += 1
            for path in stale:
                with contextlib.suppress(OSError):
                    path.unlink()
    except BaseException:  # the block's, a failed rename's, or a Ctrl-C before the renames
        _discard(pending[renamed:])
        raise
    finally:
        _PENDING.reset(token)
        _REPLACING.reset(where)


def staged(path: str | Path) -> Path:
    """Where the newest content of ``path`` is: its temporary file while an
    :func:`output_set` holds its write, else ``path`` itself (a page that shows a run's
    files, written inside the set, reads them from here)."""
    path = Path(path)
    for tmp, dest in reversed(_PENDING.get() or []):
        if dest == path or dest.resolve() == path.resolve():
            return tmp
    return path


def staged_files(folder: str | Path) -> list[Path]:
    """The files in ``folder`` (not its subfolders) as they will be when the current
    :func:`output_set` ends: those on disk and those it is writing (by their final paths),
    without the earlier run's that it replaces."""
    folder = Path(folder)
    pending = {dest for _, dest in _PENDING.get() or [] if dest.resolve().parent == folder.resolve()}
    gone = _replaced(folder, {p.resolve() for p in pending})
    on_disk = {p for p in folder.iterdir() if p.is_file() and p.resolve() not in gone}
    return sorted(on_disk | pending)


def written_files(folder: str | Path) -> list[Path] | None:
    """The files the current :func:`output_set` writes directly in ``folder`` (by their
    final paths), or None outside a set: what a page of this run's outputs shows."""
    pending = _PENDING.get()
    if pending is None:
        return None
    folder = Path(folder).resolve()
    return sorted({dest for _, dest in pending if dest.resolve().parent == folder})


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same folder, same extension) to write into; when
    the block ends it is synced to disk and renamed over ``path``, so a kill or a full disk
    at any moment leaves either the old file or the new one, never a part of one. Inside an
    :func:`output_set` the rename waits for the set's end.

    Args:
        path: the file to write.

    Yields:
        The temporary file's path (not yet created); the block writes it.

    Raises:
        OutputWriteError: an ``OSError`` while writing, syncing or renaming, as a message
            naming ``path`` and saying the earlier file (or, in a set, the earlier outputs)
            is intact, or that none was written; the temporary file is removed.
    """
    check_stopping()
    path = Path(path)
    existed = path.exists()
    pending = _PENDING.get()
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")
    kept = False
    try:
        yield tmp
        _sync(tmp)
        check_stopping()  # work told to stop while it wrote this: the file goes, not into the set
        if pending is None:
            os.replace(tmp, path)
        else:
            pending.append((tmp, path))
            kept = True
    except OutputWriteError:
        raise
    except OSError as exc:
        raise _write_error(path, exc, existed, pending is not None) from exc
    finally:
        if not kept:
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
        double = value.dtype.kind == "f" and value.dtype.itemsize <= 8  # a longdouble lists as itself
        if value.dtype.kind in "iub" or (double and np.isfinite(value).all()):
            return value.tolist()  # Python ints, bools and finite floats already
        if double:
            held = value.astype(object)
            held[~np.isfinite(value)] = None
            return held.tolist()
        return clean(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
