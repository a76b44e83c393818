"""A kernel's first use on an empty cache: run interpreted while it compiles in the background.

numba compiles a kernel at its first call, and the single env's step kernel takes about
ten seconds to compile, so a first ``gym.make("FourLinkImpulse-v0")``, ``reset`` and
``step`` on a fresh install would wait that long. A :class:`FirstUse` kernel looks in
numba's disk cache at its first call instead. On a hit it is the compiled kernel. On a
miss it starts one background process that compiles the path's kernels into the cache
(``posture-gym compile <path>``, on the machine's other core) and, until that process
ends, runs the kernel's own Python source: the same code, with every kernel it calls
interpreted too (:func:`interpreted`). The kernels are compiled without ``fastmath``, so
the interpreted and the compiled runs do the same IEEE operations in the same order and
give bit-identical results (the tests hold them so); interpreted, an env step takes
about 0.3 ms instead of 13 us. When the process has ended, the next call loads
the compiled kernel from the cache.

Set ``POSTURE_GYM_BACKGROUND_COMPILE=0`` to compile in the calling process instead (the
behaviour of plain numba: the first call waits for its compilation).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import subprocess
import sys
import types
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from numba.core.registry import CPUDispatcher

from posture_gym.kernels.compile_log import LOG
from posture_gym.kernels.shared_compile import on_disk

BACKGROUND_VARIABLE = "POSTURE_GYM_BACKGROUND_COMPILE"
"""Set to ``0`` to turn background compilation off."""

_INTERPRETED: dict[Any, Callable[..., Any]] = {}


def interpreted(kernel: Any) -> Callable[..., Any]:
    """The Python function behind a numba kernel, whose calls of other kernels call their
    Python functions too (numba's ``prange`` is ``range`` outside numba)."""
    if not isinstance(kernel, CPUDispatcher):
        return kernel
    if kernel not in _INTERPRETED:
        func = kernel.py_func
        scope = dict(func.__globals__)
        _INTERPRETED[kernel] = types.FunctionType(
            func.__code__, scope, func.__name__, func.__defaults__, func.__closure__
        )
        for name, value in func.__globals__.items():
            if isinstance(value, CPUDispatcher):
                scope[name] = interpreted(value)
    return _INTERPRETED[kernel]


def signature(kernel: Any, args: tuple[Any, ...]) -> tuple[Any, ...]:
    """The numba types of a call's arguments (what numba compiles a kernel for)."""
    return tuple(kernel.typeof_pyval(a) for a in args)


def cached(kernel: Any, args: tuple[Any, ...]) -> bool:
    """Whether numba has ``kernel`` for the types of ``args`` in memory or in its disk cache
    (True too when it cannot tell: the call then compiles as numba's calls do)."""
    try:
        sig = signature(kernel, args)
    except Exception:  # numba cannot type them: its call will say so
        return True
    return sig in kernel.overloads or on_disk(kernel, sig) is not False


class BackgroundCompile:
    """The ``posture-gym compile <path>`` process of this process.

    Started at most twice (a second time if the first died, killed or out of memory; then
    the kernels compile in the calling process). A process forked from this one (a
    Gymnasium ``AsyncVectorEnv`` worker) does not inherit it: it starts its own, which
    waits for the compile lock and loads what the first compiled. The process is left to
    finish when this one exits, so that the next run starts compiled.
    """

    ATTEMPTS = 2

    def __init__(self, path: str) -> None:
        self.path = path
        self._process: subprocess.Popen[bytes] | None = None
        self._pid = os.getpid()  # the process that started it
        self._attempts = 0
        self._told = False  # the notice is written (a forked child inherits that it was)

    def _mine(self) -> subprocess.Popen[bytes] | None:
        if self._pid != os.getpid():  # forked: the parent's child is not ours to wait for
            self._process, self._pid, self._attempts = None, os.getpid(), 0
        return self._process

    def start(self) -> bool:
        """Start the process unless it runs or has been started :attr:`ATTEMPTS` times;
        whether it runs now."""
        if self.running:
            return True
        if self._attempts >= self.ATTEMPTS or (self._attempts and self._process.returncode == 0):
            return False
        if not self._told:
            self._told = True
            LOG.notice(
                f"posture-gym: compiling the {self.path} kernels in the background (once per "
                "install, about 15 s); until then they run interpreted, with the same results, slower\n"
            )
        env = dict(os.environ, **{BACKGROUND_VARIABLE: "0"})
        self._process = subprocess.Popen(
            self.command(),
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self._attempts += 1
        _LEFT_RUNNING.append(self._process)
        return True

    def command(self) -> list[str]:
        """The process's command line."""
        return [sys.executable, "-m", "posture_gym", "compile", self.path, "--quiet", "--jobs", "1"]

    @property
    def started(self) -> bool:
        """Whether this process has started it."""
        return self._mine() is not None

    @property
    def running(self) -> bool:
        """Whether it has started and not yet ended."""
        process = self._mine()
        return process is not None and process.poll() is None

    @property
    def failed(self) -> bool:
        """Whether it ended without success (killed, or an error)."""
        process = self._mine()
        return process is not None and process.poll() not in (None, 0)

    def wait(self, timeout: float | None = None) -> int | None:
        """Wait for it (if started) to end; its exit status, None if not started."""
        process = self._mine()
        return None if process is None else process.wait(timeout)


_LEFT_RUNNING: list[subprocess.Popen[bytes]] = []


@atexit.register
def _leave_running() -> None:
    """A compilation still running when this process exits goes on (the next run starts
    compiled): no ``ResourceWarning`` for it."""
    for process in _LEFT_RUNNING:
        if process.poll() is None:
            process._child_created = False  # subprocess's own flag: not ours to reap


_BACKGROUND: dict[str, BackgroundCompile] = {}


def background(path: str) -> BackgroundCompile:
    """The process's background compilation of ``path`` (one per path)."""
    return _BACKGROUND.setdefault(path, BackgroundCompile(path))


class FirstUse:
    """A kernel called from Python that, on an empty cache, runs interpreted while the
    kernels of ``path`` (a ``posture-gym compile`` path) compile in the background.

    Args:
        kernel: the numba kernel.
        path: the ``posture-gym compile`` path that compiles it.
    """

    def __init__(self, kernel: Any, path: str) -> None:
        self.kernel = kernel
        self.path = path
        self._compiled = False  # calls go to the compiled kernel from now on

    @property
    def compiled(self) -> bool:
        """Whether calls go to the compiled kernel (from the first call after its
        compilation; until the first call, False)."""
        return self._compiled

    def __call__(self, *args: Any) -> Any:
        if self._compiled:
            return self.kernel(*args)
        job = background(self.path)
        if job.running and _small(args):
            return self._interpreted(job, args)
        if (
            (job.failed or not job.started)
            and _background_on()
            and _small(args)
            and not cached(self.kernel, args)
        ):
            if job.start():  # the first time, or again after a failed attempt
                return self._interpreted(job, args)
        self._compiled = True
        return self.kernel(*args)

    def _interpreted(self, job: BackgroundCompile, args: tuple[Any, ...]) -> Any:
        """The interpreted call, with numba's semantics where Python's differ: numpy's
        scalar warnings off (``error_model="numpy"``: x / 0 is inf, quietly), and where
        Python raises instead of giving inf or NaN (``math.sqrt`` of a negative number,
        a Python float divided by zero: a blown-up simulation), the compiled kernel,
        waiting for the background compilation. The kernels wrapped so write only their
        output arrays, so the compiled call redoes the whole call."""
        try:
            with np.errstate(all="ignore"):
                return interpreted(self.kernel)(*args)
        except (ArithmeticError, ValueError):
            job.wait()
            self._compiled = True
            return self.kernel(*args)


_IN_PROCESS = [0]  # depth of in_process() blocks


@contextlib.contextmanager
def in_process() -> Iterator[None]:
    """Inside, a kernel missing from the cache compiles in this process (``posture-gym
    compile`` compiles so)."""
    _IN_PROCESS[0] += 1
    try:
        yield
    finally:
        _IN_PROCESS[0] -= 1


INTERPRETED_ROWS = 1024
"""A call on more rows (robots, states) than this compiles in the calling process rather
than run interpreted (about 0.3 ms a robot's step): a batch of thousands is no first
look at an env."""


def _small(args: tuple[Any, ...]) -> bool:
    """Whether the call's first array has at most :data:`INTERPRETED_ROWS` rows."""
    first = next((a for a in args if isinstance(a, np.ndarray)), None)
    return first is None or first.ndim == 0 or len(first) <= INTERPRETED_ROWS


def _background_on() -> bool:
    return not _IN_PROCESS[0] and os.environ.get(BACKGROUND_VARIABLE, "1") != "0"
