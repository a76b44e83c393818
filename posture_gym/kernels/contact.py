"""Contact constraints of a chain on a foot, compiled: the ZMP and friction-cone values.

For K points (states ``X`` (K, 2n), torques ``U`` (K, n)) one forward-dynamics pass each
gives the ground reaction ``(R_x, R_y)`` and the three constraint values (``<= 0`` when
feasible), over the robot's weight ``m g``::

    toe:      (tau_1 - toe_arm  R_y) / (m g)
    heel:     (-tau_1 - heel_arm R_y) / (m g)
    friction: (|R_x| - mu R_y) / (m g)

with ``toe_arm = foot_toe - margin`` and ``heel_arm = foot_heel - margin``. Called on
every candidate trajectory of the ILQR's line search, so it writes straight into its
output instead of going through reaction arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from posture_gym.kernels.dynamics import (
    JIT,
    MAT_COUNT,
    VEC_ROWS,
    accelerations_one,
    horizontal_reaction,
)


@njit(**JIT)
def constraints_range(ch, X, U, toe_arm, heel_arm, mu, inv_weight, clip_lift, out, lo, hi):
    """The three constraint values (K, 3) of points ``lo:hi`` (``clip_lift``: ``R_y``
    floored at 0)."""
    n = U.shape[1]
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    ddq = np.empty(n)
    for i in range(lo, hi):
        ry = accelerations_one(ch, X[i, :n], X[i, n:], U[i], 0.0, 0.0, ddq, v, mats)
        rx = horizontal_reaction(ch, v, 0.0)
        if clip_lift and ry < 0.0:  # a foot pulled off the ground holds nothing (NaN stays NaN)
            ry = 0.0
        tau1 = U[i, 0]
        out[i, 0] = (tau1 - toe_arm * ry) * inv_weight
        out[i, 1] = (-tau1 - heel_arm * ry) * inv_weight
        out[i, 2] = (abs(rx) - mu * ry) * inv_weight
