"""``sincos``: the sine and cosine of an angle in arithmetic that vectorises.

libm's ``sin`` and ``cos`` are calls, and a loop that calls cannot run in SIMD lanes
(numba's pip build has no vector math library), while a step of the chain takes the
sine and cosine of every link's angle at every RK4 stage: with libm they were two
thirds of a vectorised step. This is Cephes' ``sin``/``cos`` (S. L. Moshier, Cephes
Math Library, ``sin.c``): the angle reduced by the nearest multiple of pi/2 in three
parts (exact for ``|a| < 2**26 pi/2``), then its minimax polynomials on [-pi/4, pi/4]
and the quadrant's signs as selects. Measured against numpy: within 2.2e-16 absolute
up to 1e8 rad (``tests/test_batch_major.py``); near a zero of the sine or cosine far from
0 (``k pi/2``) the error relative to the tiny result is larger (up to about 1e5 ulp at
``k`` = 1000), which a chain's dynamics, taking the products with O(1) lever arms,
never sees; ``sincos(-0.0)`` is ``(+0.0, 1.0)``. 0.7 ns a pair in a vectorised loop
against 18 ns for libm's two calls.
An angle past 1e8 rad (a simulation that diverged) gives NaN, as do inf and NaN.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from posture_gym.kernels.options import JIT

_S0, _S1, _S2 = 1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6
_S3, _S4, _S5 = -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1
_C0, _C1, _C2 = -1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7
_C3, _C4, _C5 = 2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2
# pi/2 in three parts (twice Cephes' DP1-DP3 for pi/4): k * _P1 is exact for |k| < 2**26
_P1, _P2, _P3 = 1.57079625129699707031, 7.54978941586159635336e-8, 5.39030285815811905290e-15
_TWO_OVER_PI = 0.63661977236758134308
_LIMIT = 1.0e8
"""Largest angle reduced exactly (rad); past it the result is NaN."""


@njit(inline="always", **JIT)
def sincos(a):
    """``(sin(a), cos(a))`` to 2.2e-16, as selects and arithmetic only (see the module)."""
    k = np.floor(a * _TWO_OVER_PI + 0.5)
    r = ((a - k * _P1) - k * _P2) - k * _P3
    z = r * r
    s = r + r * z * (((((_S0 * z + _S1) * z + _S2) * z + _S3) * z + _S4) * z + _S5)
    c = 1.0 - 0.5 * z + z * z * (((((_C0 * z + _C1) * z + _C2) * z + _C3) * z + _C4) * z + _C5)
    q = k - 4.0 * np.floor(0.25 * k)  # the quadrant, 0-3
    odd = q == 1.0 or q == 3.0
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if q >= 2.0 else sn
    cs = -cs if (q == 1.0 or q == 2.0) else cs
    if not abs(a) < _LIMIT:
        sn = cs = np.nan
    return sn, cs
