"""LLVM's code generation for posture-gym's kernels: without Loop Strength Reduction.

LLVM's Loop Strength Reduction (LSR), a pass of its machine-code generation, rewrites each
loop's address arithmetic into cheaper induction variables. On these kernels, whose bodies
are many short loops over a block's lanes or a robot's links, its search over the
rewrites was the largest single pass of a compilation: 1.5-3.2 s of each large kernel's
8-12 s of LLVM (numba's ``NUMBA_LLVM_PASS_TIMINGS``: 1.8 s of ``sweep_block``'s 3.1 s of
code generation, 3.2 of ``feedback_rollout_range``'s 5.1), for code that runs no faster:
each kernel built twice in one process, with and without it, and called alternately on
the same inputs, ran 0.93-1.00x the time without it (the per-problem sweep 0.87-0.89x;
``benchmarks/lsr_speed.py``).

:class:`WithoutLoopStrengthReduction` listens to numba's ``numba:compile`` event and turns
the pass off (LLVM's ``-disable-lsr``) while one of this package's kernels compiles, and
back on for any other function: a user's own numba functions compiled in the same process
(also one compiled inside one of our kernels, a callback it takes) keep LLVM's defaults.
Compilation holds numba's global compiler lock, so one stack of the open compilations
says which applies, and every start sets the option for the function it starts (an end
that another listener's error skipped cannot leave it off for the next one). Its
listener is registered before any other of this package's, so that another's error at
an end cannot skip it. ``POSTURE_GYM_LSR=1`` keeps the pass for our kernels too: for
those compiled after it is set (a comparison's reference build, into an empty
``NUMBA_CACHE_DIR``; numba's cache does not key on LLVM's options). A user's own
``set_option("", "-disable-lsr")`` is reset when one of our kernels has compiled.
"""

from __future__ import annotations

import os

from llvmlite import binding as llvm
from numba.core import event

KEEP_VARIABLE = "POSTURE_GYM_LSR"
"""Set to ``1`` to compile every kernel with LLVM's defaults."""

OURS = ("posture_gym.",)
"""Modules whose kernels are this package's (a user's own numba functions are not)."""


def is_ours(ev: event.Event) -> bool:
    """Whether a ``numba:compile`` event is the compilation of one of this package's kernels
    (a function without a module, made by ``exec``, is not)."""
    func = getattr(ev.data.get("dispatcher"), "py_func", None)
    return (getattr(func, "__module__", None) or "").startswith(OURS)


class WithoutLoopStrengthReduction(event.Listener):
    """``-disable-lsr`` while the innermost open compilation is one of our kernels (a helper
    it compiles beneath it is one too), LLVM's default while it is any other function."""

    def __init__(self) -> None:
        self._open: list[bool] = []  # per open compilation, innermost last: LSR off for it
        self._off = False  # what LLVM was last told

    def on_start(self, ev: event.Event) -> None:
        off = is_ours(ev) and os.environ.get(KEEP_VARIABLE) != "1"
        self._open.append(off)
        self._tell(off)

    def on_end(self, ev: event.Event) -> None:
        if self._open:
            self._open.pop()
        self._tell(bool(self._open) and self._open[-1])

    def _tell(self, off: bool) -> None:
        if off != self._off:
            llvm.set_option("", "-disable-lsr" if off else "-disable-lsr=false")
            self._off = off


LISTENER = WithoutLoopStrengthReduction()
"""The process's listener, registered from the first import of :mod:`posture_gym.kernels`."""

event.register("numba:compile", LISTENER)
