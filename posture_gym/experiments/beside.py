"""Work in a thread beside the caller's, stopped within one of its steps if the caller fails.

A reproduction has work that needs none of what it does next: the readings of the
paper's open details need no optimization, the model's figures no MuJoCo validation. The
compiled kernels release the GIL (so do MuJoCo's steps), so such work runs on the core
the caller leaves idle::

    >>> with beside([lambda: 1 + 1, lambda: 2 * 3]) as work:  # doctest: +SKIP
    ...     other_work()
    ...     results = work.result()  # [2, 6]

The steps run one after the other, in a copy of the caller's context, so their writes
join the caller's :func:`~posture_gym.experiments.outputs.output_set`. If the block
raises (an error, a Ctrl-C), the work is told to stop (:mod:`posture_gym.experiments.stopping`):
it ends at its next check, between steps, at a write or at an optimizer's next
generation (raising :class:`~posture_gym.experiments.stopping.Stopped`), and is waited for,
so none of its files outlives the block's outputs; then the block's exception goes on.
If a step fails, the block is told to stop the same way: it ends at its next check with
that step's error, not after the rest of its own work.
"""

from __future__ import annotations

import contextvars
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, wait
from contextlib import contextmanager
from typing import Any

from posture_gym.experiments.stopping import Stopped, check_stopping, stop_on, stopping_on


@contextmanager
def beside(steps: Sequence[Callable[[], Any]]) -> Iterator[Steps]:
    """Run ``steps`` in a thread while the block runs.

    Args:
        steps: callables without arguments, run in order; between two, a stop asked for
            ends the work.

    Yields:
        The steps' work: ``result()`` gives their results in order or re-raises a step's
        error; a failure the block never asked ``result()`` about is raised as it ends.
    """
    stop, failed = threading.Event(), threading.Event()
    context = contextvars.copy_context()
    context.run(stop_on, stop)

    def work() -> list[Any]:
        results = []
        try:
            for step in steps:
                check_stopping()
                results.append(step())
        except Stopped:
            raise
        except BaseException:
            failed.set()  # the block stops at its next check
            raise
        return results

    executor = ThreadPoolExecutor(1, thread_name_prefix="posture-gym-beside")
    future = executor.submit(context.run, work)
    executor.shutdown(wait=False)
    steps_work = Steps(future)
    try:
        with stopping_on(failed):
            yield steps_work
    except BaseException as error:
        stop.set()
        wait([future])
        if isinstance(error, Stopped) and failed.is_set():
            raise future.exception() from None  # the step's error, not the stop it caused
        raise
    wait([future])  # the block's end is the work's: nothing runs on past it
    if not steps_work.retrieved and future.exception() is not None:
        raise future.exception()  # a failure the block never asked about is not lost


class Steps:
    """The work of :func:`beside`: its steps' results (a future's ``result`` and ``done``)."""

    def __init__(self, future: Future[list[Any]]) -> None:
        self._future, self.retrieved = future, False

    def result(self, timeout: float | None = None) -> list[Any]:
        """The steps' results in order, waiting up to ``timeout`` seconds (None: until they
        end); re-raises a step's error."""
        self.retrieved = True
        return self._future.result(timeout)

    def done(self) -> bool:
        """Whether the steps have ended (finished or failed)."""
        return self._future.done()
