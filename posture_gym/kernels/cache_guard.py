"""The disk cache of the kernels is dropped when any kernel source changes.

numba checks a cached kernel against its own source file only (its modification time
and size). A kernel that calls or inlines a helper of another file keeps the machine
code of the old helper after that file changes: a developer who edits
``dynamics.py`` and keeps ``__pycache__`` runs the old dynamics inside the kernels of
``integrators.py`` or ``task.py``, and tests pass or fail against code that is gone
(numba issue #6845 and its kin). An install does not meet it (every file changes
together), a developer's checkout does.

:func:`guard_cache` runs when :mod:`posture_gym.kernels` is imported, before any kernel
can load from the cache: it compares a hash of every kernel source (and numba's version)
with the one recorded beside the cache, and on a difference deletes the cached kernels
of this package (numba's ``*.nbi`` index and ``*.nbc`` data files of the kernel
modules), then records the new hash; the next call of each kernel compiles it again
(``posture-gym compile`` does all of them ahead). It holds a file lock while it does, so
that processes starting together (pytest's workers, ``posture-gym compile``'s helpers)
purge once, and it leaves every other file alone.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
from numba import njit

from posture_gym.kernels.shared_compile import cache_folder, file_lock

KEY_FILE = "posture-gym-kernel-sources.key"
"""The file beside the cache that records the hash of the kernel sources it was built from."""

CACHE_SUFFIXES = (".nbi", ".nbc")


@njit(cache=True)
def _probe() -> int:  # never called: its dispatcher tells where numba caches this folder's kernels
    return 0


def sources_key(folder: Path | None = None) -> str:
    """A hash of every ``*.py`` of the kernels' package (``folder``) and numba's version."""
    folder = Path(__file__).parent if folder is None else folder
    digest = hashlib.sha256(numba.__version__.encode())
    for source in sorted(folder.glob("*.py")):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    return digest.hexdigest()[:16]


def kernel_cache_files(cache: Path, modules: set[str]) -> list[Path]:
    """numba's cache files in ``cache`` of kernels defined in ``modules`` (file stems):
    ``<module>.<function>-<line>.py<version>[.<n>].nbi|nbc``."""
    return [
        path
        for path in cache.iterdir()
        if path.suffix in CACHE_SUFFIXES and path.name.split(".", 1)[0] in modules
    ]


def guard_cache(cache: Path, key: str, modules: set[str]) -> bool:
    """Delete the cached kernels of ``modules`` in ``cache`` unless the recorded key is
    ``key``, then record it; True if it deleted (or found nothing recorded). A cache that
    cannot be read or written is left as it is."""
    record = cache / KEY_FILE
    try:
        if record.exists() and record.read_text().strip() == key:
            return False
        with file_lock(cache / "posture-gym-cache-guard.lock"):
            if record.exists() and record.read_text().strip() == key:
                return False  # another process purged while this one waited
            for path in kernel_cache_files(cache, modules):
                path.unlink(missing_ok=True)
            partial = record.with_suffix(f".{os.getpid()}.tmp")
            partial.write_text(key + "\n")
            os.replace(partial, record)
        return True
    except OSError:
        return False


def guard() -> bool:
    """:func:`guard_cache` for this package's kernels, where numba caches them."""
    folder = Path(__file__).parent
    modules = {source.stem for source in folder.glob("*.py")}
    return guard_cache(cache_folder(_probe), sources_key(folder), modules)
