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
    COS,
    DDPHI,
    DPHI,
    JIT,
    MAT_COUNT,
    SIN,
    VEC_ROWS,
    accelerations_one,
    derivatives_one,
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


@njit(**JIT)
def _reaction_jacobian(ch, v, d_q, d_dq, d_tau, dR, tmp):
    """``d (R_x, R_y) / d [q, dq, tau]`` into ``dR`` (2, 3n) from the angles, ``phi''`` (in
    ``v``) and the acceleration Jacobians (the formulas of
    :meth:`posture_gym.model.PlanarChain.ground_reaction_derivatives`); ``tmp`` (4, n) work."""
    n = d_q.shape[0]
    b = ch.moments
    sin, cos, acc, w = v[SIN], v[COS], v[DDPHI], v[DPHI]
    for s, d in enumerate((d_q, d_dq, d_tau)):
        for i in range(n):  # d phi''_j / d . = sum_{r <= j} d ddq_r / d .: along j
            tmp[0, i] = 0.0
            tmp[1, i] = 0.0
        for j in range(n):
            for i in range(n):
                tmp[2, i] = (tmp[2, i] if j > 0 else 0.0) + d[j, i]  # acc_.[j, i], cumulative in j
                tmp[0, i] -= b[j] * sin[j] * tmp[2, i]
                tmp[1, i] += b[j] * cos[j] * tmp[2, i]
        for i in range(n):
            dR[0, s * n + i] = tmp[0, i]
            dR[1, s * n + i] = tmp[1, i]
    # the terms through phi and phi' directly: suffix sums over j >= i
    sx_q = sy_q = sx_dq = sy_dq = 0.0
    for i in range(n - 1, -1, -1):
        sx_q += b[i] * (cos[i] * acc[i] - sin[i] * w[i] * w[i])
        sy_q += b[i] * (-sin[i] * acc[i] - cos[i] * w[i] * w[i])
        sx_dq += 2.0 * b[i] * cos[i] * w[i]
        sy_dq += 2.0 * b[i] * sin[i] * w[i]
        dR[0, i] -= sx_q
        dR[1, i] += sy_q
        dR[0, n + i] -= sx_dq
        dR[1, n + i] -= sy_dq


@njit(**JIT)
def penalty_derivatives_range(
    ch, X, U, G, toe_arm, heel_arm, mu, inv_weight, w, lx, lu, lxx, luu, lux, lo, hi
):
    """Add the Gauss-Newton derivatives of ``w / 2 sum max(0, g)^2`` over the contact
    constraints ``G`` (B, N, 3) of trajectories ``lo:hi`` (``X`` (B, N+1, 2n), ``U`` (B, N,
    n)) into ``lx, lu, lxx, luu, lux``: at every step with a violated, finite constraint,
    ``l_x += w J_x' g+``, ``l_xx += w J_x' J_x`` over the violated ones (and for ``u``),
    with the exact constraint Jacobian ``J`` (non-finite entries 0)."""
    N, n = U.shape[1], U.shape[2]
    n2 = 2 * n
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    ddq = np.empty(n)
    d = np.empty((3, n, n))
    dR, tmp, J, act = np.empty((2, 3 * n)), np.empty((4, n)), np.empty((3, 3 * n)), np.empty(3)
    for p in range(lo, hi):
        for k in range(N):
            hot, finite = False, True
            for c in range(3):
                gc = G[p, k, c]
                finite = finite and np.isfinite(gc)
                hot = hot or gc > 0.0
            if not (hot and finite):
                continue
            x, u = X[p, k], U[p, k]
            derivatives_one(ch, x[:n], x[n:], u, 0.0, 0.0, ddq, d[0], d[1], d[2], v, mats)
            rx = horizontal_reaction(ch, v, 0.0)
            _reaction_jacobian(ch, v, d[0], d[1], d[2], dR, tmp)
            sign = 1.0 if rx > 0.0 else (-1.0 if rx < 0.0 else 0.0)
            for i in range(3 * n):
                J[0, i] = -toe_arm * dR[1, i]
                J[1, i] = -heel_arm * dR[1, i]
                J[2, i] = sign * dR[0, i] - mu * dR[1, i]
            J[0, n2] += 1.0
            J[1, n2] -= 1.0
            for c in range(3):
                act[c] = max(G[p, k, c], 0.0)
                for i in range(3 * n):
                    Jci = J[c, i] * inv_weight
                    J[c, i] = Jci if np.isfinite(Jci) else 0.0
            for c in range(3):
                if act[c] <= 0.0:
                    continue
                Jc, gc = J[c], act[c]
                for i in range(n2):
                    lx[p, k, i] += w * Jc[i] * gc
                    for j in range(n2):
                        lxx[p, k, i, j] += w * Jc[i] * Jc[j]
                for i in range(n):
                    lu[p, k, i] += w * Jc[n2 + i] * gc
                    for j in range(n):
                        luu[p, k, i, j] += w * Jc[n2 + i] * Jc[n2 + j]
                    for j in range(n2):
                        lux[p, k, i, j] += w * Jc[n2 + i] * Jc[j]
