"""Work arrays an ILQR keeps between its solves, one set per thread.

A solve of a population needs tens of megabytes of work arrays (the Jacobians along every
trajectory, zero defects); fresh memory from the system costs its zeroing and page faults
(measured: 9 of the 12 ms of one linearisation of 50 problems x 500 steps), so the
arrays are kept for the thread's next solve of the same size, up to :data:`KEEP_BYTES`.
A solve started inside another in the same thread gets arrays of its own.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from numpy.typing import NDArray

KEEP_BYTES = 512 * 2**20
"""Work arrays kept per thread at most (bytes); larger ones are made for each solve."""

_LOCAL = threading.local()


class Workspace:
    """Named work arrays by shape, the least recently used dropped past :data:`KEEP_BYTES`
    (solves of several sizes in turn, such as a population's and one problem's, keep theirs)."""

    def __init__(self) -> None:
        self.arrays: OrderedDict[tuple[str, tuple[int, ...]], NDArray[np.float64]] = OrderedDict()
        self.busy = False

    def array(self, name: str, shape: tuple[int, ...], zeros: bool = False) -> NDArray[np.float64]:
        """The array ``name`` of ``shape`` (uninitialised, or zeros with ``zeros``: such an
        array must only be read)."""
        key = (name, tuple(int(s) for s in shape))
        kept = self.arrays.get(key)
        if kept is not None:
            self.arrays.move_to_end(key)
            return kept
        out = np.zeros(key[1]) if zeros else np.empty(key[1])
        if out.nbytes <= KEEP_BYTES:
            self.arrays[key] = out
            while sum(a.nbytes for a in self.arrays.values()) > KEEP_BYTES:
                self.arrays.popitem(last=False)
        return out


@contextmanager
def workspace() -> Iterator[Workspace]:
    """The calling thread's workspace for one solve (a fresh one inside another solve)."""
    ws = getattr(_LOCAL, "workspace", None)
    if ws is None:
        ws = _LOCAL.workspace = Workspace()
    if ws.busy:
        yield Workspace()
        return
    ws.busy = True
    try:
        yield ws
    finally:
        ws.busy = False
