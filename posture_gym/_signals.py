"""SIGTERM handled as Ctrl-C, so that a terminated command ends as an interrupted one does.

Without it, ``kill PID`` (or a batch system's time limit) ends a command at once: the Dask
cluster it started is never closed (multiprocessing then warns of leaked semaphores) and
no "interrupted" line is printed. Within :class:`TermAsInterrupt`, SIGTERM raises
``KeyboardInterrupt`` instead, which every command already turns into a clean stop with
its checkpoints kept.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any


class TermAsInterrupt:
    """Within the block, SIGTERM raises ``KeyboardInterrupt`` as Ctrl-C does (in the main
    thread only; elsewhere it does nothing). ``signum`` says which signal it was."""

    def __init__(self) -> None:
        self.signum = signal.SIGINT
        self._previous: Any = None

    def _raise(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signal.Signals(signum)
        raise KeyboardInterrupt

    def __enter__(self) -> TermAsInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._raise)
        return self

    def restore(self) -> None:
        """Put the earlier SIGTERM handler back (once)."""
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)
            self._previous = None

    def __exit__(self, *exc: Any) -> None:
        self.restore()


@contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Within the block, Ctrl-C and SIGTERM wait: they are raised (``KeyboardInterrupt``) as
    the block ends. For what an interrupt must not cut in half, such as a Dask cluster
    starting up (cut there, its atexit hook and its workers print tracebacks as the
    process exits). In the main thread only; elsewhere the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append(signum)

    previous = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if pending:
        handler = previous[signal.Signals(pending[0])]
        if callable(handler):
            handler(pending[0], None)  # TermAsInterrupt's, or Python's default for Ctrl-C
        raise KeyboardInterrupt
