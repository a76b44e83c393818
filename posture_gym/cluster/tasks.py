"""Whole tasks on a Dask cluster, gathered as they finish, with a progress bar."""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from tqdm import tqdm

WORKERLESS_DEADLINE_S = 30.0
"""How long tasks may wait on a cluster that has lost all its workers before the run
ends with a message (the workers of a remote cluster died, or were never restarted)."""

POLL_S = 1.0
"""How often the wait for tasks looks at the cluster's workers."""


def run_tasks(
    client: Any,
    tasks: Mapping[str, tuple[Callable[..., Any], ...]],
    desc: str = "tasks",
    quiet: bool = False,
    workerless_deadline: float = WORKERLESS_DEADLINE_S,
) -> Iterator[tuple[str, Any]]:
    """Submit ``{key: (function, *args)}`` and yield ``(key, result)`` as each finishes.

    A task's exception is raised here (after the others are cancelled). A task whose
    worker dies is recomputed by the scheduler on another worker; one that keeps killing
    its workers (Dask's ``KilledWorker``: out of memory, or killed by hand, more often than
    the scheduler allows) ends the run with a ``ConnectionError`` naming it, as does a
    cluster with no worker left for ``workerless_deadline`` seconds. What was yielded
    before is the caller's to keep (the experiments checkpoint each result), so
    ``--resume`` continues from there.
    """
    from distributed import as_completed

    futures = {
        client.submit(fn, *args, key=f"{key}-{os.urandom(4).hex()}", pure=False): key
        for key, (fn, *args) in tasks.items()
    }
    if not futures:
        return
    finished, ready = 0, as_completed(futures, loop=client.loop)
    quiet_scheduler = _QuietKilledWorker()
    logging.getLogger("distributed.scheduler").addFilter(quiet_scheduler)
    bar = tqdm(total=len(futures), unit="task", desc=desc, disable=quiet, file=sys.stderr)
    workerless_since: float | None = None
    looked = time.monotonic()
    try:
        while not ready.is_empty():
            if not ready.has_ready():
                time.sleep(0.02)
                if time.monotonic() - looked >= POLL_S:
                    looked = time.monotonic()
                    workerless_since = _check_workers(
                        client, workerless_since, workerless_deadline, finished, futures
                    )
                continue
            workerless_since = None
            for future in ready.next_batch(block=False):
                result = _result(future, futures[future], finished)
                finished += 1
                bar.update(1)
                yield futures[future], result
    finally:
        bar.close()
        for future in futures:
            future.cancel()
        logging.getLogger("distributed.scheduler").removeFilter(quiet_scheduler)


def _kept(finished: int) -> str:
    """What of the run is kept, in words."""
    if finished == 0:
        return "no task had finished"
    if finished == 1:
        return "the 1 task finished before it is kept"
    return f"the {finished} tasks finished before it are kept"


class _QuietKilledWorker(logging.Filter):
    """Drops a local scheduler's own ``Task ... marked as failed because N workers died``
    error line, which a hostile review saw printed above the run's one line (that line
    names the task and what is kept)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "marked as failed because" not in record.getMessage()


def _result(future: Any, key: str, finished: int) -> Any:
    """A finished task's result; a task that kept killing its workers is a ConnectionError."""
    from distributed.scheduler import KilledWorker

    try:
        return future.result()
    except KilledWorker:
        raise ConnectionError(
            f"task {key} killed its Dask worker more often than the scheduler allows (out of "
            f"memory, or the worker was killed); {_kept(finished)}: fix the cause and run again with --resume"
        ) from None


def _check_workers(
    client: Any, since: float | None, deadline: float, finished: int, futures: Mapping[Any, str]
) -> float | None:
    """When the cluster first had no workers (None while it has some); past ``deadline``
    seconds without one, a ConnectionError."""
    try:
        workers = len(client.scheduler_info().get("workers", {}))
    except Exception:  # the scheduler itself went away
        workers = 0
    if workers:
        return None
    now = time.monotonic()
    if since is None:
        return now
    if now - since > deadline:
        raise ConnectionError(
            f"the Dask cluster has had no workers for {deadline:g} s, with {len(futures) - finished} of "
            f"{len(futures)} tasks unfinished; the {finished} finished are kept: start workers "
            "(`dask worker ADDRESS`) and run again with --resume"
        )
    return since
