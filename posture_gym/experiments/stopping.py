"""Whether the work running here was told to stop: work beside its caller
(:mod:`posture_gym.experiments.beside`) checks between its steps, at every write
(:func:`~posture_gym.experiments.outputs.replacing`) and at every generation of an
optimizer it runs (:func:`~posture_gym.experiments.optimize.run_to_budget`), so a caller
that fails or is interrupted waits for it a moment, not for the rest of its work."""

from __future__ import annotations

import contextvars
import threading

_STOPPING: contextvars.ContextVar[threading.Event | None] = contextvars.ContextVar(
    "posture_gym_stopping", default=None
)
"""The event that tells the work of this context to stop (none outside work beside a caller)."""


class Stopped(Exception):
    """Work beside its caller was told to stop (the caller failed or was interrupted)."""


def stop_on(event: threading.Event) -> None:
    """In the current context, make :func:`check_stopping` raise :class:`Stopped` once
    ``event`` is set."""
    _STOPPING.set(event)


def check_stopping() -> None:
    """Raise :class:`Stopped` if this is work that was told to stop."""
    event = _STOPPING.get()
    if event is not None and event.is_set():
        raise Stopped("stopped: the work it was beside ended first")
