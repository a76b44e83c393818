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
