"""Compiled kernels over Python threads: the kernels release the GIL (``nogil``), so a
batch split into contiguous shares runs on several cores with one compiled build.

Used instead of numba's ``prange`` where a second, parallel build of a kernel would cost
its compilation again (the ILQR's block sweep: 16 s), and where numba's OpenMP workers,
left spinning between calls, would slow a neighbouring process.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

import numba
import numba.np.ufunc.parallel as numba_parallel

T = TypeVar("T")


def thread_count() -> int:
    """The threads a kernel may use: numba's setting for the calling thread
    (:func:`numba.set_num_threads`, else ``NUMBA_NUM_THREADS``).

    Read without starting numba's threading layer: :func:`numba.get_num_threads` starts it
    (OpenMP here), after which a forked child that runs a ``prange`` kernel aborts. Before
    the layer is up, no thread has set a count, so the configured one holds. Inside
    :func:`sharing`, the share's part of the threads."""
    split = current_split()
    if split is not None:
        return split.count()
    if not numba_parallel._is_initialized:
        return numba.config.NUMBA_NUM_THREADS
    return numba.get_num_threads()


class SplitThreads:
    """The threads of a work split into shares, one a thread, divided among the shares
    still running: while all run each has one, and once some have ended the others
    spread their kernel calls over the freed threads. ``stop`` is set when a share fails,
    for the others to end at their next check."""

    def __init__(self, threads: int, shares: int) -> None:
        self.threads, self.running = threads, shares
        self.stop = threading.Event()
        self._lock = threading.Lock()

    def count(self) -> int:
        """The threads a running share may use now."""
        return max(1, self.threads // max(1, self.running))

    def leave(self) -> None:
        with self._lock:
            self.running -= 1


@contextlib.contextmanager
def sharing(shares: SplitThreads) -> Iterator[None]:
    """Kernels called from this thread, one share of ``shares``, use that share's part of
    the threads while inside; leaving hands its threads to the shares still running."""
    before = current_split()
    _LOCAL.split = shares
    try:
        yield
    finally:
        shares.leave()
        _LOCAL.split = before


def current_split() -> SplitThreads | None:
    """The split whose share this thread is running, if any."""
    return getattr(_LOCAL, "split", None)


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def start_parallel_layer() -> None:
    """Start numba's threading layer (before a ``prange`` kernel's first call) keeping
    PyTorch's thread count.

    The layer is OpenMP here, and numba's OpenMP calls bind to the OpenMP runtime PyTorch
    loaded first: starting the layer set PyTorch's thread count to numba's, so an agent
    asked for one thread (``torch.set_num_threads(1)``, ``OMP_NUM_THREADS=1``) ran on two,
    and beside a busy core PPO trained 2.3 times slower (``benchmarks/batch_major.py
    --rl``; ``tests/control/test_solver_inputs.py`` holds the count)."""
    if numba_parallel._is_initialized:
        return
    torch = sys.modules.get("torch")
    get, put = (getattr(torch, name, None) for name in ("get_num_threads", "set_num_threads"))
    before = get() if callable(get) else None
    numba.get_num_threads()  # starts the layer
    if before is not None and callable(put) and get() != before:
        put(before)


def shares(count: int, parts: int) -> list[tuple[int, int]]:
    """``count`` items in ``parts`` near-equal contiguous ranges ``(lo, hi)`` (none empty)."""
    parts = max(1, min(parts, count))
    return [(c * count // parts, (c + 1) * count // parts) for c in range(parts)]


def over_rows(kernel: Callable[..., None], rows: int, args: tuple, min_rows: int = 1) -> None:
    """``kernel(*args, lo, hi)`` over ``rows`` rows: one contiguous share a thread from
    ``min_rows`` rows on (below, where starting threads costs more than it gains, one)."""
    parts = thread_count() if rows >= min_rows else 1
    run([functools.partial(kernel, *args, lo, hi) for lo, hi in shares(rows, parts)])


def run_returning(tasks: list[Callable[[], T]]) -> list[T]:
    """Run ``tasks`` as :func:`run` does and return their results in order."""
    results: list[Any] = [None] * len(tasks)

    def keeping(i: int, task: Callable[[], T]) -> None:
        results[i] = task()

    run([functools.partial(keeping, i, task) for i, task in enumerate(tasks)])
    return results


def run(tasks: list[Callable[[], None]]) -> None:
    """Run ``tasks``, the first in the calling thread and the others in a pool; re-raise
    the first error."""
    if len(tasks) == 1:
        tasks[0]()
        return
    pool = _pool(len(tasks))
    futures = [pool.submit(task) for task in tasks[1:]]
    tasks[0]()
    for future in futures:
        future.result()


_LOCAL = threading.local()


def _pool(workers: int) -> ThreadPoolExecutor:
    """A pool of ``workers - 1`` threads (the caller's thread is the other), made once a
    calling thread and process: two threads running kernels at once (a thread of work
    beside the main one) each have their own, so neither waits for the other's share.
    A pool goes with its thread; a forked child (which has none of its parent's threads)
    makes new ones."""
    pid, pools = getattr(_LOCAL, "pools", (None, None))
    if pid != os.getpid():
        pools = {}
        _LOCAL.pools = (os.getpid(), pools)
    if workers not in pools:
        pools[workers] = ThreadPoolExecutor(workers - 1, thread_name_prefix="posture-gym-kernel")
    return pools[workers]
