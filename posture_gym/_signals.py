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
    """Within the block, Ctrl-C and SIGTERM wait: as the block ends, each that came is
    handled as it would have been (``KeyboardInterrupt`` from Python's or
    :class:`TermAsInterrupt`'s handler, nothing if it was ignored, the end of the process
    for a default SIGTERM). For what an interrupt must not cut in half, such as a Dask
    cluster starting up (cut there, its atexit hook and its workers print tracebacks as the
    process exits) or an output set's renames. In the main thread only; elsewhere the block
    runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append(signum)

    previous = _install(dict.fromkeys((signal.SIGINT, signal.SIGTERM), hold))
    try:
        yield
    finally:
        _install(previous)
    for signum in dict.fromkeys(pending):  # each signal once, in the order they came
        handler = previous[signal.Signals(signum)]
        if handler == signal.SIG_IGN:
            continue
        if callable(handler):
            handler(signum, None)  # TermAsInterrupt's or Python's raise KeyboardInterrupt
        else:  # the default disposition (SIGTERM's ends the process), or a C handler
            signal.raise_signal(signum)


def _install(handlers: dict[signal.Signals, Any]) -> dict[signal.Signals, Any]:
    """Install ``handlers`` with their signals blocked meanwhile (none lands between two of
    them); return the handlers they replace."""
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, handlers)
    try:
        return {s: signal.signal(s, handler) for s, handler in handlers.items()}
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
