"""An output folder: made when a command needs it, and held by one posture-gym process at a
time while it writes there."""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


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


LOCK_NAME = ".posture-gym.lock"
"""The file in an output folder that a writing posture-gym process holds locked."""


def _holder(fd: int) -> str:
    """``pid N: COMMAND`` of the process holding the lock file ``fd``, as it wrote them."""
    for _ in range(20):  # the holder writes them just after it locks: a moment's wait
        text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
        pid, _, command = text.partition("\n")
        if pid.strip():
            return f"pid {pid.strip()}: {command.strip() or 'unknown command'}"
        time.sleep(0.01)
    return "pid unknown"


@contextmanager
def output_lock(folder: str | Path, command: str = "") -> Iterator[Path]:
    """Hold ``FOLDER/.posture-gym.lock`` (``flock``, exclusive) while the block writes into
    ``folder``: a second posture-gym process writing into the same folder is refused rather
    than overwrite the first's files. The OS drops the lock when its process ends, so a
    killed run leaves no stale lock; the file is removed when the block ends, and so are the
    folders made for it if nothing was written into them.

    Args:
        folder: the output folder (made if needed, as the command would).
        command: the holder's command line, written into the lock file for the refusal's
            message.

    Yields:
        The folder.

    Raises:
        ValueError: another process holds the lock (the message names its pid and command),
            or ``folder`` is a file or cannot be made.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"the output folder (--out) {str(folder)!r} is a file, not a directory")
    made = [p for p in (folder, *folder.parents) if not p.exists()]
    lock = folder / LOCK_NAME
    fd, locked = -1, False
    try:
        output_dir(folder)
        while not locked:
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise ValueError(
                    f"cannot lock the output folder (--out) {str(folder)!r}: {exc.strerror or exc}"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:  # the file is the holder's: read it, leave it
                holder = _holder(fd)
                raise ValueError(
                    f"{folder} is in use by another posture-gym process ({holder}); wait for it or "
                    "choose another --out"
                ) from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(lock))
            except FileNotFoundError:
                same = False
            if same:
                locked = True
            else:  # its holder removed it as we opened it: lock the new one
                os.close(fd)
                fd = -1
        with contextlib.suppress(OSError):  # for the message only (a full disk still locks)
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n{' '.join(command.split())}\n".encode(), 0)
        yield folder
    finally:
        if locked:
            with contextlib.suppress(OSError):
                lock.unlink()  # removed while held, then released: no one locks a stale file
        if fd >= 0:
            os.close(fd)
        for path in made:  # deepest first; stops at the first one something was written into
            try:
                path.rmdir()
            except OSError:
                break
