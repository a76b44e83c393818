"""The ILQR backward pass, compiled: a Riccati sweep per problem with box-limited controls.

Generic: it sees only the linearised dynamics ``A_k`` (n, n), ``B_k`` (n, m), the
defects ``f_k`` of an infeasible nominal trajectory (multiple shooting, as crocoddyl's
FDDP), and the cost's derivatives ``l_x, l_u, l_xx, l_uu, l_ux`` at every step
(terminal ones at index N). For each step, backwards::

    v+ = v + V f_k                           (the value gradient at the predicted state)
    Q_x = l_x + A' v+,   Q_u = l_u + B' v+
    Q_xx = l_xx + A' V A,  Q_uu = l_uu + B' V B,  Q_ux = l_ux + B' V A

and the step's feedback ``du = k + K dx`` solves the box-constrained quadratic model
``min 1/2 du' Q_uu du + Q_u' du`` with ``lb <= u_k + du <= ub``, by one of two rules:

* ``CLAMP``: a control at its bound with the gradient ``Q_u`` pushing outward is held
  (its gains zeroed; the other channels solved on the free subspace): the active set
  of Tassa, Mansard & Todorov (2014) taken at the nominal control, no inner iterations;
* ``BOX_QP``: that paper's projected-Newton box QP, warm-started from the last
  feed-forward step: the active set is the QP's own, found by iterating.

Levenberg-Marquardt regularisation ``Q_uu + mu s I`` with ``s`` the mean diagonal of
``Q_uu`` at the last step keeps zero weights from making the problem singular. The
value function then is ``V = Q_xx + Q_ux' K``, ``v = Q_x + (Q_ux' k + K' Q_u) / 2``
(for the clamping rule; the exact ``Q_xx + K' Q_uu K + K' Q_ux + Q_ux' K`` form for the
box QP), symmetrised so rounding asymmetry cannot grow along unstable dynamics.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from posture_gym.kernels.dynamics import JIT, cholesky, cholesky_solve
from posture_gym.kernels.integrators import PARALLEL_CHUNKS

CLAMP, BOX_QP = 0, 1
"""Box rules of the backward pass."""

BOX_QP_MAX_ITER = 50
BOX_QP_TOL = 1e-10
ARMIJO = 0.1
STEP_SHRINK = 0.6


@njit(inline="always", **JIT)
def _factor_free(H, free, reg, chol, inv_diag):
    """Cholesky factor of ``H + reg I`` on the free channels (held ones get identity rows)."""
    m = H.shape[0]
    for i in range(m):
        for j in range(m):
            if free[i] and free[j]:
                chol[i, j] = H[i, j] + (reg if i == j else 0.0)
            else:
                chol[i, j] = 1.0 if i == j else 0.0
    cholesky(chol, inv_diag)


@njit(**JIT)
def _qp_gradient(H, q, reg, x, g):
    """``g = q + (H + reg I) x``; returns the objective ``1/2 x' (H + reg I) x + q' x``."""
    m = q.shape[0]
    value = 0.0
    for i in range(m):
        acc = reg * x[i]
        for j in range(m):
            acc += H[i, j] * x[j]
        g[i] = q[i] + acc
        value += x[i] * (q[i] + 0.5 * acc)
    return value


@njit(**JIT)
def _box_qp(H, q, lower, upper, reg, x, free, chol, inv_diag, g, dx, xc, scratch):
    """Projected Newton on ``min 1/2 x' (H + reg I) x + q' x``, ``lower <= x <= upper``.

    ``x`` holds the warm start and receives the solution, ``free`` its free set and
    ``chol`` the factor on that set; ``g``, ``dx``, ``xc`` and ``scratch`` are (m,) work.
    Returns the number of Newton steps taken.
    """
    m = q.shape[0]
    for i in range(m):
        x[i] = min(max(x[i], lower[i]), upper[i])
    stalled = False
    for it in range(BOX_QP_MAX_ITER + 1):
        value = _qp_gradient(H, q, reg, x, g)
        gnorm = 0.0
        for i in range(m):
            free[i] = not ((x[i] <= lower[i] and g[i] > 0.0) or (x[i] >= upper[i] and g[i] < 0.0))
            if free[i]:
                gnorm += g[i] * g[i]
        _factor_free(H, free, reg, chol, inv_diag)
        if stalled or gnorm < BOX_QP_TOL * BOX_QP_TOL or it == BOX_QP_MAX_ITER:
            return it
        for i in range(m):
            dx[i] = -g[i] if free[i] else 0.0
        cholesky_solve(chol, inv_diag, dx)
        slope = 0.0
        for i in range(m):
            if not free[i]:
                dx[i] = 0.0
            slope += g[i] * dx[i]
        step = 1.0
        while step > 1e-12:  # Armijo on the projected step
            for i in range(m):
                xc[i] = min(max(x[i] + step * dx[i], lower[i]), upper[i])
            if value - _qp_gradient(H, q, reg, xc, scratch) >= -ARMIJO * step * slope:
                break
            step *= STEP_SHRINK
        moved = 0.0
        for i in range(m):
            moved = max(moved, abs(xc[i] - x[i]))
            x[i] = xc[i]
        stalled = moved < 1e-15
    return BOX_QP_MAX_ITER


@njit(**JIT)
def _sweep(p, A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2):
    N, n, m = U.shape[1], B.shape[2], B.shape[3]
    V = lxx[p, N].copy()
    v = lx[p, N].copy()
    VA, VB = np.empty((n, n)), np.empty((n, m))
    Qxx, Qux, Quu = np.empty((n, n)), np.empty((m, n)), np.empty((m, m))
    Qx, Qu, vn = np.empty(n), np.empty(m), np.empty(n)
    chol, inv_diag = np.empty((m, m)), np.empty(m)
    free = np.ones(m, dtype=np.bool_)
    rhs = np.empty(m)
    lower, upper, x_qp, g, xc = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    dx, scratch = np.empty(m), np.empty(m)
    reg = 0.0
    dd1, dd2 = 0.0, 0.0
    steps = A.shape[1]  # 1: a held start, linearised once
    for k in range(N - 1, -1, -1):
        a, b = A[p, min(k, steps - 1)], B[p, min(k, steps - 1)]
        # the products in axpy order (innermost loop over a contiguous output row), which
        # the compiler vectorises, rather than as dot products
        for i in range(n):
            acc = v[i]
            for j in range(n):
                acc += V[i, j] * gaps[p, k, j]
            vn[i] = acc
        for i in range(n):
            for j in range(n):
                VA[i, j] = 0.0
            for j in range(m):
                VB[i, j] = 0.0
            for t in range(n):
                vit = V[i, t]
                for j in range(n):
                    VA[i, j] += vit * a[t, j]
                for j in range(m):
                    VB[i, j] += vit * b[t, j]
        for i in range(n):
            Qx[i] = lx[p, k, i]
            for j in range(n):
                Qxx[i, j] = lxx[p, k, i, j]
        for i in range(m):
            Qu[i] = lu[p, k, i]
            for j in range(m):
                Quu[i, j] = luu[p, k, i, j]
            for j in range(n):
                Qux[i, j] = lux[p, k, i, j]
        for t in range(n):
            vt = vn[t]
            for i in range(n):
                ati = a[t, i]
                Qx[i] += ati * vt
                for j in range(n):
                    Qxx[i, j] += ati * VA[t, j]
            for i in range(m):
                bti = b[t, i]
                Qu[i] += bti * vt
                for j in range(m):
                    Quu[i, j] += bti * VB[t, j]
                for j in range(n):
                    Qux[i, j] += bti * VA[t, j]
        for i in range(m):
            qu[p, k, i] = Qu[i]
        if k == N - 1:  # regularisation relative to the scale of Q_uu at the last step
            scale = 0.0
            for i in range(m):
                scale += Quu[i, i]
            scale = abs(scale / m)
            reg = mu[p] * (scale if scale > 0.0 else 1.0)  # a cost with no curvature in u: absolute
        # ------------------------------------------------ the step's feedback
        box_qp = mode[p] == BOX_QP and limited
        if box_qp:
            for i in range(m):
                lower[i] = lb[i] - U[p, k, i]
                upper[i] = ub[i] - U[p, k, i]
                x_qp[i] = kff[p, k, i]  # warm start: the last iteration's step
            _box_qp(Quu, Qu, lower, upper, reg, x_qp, free, chol, inv_diag, g, dx, xc, scratch)
            for i in range(m):
                kff[p, k, i] = x_qp[i]
        else:
            for i in range(m):
                held = False
                if limited:  # at a finite bound (within 1e-9 of the box's span), pushed outward
                    span = ub[i] - lb[i]
                    if not span < np.inf:
                        span = max(1.0, abs(ub[i]) if ub[i] < np.inf else abs(lb[i]))
                    at_ub = ub[i] < np.inf and U[p, k, i] >= ub[i] - 1e-9 * span
                    at_lb = lb[i] > -np.inf and U[p, k, i] <= lb[i] + 1e-9 * span
                    held = (at_ub and Qu[i] < 0.0) or (at_lb and Qu[i] > 0.0)
                free[i] = not held
            _factor_free(Quu, free, reg, chol, inv_diag)
            for i in range(m):
                rhs[i] = -Qu[i] if free[i] else 0.0
            cholesky_solve(chol, inv_diag, rhs)
            for i in range(m):
                kff[p, k, i] = rhs[i]
        for j in range(n):  # the gains on the free channels; held channels get none
            for i in range(m):
                rhs[i] = -Qux[i, j] if free[i] else 0.0
            cholesky_solve(chol, inv_diag, rhs)
            for i in range(m):
                K[p, k, i, j] = rhs[i] if free[i] else 0.0
        # ------------------------------------------------ the value function
        Kk, kk = K[p, k], kff[p, k]
        exact = box_qp
        for i in range(n):
            for j in range(i, n):
                acc = Qxx[i, j]
                for t in range(m):
                    acc += 0.5 * (Qux[t, i] * Kk[t, j] + Kk[t, i] * Qux[t, j])
                if exact:
                    for t in range(m):
                        acc += 0.5 * (Kk[t, i] * Qux[t, j] + Qux[t, i] * Kk[t, j])
                        for s in range(m):
                            acc += Kk[t, i] * Quu[t, s] * Kk[s, j]
                V[i, j] = acc
                V[j, i] = acc
            acc = Qx[i]
            for t in range(m):
                acc += 0.5 * (Qux[t, i] * kk[t] + Kk[t, i] * Qu[t])
            if exact:
                for t in range(m):
                    acc += 0.5 * (Kk[t, i] * Qu[t] + Qux[t, i] * kk[t])
                    for s in range(m):
                        acc += Kk[t, i] * Quu[t, s] * kk[s]
            v[i] = acc
        for i in range(m):
            dd1 += kk[i] * Qu[i]
            for j in range(m):
                dd2 += kk[i] * Quu[i, j] * kk[j]
    d1[p] = dd1
    d2[p] = dd2


@njit(**JIT)
def backward_serial(A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2):
    """The backward pass of every problem (see the module docstring).

    In: ``A`` (P, N, n, n), ``B`` (P, N, n, m) (or one step, (P, 1, ...), for all),
    ``lx`` (P, N+1, n), ``lu`` (P, N, m),
    ``lxx`` (P, N+1, n, n), ``luu`` (P, N, m, m), ``lux`` (P, N, m, n), ``gaps`` (P, N, n),
    the nominal controls ``U`` (P, N, m), the box ``lb``, ``ub`` (m,) if ``limited``,
    ``mu`` (P,) and each problem's box rule ``mode`` (P,). ``kff`` (P, N, m) is read as the box QP's warm
    start. Out: gains ``K`` (P, N, m, n), steps ``kff``, the control gradients ``qu``
    (P, N, m) (``Q_u`` at the nominal: the box QP's KKT residual), and the predicted cost change
    terms ``d1 = sum k' Q_u`` and ``d2 = sum k' Q_uu k`` (P,).
    """
    for p in range(B.shape[0]):
        _sweep(p, A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2)


@njit(parallel=True, **JIT)
def backward_parallel(A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2):
    """:func:`backward_serial` with the problems spread over threads."""
    P = B.shape[0]
    chunks = min(P, PARALLEL_CHUNKS)
    for c in prange(chunks):
        for p in range(c * P // chunks, (c + 1) * P // chunks):
            _sweep(p, A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2)
