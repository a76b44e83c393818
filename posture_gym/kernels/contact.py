"""Contact constraints of a chain on a foot, compiled: the ZMP and friction-cone values.

For K points (states ``X`` (K, 2n), torques ``U`` (K, n)) one forward-dynamics pass each
gives the ground reaction ``(R_x, R_y)`` and the three constraint values (``<= 0`` when
feasible), over the robot's weight ``m g``::

    toe:      (tau_1 - toe_arm  R_y) / (m g)
    heel:     (-tau_1 - heel_arm R_y) / (m g)
    friction: (|R_x| - mu R_y) / (m g)

with ``toe_arm = foot_toe - margin`` and ``heel_arm = foot_heel - margin``. Called on
every candidate trajectory of the ILQR's line search, so it writes straight into its
output instead of going through reaction arrays; :func:`penalty_values_range` goes further
and gives each trajectory's penalty (its constraints and joint ranges squared and summed,
in the order numpy sums them: :func:`pairwise_sum`) without the constraint arrays.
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


@njit(**JIT)
def _block_sum(a, lo, n):
    """numpy's sum of at most 128 values ``a[lo:lo + n]``: eight running sums, combined
    pairwise, then the rest added in turn (fewer than eight: one sum)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i, end = 8, n - n % 8
    while i < end:
        j = lo + i
        r0, r1, r2, r3 = r0 + a[j], r1 + a[j + 1], r2 + a[j + 2], r3 + a[j + 3]
        r4, r5, r6, r7 = r4 + a[j + 4], r5 + a[j + 5], r6 + a[j + 6], r7 + a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(**JIT)
def pairwise_sum(a, lo, n):
    """``a[lo:lo + n].sum()`` in numpy's order, bit for bit: its pairwise summation (blocks
    of at most 128 values, ``_block_sum``, a longer run halved at a multiple of eight and
    the halves' sums added), so a compiled reduction gives what ``ndarray.sum`` over a
    contiguous axis of float64 gives (the sums are float64; no bounds are checked). The
    halving runs on a stack of its own, not by recursion (numba's disk cache cannot load a
    recursive function: numba issue 6061)."""
    starts, sizes, stage = np.empty(64, np.int64), np.empty(64, np.int64), np.empty(64, np.int64)
    sums = np.empty(64)
    top, held = 0, 0
    starts[0], sizes[0], stage[0] = lo, n, 0
    while top >= 0:
        start, size = starts[top], sizes[top]
        if size <= 128:
            sums[held] = _block_sum(a, start, size)
            held += 1
            top -= 1
            continue
        half = size // 2
        half -= half % 8
        if stage[top] == 0:  # the first half
            stage[top] = 1
            top += 1
            starts[top], sizes[top], stage[top] = start, half, 0
        elif stage[top] == 1:  # then the second
            stage[top] = 2
            top += 1
            starts[top], sizes[top], stage[top] = start + half, size - half, 0
        else:  # both done: their sum
            held -= 1
            sums[held - 1] = sums[held - 1] + sums[held]
            top -= 1
    return sums[0]


@njit(inline="always", **JIT)
def _hinge_squared(g):
    """``max(0, g)^2`` as numpy's ``np.maximum(g, 0) ** 2`` (NaN stays NaN)."""
    v = g if (g > 0.0 or g != g) else 0.0
    return v * v


@njit(**JIT)
def penalty_values_range(ch, X, U, toe_arm, heel_arm, mu, inv_weight, ranges, half_weight, out, lo, hi):
    """``out[p] = half_weight * (sum max(0, g)^2 + sum max(0, r)^2)`` of trajectories
    ``lo:hi`` (``X`` (B, N+1, 2n), ``U`` (B, N, n)): ``g`` the three contact constraints
    of every running step (:func:`constraints_range`'s), ``r`` the joint-range excursions
    ``low - q`` and ``q - high`` of every state (``ranges`` (n, 2); (0, 2) for none),
    each sum in numpy's order (:func:`pairwise_sum`); a total that is not finite is inf."""
    N, n = U.shape[1], U.shape[2]
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    ddq = np.empty(n)
    hinged = np.empty(3 * N)
    m = 2 * n if ranges.shape[0] > 0 else 0
    excursions = np.empty((N + 1) * m)
    for p in range(lo, hi):
        for k in range(N):
            x = X[p, k]
            ry = accelerations_one(ch, x[:n], x[n:], U[p, k], 0.0, 0.0, ddq, v, mats)
            rx = horizontal_reaction(ch, v, 0.0)
            tau1 = U[p, k, 0]
            hinged[3 * k] = _hinge_squared((tau1 - toe_arm * ry) * inv_weight)
            hinged[3 * k + 1] = _hinge_squared((-tau1 - heel_arm * ry) * inv_weight)
            hinged[3 * k + 2] = _hinge_squared((abs(rx) - mu * ry) * inv_weight)
        total = pairwise_sum(hinged, 0, 3 * N)
        if m > 0:
            for k in range(N + 1):
                for i in range(n):
                    q = X[p, k, i]
                    excursions[k * m + i] = _hinge_squared(ranges[i, 0] - q)
                    excursions[k * m + n + i] = _hinge_squared(q - ranges[i, 1])
            total += pairwise_sum(excursions, 0, (N + 1) * m)
        out[p] = half_weight * (total if np.isfinite(total) else np.inf)


@njit(**JIT)
def range_penalty_derivatives_range(X, ranges, w, lx, lxx, lo, hi):
    """Add the derivatives of ``w / 2 sum max(0, r)^2`` over the joint-range excursions of
    trajectories ``lo:hi`` (``X`` (B, N+1, 2n), ``ranges`` (n, 2)) into ``lx`` and ``lxx``:
    exact, as the excursions are linear in ``q`` (a non-finite excursion adds nothing)."""
    n = ranges.shape[0]
    for p in range(lo, hi):
        for k in range(X.shape[1]):
            for i in range(n):
                q = X[p, k, i]
                below, above = max(ranges[i, 0] - q, 0.0), max(q - ranges[i, 1], 0.0)
                below = below if np.isfinite(below) else 0.0
                above = above if np.isfinite(above) else 0.0
                lx[p, k, i] += w * (above - below)
                lxx[p, k, i, i] += (1.0 if (below > 0.0 or above > 0.0) else 0.0) * w
