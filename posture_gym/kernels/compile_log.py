"""What the kernels compile, and one line that says so the first time a process compiles.

numba compiles a kernel the first time it is called with new argument types, and keeps
the machine code on disk (``cache=True``), so a fresh install pays each compilation
once. :class:`CompileLog` listens to numba's ``numba:compile`` event (numba's Event API,
which fires for real compilations only, not for loads from the disk cache) and records
each top-level compilation: the kernel called from Python, with the time of everything
it compiled beneath it.

The first compilation of a process writes one line to ``stderr`` as it starts: that
kernels compile for their first use, once, and how to do it ahead; every compilation of
a second or more then writes one line with its time. So a first call that takes
seconds says why, as it starts (the single env does not wait at all:
:mod:`posture_gym.kernels.first_use`); ``posture-gym compile`` compiles every kernel
ahead of use instead. Set ``POSTURE_GYM_COMPILE_NOTICE=0``
to silence the lines.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TextIO

from numba.core import event

from posture_gym.kernels.codegen import is_ours  # first: its listener before this one

NOTICE_VARIABLE = "POSTURE_GYM_COMPILE_NOTICE"
SLOW_SECONDS = 1.0
"""A later compilation at least this long says so too."""


@dataclass(frozen=True)
class Compilation:
    """One top-level compilation: the kernel's qualified name and its wall time (s),
    including the helpers it compiled."""

    kernel: str
    seconds: float


class CompileLog(event.Listener):
    """Records top-level numba compilations and prints the process's first one.

    Compilation holds numba's global compiler lock, so the nesting depth is one counter;
    the lock makes the start and end of one compilation come from one thread.
    """

    def __init__(self, stream: TextIO | None = None) -> None:
        self.records: list[Compilation] = []
        self._stream = stream
        self._depth = 0
        self._start = 0.0
        self._told = False  # the process's first compilation has been announced
        self._muted = 0
        self._lock = threading.Lock()

    def on_start(self, ev: event.Event) -> None:
        if self._depth == 0:
            self._start = time.perf_counter()
            if not self._told and is_ours(ev) and self._notice_on():
                self._told = True
                self._write(
                    "posture-gym: compiling kernels for their first use (once per install, then "
                    "cached on disk; `posture-gym compile` compiles them all ahead)\n"
                )
        self._depth += 1

    def on_end(self, ev: event.Event) -> None:
        self._depth -= 1
        if self._depth or not is_ours(ev):
            return
        func = ev.data["dispatcher"].py_func
        record = Compilation(f"{func.__module__}.{func.__qualname__}", time.perf_counter() - self._start)
        with self._lock:
            self.records.append(record)
        if record.seconds >= SLOW_SECONDS and self._notice_on():
            self._write(f"posture-gym: compiled {func.__qualname__} in {record.seconds:.1f} s\n")

    @contextlib.contextmanager
    def muted(self) -> Iterator[None]:
        """No lines while inside (compilations are still recorded): for a command that
        reports its compilations itself."""
        self._muted += 1
        try:
            yield
        finally:
            self._muted -= 1

    def _notice_on(self) -> bool:
        return not self._muted and os.environ.get(NOTICE_VARIABLE, "1") != "0"

    def notice(self, line: str) -> None:
        """Write ``line`` (one whole line) unless the notices are off or muted."""
        if self._notice_on():
            self._write(line)

    def _write(self, line: str) -> None:
        """One whole line in one write, so that other output (a progress bar, a second
        process on the same terminal) cannot land inside it."""
        stream = self._stream or sys.stderr
        stream.write(line)
        stream.flush()

    def since(self, mark: int) -> list[Compilation]:
        """The compilations recorded after the first ``mark`` (``mark = len(log.records)``)."""
        with self._lock:
            return self.records[mark:]


LOG = CompileLog()
"""The process's log, listening from the first import of :mod:`posture_gym.kernels`."""

event.register("numba:compile", LOG)
