"""Processes that compile side by side compile each kernel once.

A parallel ``posture-gym compile`` runs paths in several processes, and paths share
kernels (every path simulates a push with the env's step; the paper's, the feasible and
the readings' paths share the solver's). Inside :func:`one_compiler_per_kernel`, numba
compiles a kernel of this package (a kernel called from Python, or one it calls) that
is not on disk under a file lock of that kernel and signature: a second process that
needs it meanwhile waits, then loads it from numba's disk cache. Kernels form a call
tree, and a process takes a kernel's lock only while compiling one of its callers, so
the locks are taken in call order and cannot deadlock.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from numba.core import sigutils
from numba.core.dispatcher import Dispatcher

from posture_gym.kernels.codegen import OURS

try:
    import fcntl
except ImportError:  # not POSIX: no locks
    fcntl = None


def cache_folder(kernel: Any) -> Path:
    """Where numba caches ``kernel`` (``NUMBA_CACHE_DIR`` or ``__pycache__`` beside it), made
    if missing: the compile locks and stamps live beside the code they guard, so that
    processes with other caches do not wait for each other; the temporary directory when
    that folder is not to be found or not writable."""
    try:
        folder = Path(kernel._cache._cache_path)
        folder.mkdir(parents=True, exist_ok=True)
        if os.access(folder, os.W_OK):
            return folder
    except (AttributeError, OSError):
        pass
    folder = Path(tempfile.gettempdir()) / f"posture-gym-kernels-{os.getuid()}"
    folder.mkdir(exist_ok=True)
    return folder


@contextlib.contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``path`` (made if missing) inside the block, waiting
    for another process that holds it; the system releases it when a process ends however
    it ends. A no-op without POSIX locks."""
    if fcntl is None:
        yield
        return
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def on_disk(kernel: Any, sig: tuple[Any, ...]) -> bool | None:
    """Whether numba's disk cache holds ``kernel`` for the argument types ``sig`` (its
    index, read without loading anything); None when it cannot tell (the kernel is not
    cached on disk, or numba's internals moved)."""
    try:
        cache = kernel._cache  # numba's FunctionCache
        if not cache._enabled:
            return None
        return cache._index_key(sig, kernel.targetctx.codegen()) in cache._cache_file._load_index()
    except Exception:
        return None


@contextlib.contextmanager
def one_compiler_per_kernel() -> Iterator[None]:
    """Inside, each of this package's kernels compiles under its own file lock (see the
    module's docstring); a no-op without POSIX locks."""
    if fcntl is None:
        yield
        return
    original = Dispatcher.compile

    def compile_once(self: Dispatcher, sig: Any) -> Any:
        func = self.py_func
        if not (func.__module__ or "").startswith(OURS):
            return original(self, sig)
        args, _ = sigutils.normalize_signature(sig)
        args = tuple(args)
        if args in self.overloads or on_disk(self, args):
            return original(self, sig)
        tag = hashlib.sha256(f"{func.__module__}.{func.__qualname__}{args}".encode()).hexdigest()[:20]
        with file_lock(cache_folder(self) / f"posture-gym-{tag}.lock"):  # waits while another compiles it
            return original(self, sig)  # then numba finds it on disk and loads it

    Dispatcher.compile = compile_once
    try:
        yield
    finally:
        Dispatcher.compile = original
