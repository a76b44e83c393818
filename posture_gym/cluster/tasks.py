"""Whole tasks on a Dask cluster, gathered as they finish, with a progress bar."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from tqdm import tqdm


def run_tasks(
    client: Any,
    tasks: Mapping[str, tuple[Callable[..., Any], ...]],
    desc: str = "tasks",
    quiet: bool = False,
) -> Iterator[tuple[str, Any]]:
    """Submit ``{key: (function, *args)}`` and yield ``(key, result)`` as each finishes.

    A task's exception is raised here (after the others are cancelled). A task whose
    worker dies is recomputed by the scheduler on another worker.
    """
    from dask.distributed import as_completed

    futures = {
        client.submit(fn, *args, key=f"{key}-{os.urandom(4).hex()}", pure=False): key
        for key, (fn, *args) in tasks.items()
    }
    if not futures:
        return
    bar = tqdm(total=len(futures), unit="task", desc=desc, disable=quiet, file=sys.stderr)
    try:
        for future in as_completed(futures, loop=client.loop):
            result = future.result()
            bar.update(1)
            yield futures[future], result
    finally:
        bar.close()
        for future in futures:
            future.cancel()
