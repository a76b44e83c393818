"""The Dask worker plugin of posture-gym's local clusters (its own module: it imports
distributed, which the rest of the package imports only when a cluster starts)."""

from __future__ import annotations

from typing import Any

import numba
from distributed.diagnostics.plugin import WorkerPlugin


class OneKernelThread(WorkerPlugin):
    """The worker's task thread runs the compiled kernels on one thread (numba's count
    is per calling thread), so that ``n`` single-threaded workers use ``n`` cores.

    Not an environment variable: Dask sets a worker's pre-spawn variables in the calling
    process too, where ``NUMBA_NUM_THREADS`` breaks the next numba compilation once its
    threads run with another count."""

    name = "posture-gym-one-kernel-thread"

    def setup(self, worker: Any) -> None:
        worker.executor.submit(numba.set_num_threads, 1).result()
