"""LLVM's code generation for posture-gym's kernels: without Loop Strength Reduction.

LLVM's Loop Strength Reduction (LSR), a pass of its machine-code generation, rewrites each
loop's address arithmetic into cheaper induction variables. On these kernels, whose bodies
are many short loops over a block's lanes or a robot's links, its search over the
rewrites was the largest single pass of a compilation: 1.5-3.2 s of each large kernel's
8-12 s of LLVM (numba's ``NUMBA_LLVM_PASS_TIMINGS``: 1.8 s of ``sweep_block``'s 3.1 s of
code generation, 3.2 of ``feedback_rollout_range``'s 5.1), for code that runs no faster:
each kernel built twice in one process, with and without it, and timed alternately on
the same inputs, ran 0.96-1.02x the time without it (the per-problem sweep 0.85x).

:class:`WithoutLoopStrengthReduction` listens to numba's ``numba:compile`` event and turns
the pass off (LLVM's ``-disable-lsr``) while one of this package's kernels compiles, and
back on when it is done: a user's own numba functions compiled in the same process keep
LLVM's defaults. Compilation holds numba's global compiler lock, so the nesting depth is
one counter and no other compilation runs meanwhile. ``POSTURE_GYM_LSR=1`` keeps the pass
(a comparison's reference build).
"""

from __future__ import annotations

import os

from llvmlite import binding as llvm
from numba.core import event

from posture_gym.kernels.compile_log import is_ours

KEEP_VARIABLE = "POSTURE_GYM_LSR"
"""Set to ``1`` to compile every kernel with LLVM's defaults."""


class WithoutLoopStrengthReduction(event.Listener):
    """``-disable-lsr`` from the start of the outermost compilation of one of our kernels
    to its end (a helper it compiles beneath it is inside it)."""

    def __init__(self) -> None:
        self._depth = 0
        self._ours_at = 0  # the depth at which one of ours started, 0 while none has

    def on_start(self, ev: event.Event) -> None:
        self._depth += 1
        if not self._ours_at and is_ours(ev) and os.environ.get(KEEP_VARIABLE) != "1":
            self._ours_at = self._depth
            llvm.set_option("", "-disable-lsr")

    def on_end(self, ev: event.Event) -> None:
        if self._ours_at == self._depth:
            self._ours_at = 0
            llvm.set_option("", "-disable-lsr=false")
        self._depth -= 1


LISTENER = WithoutLoopStrengthReduction()
"""The process's listener, registered from the first import of :mod:`posture_gym.kernels`."""

event.register("numba:compile", LISTENER)
