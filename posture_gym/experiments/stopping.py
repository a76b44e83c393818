"""Whether the work running here was told to stop: work beside its caller
(:mod:`posture_gym.experiments.beside`) checks between its steps, at every write
(:func:`~posture_gym.experiments.outputs.replacing`) and at every generation of an
optimizer it runs (:func:`~posture_gym.experiments.optimize.run_to_budget`), so a caller
that fails or is interrupted waits for it a moment, not for the rest of its work. The
caller checks at the same places whether the work beside it failed, so that a failing
step ends the run at once rather than after the caller's own work."""

from __future__ import annotations

import contextvars
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_STOPPING: contextvars.ContextVar[tuple[threading.Event, ...]] = contextvars.ContextVar(
    "posture_gym_stopping", default=()
)
"""The events that tell the work of this context to stop (none outside work beside a
caller or a caller of such work)."""


class Stopped(Exception):
    """Work beside its caller was told to stop (the caller failed or was interrupted)."""


def stop_on(event: threading.Event) -> None:
    """In the current context, make :func:`check_stopping` raise :class:`Stopped` once
    ``event`` is set (besides the events it already stops on)."""
    _STOPPING.set((*_STOPPING.get(), event))


@contextmanager
def stopping_on(event: threading.Event) -> Iterator[None]:
    """:func:`stop_on` for the duration of the block only."""
    token = _STOPPING.set((*_STOPPING.get(), event))
    try:
        yield
    finally:
        _STOPPING.reset(token)


def check_stopping() -> None:
    """Raise :class:`Stopped` if this is work that was told to stop."""
    if any(event.is_set() for event in _STOPPING.get()):
        raise Stopped("stopped: the work beside it ended first")
