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

CLAMP, BOX_QP = 0, 1
"""Box rules of the backward pass."""

BLOCK_PROBLEMS = 32
"""Problems a parallel sweep takes at once, one per SIMD lane of its loops."""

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
def _feedback_work(m):
    """The work arrays of :func:`_feedback` for ``m`` controls."""
    free = np.ones(m, dtype=np.bool_)
    return (
        np.empty((m, m)),
        np.empty(m),
        free,
        np.empty(m),
        np.empty(m),
        np.empty(m),
        np.empty(m),
        np.empty(m),
        np.empty(m),
        np.empty(m),
        np.empty(m),
    )


@njit(**JIT)
def _feedback(p, k, Quu, Qu, Qux, U, lb, ub, limited, reg, mode, K, kff, work):
    """Problem ``p``'s feedback at step ``k``: its step ``kff[p, k]`` and gains ``K[p, k]``
    from ``Q_uu``, ``Q_u`` and ``Q_ux`` by its box rule; returns whether the box QP took it
    (whose value function is the exact form)."""
    n, m = Qux.shape[1], Qu.shape[0]
    chol, inv_diag, free, rhs, lower, upper, x_qp, g, dx, xc, scratch = work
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
    return box_qp


@njit(**JIT)
def _sweep(p, A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2):
    N, n, m = U.shape[1], B.shape[2], B.shape[3]
    V = lxx[p, N].copy()
    v = lx[p, N].copy()
    VA, VB = np.empty((n, n)), np.empty((n, m))
    Qxx, Qux, Quu = np.empty((n, n)), np.empty((m, n)), np.empty((m, m))
    Qx, Qu, vn = np.empty(n), np.empty(m), np.empty(n)
    work = _feedback_work(m)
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
        box_qp = _feedback(p, k, Quu, Qu, Qux, U, lb, ub, limited, reg, mode, K, kff, work)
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
def _gather_step(p0, L, k, A, B, lx, lu, lxx, luu, lux, gaps, a, b, g, Qx, Qu, Qxx, Quu, Qux):
    """Step ``k``'s dynamics, defects and cost derivatives of problems ``p0 .. p0+L-1`` into
    the block's robot-last arrays (the A and B of a held start once, at ``k`` = -1)."""
    n, m = B.shape[2], B.shape[3]
    for l in range(L):
        p = p0 + l
        if k < 0 or A.shape[1] > 1:
            kk = max(k, 0) if A.shape[1] > 1 else 0
            for i in range(n):
                for j in range(n):
                    a[i, j, l] = A[p, kk, i, j]
                for j in range(m):
                    b[i, j, l] = B[p, kk, i, j]
        if k < 0:
            continue
        for i in range(n):
            g[i, l] = gaps[p, k, i]
            Qx[i, l] = lx[p, k, i]
            for j in range(n):
                Qxx[i, j, l] = lxx[p, k, i, j]
        for i in range(m):
            Qu[i, l] = lu[p, k, i]
            for j in range(m):
                Quu[i, j, l] = luu[p, k, i, j]
            for j in range(n):
                Qux[i, j, l] = lux[p, k, i, j]


@njit(**JIT)
def _q_block(V, v, a, b, g, Qx, Qu, Qxx, Quu, Qux, VA, VB, vn):
    """The quadratic model of every lane: ``v+ = v + V f``, ``Q_x += A' v+``,
    ``Q_u += B' v+``, ``Q_xx += A' V A``, ``Q_uu += B' V B``, ``Q_ux += B' V A``, in
    :func:`_sweep`'s order of operations."""
    n, m, L = a.shape[0], b.shape[1], a.shape[2]
    for i in range(n):
        for l in range(L):
            vn[i, l] = v[i, l]
        for j in range(n):
            for l in range(L):
                vn[i, l] += V[i, j, l] * g[j, l]
    for i in range(n):
        for j in range(n):
            for l in range(L):
                VA[i, j, l] = 0.0
        for j in range(m):
            for l in range(L):
                VB[i, j, l] = 0.0
        for t in range(n):
            for j in range(n):
                for l in range(L):
                    VA[i, j, l] += V[i, t, l] * a[t, j, l]
            for j in range(m):
                for l in range(L):
                    VB[i, j, l] += V[i, t, l] * b[t, j, l]
    for t in range(n):
        for i in range(n):
            for l in range(L):
                Qx[i, l] += a[t, i, l] * vn[t, l]
            for j in range(n):
                for l in range(L):
                    Qxx[i, j, l] += a[t, i, l] * VA[t, j, l]
        for i in range(m):
            for l in range(L):
                Qu[i, l] += b[t, i, l] * vn[t, l]
            for j in range(m):
                for l in range(L):
                    Quu[i, j, l] += b[t, i, l] * VB[t, j, l]
            for j in range(n):
                for l in range(L):
                    Qux[i, j, l] += b[t, i, l] * VA[t, j, l]


@njit(**JIT)
def _value_block(Qx, Qu, Qxx, Quu, Qux, Kk, kk, exact, V, v, acc, dd1, dd2):
    """Every lane's value function after its feedback (``exact``: the box QP's form), and its
    predicted cost change terms, in :func:`_sweep`'s order of operations (an exact term a
    lane does not take adds 0)."""
    n, m, L = Qxx.shape[0], Quu.shape[0], Qxx.shape[2]
    any_exact = exact.any()
    for i in range(n):
        for j in range(i, n):
            for l in range(L):
                acc[l] = Qxx[i, j, l]
            for t in range(m):
                for l in range(L):
                    acc[l] += 0.5 * (Qux[t, i, l] * Kk[t, j, l] + Kk[t, i, l] * Qux[t, j, l])
            if any_exact:
                for t in range(m):
                    for l in range(L):
                        e = 0.5 * (Kk[t, i, l] * Qux[t, j, l] + Qux[t, i, l] * Kk[t, j, l])
                        acc[l] += e if exact[l] else 0.0
                    for s_ in range(m):
                        for l in range(L):
                            e = Kk[t, i, l] * Quu[t, s_, l] * Kk[s_, j, l]
                            acc[l] += e if exact[l] else 0.0
            for l in range(L):
                V[i, j, l] = acc[l]
                V[j, i, l] = acc[l]
        for l in range(L):
            acc[l] = Qx[i, l]
        for t in range(m):
            for l in range(L):
                acc[l] += 0.5 * (Qux[t, i, l] * kk[t, l] + Kk[t, i, l] * Qu[t, l])
        if any_exact:
            for t in range(m):
                for l in range(L):
                    e = 0.5 * (Kk[t, i, l] * Qu[t, l] + Qux[t, i, l] * kk[t, l])
                    acc[l] += e if exact[l] else 0.0
                for s_ in range(m):
                    for l in range(L):
                        e = Kk[t, i, l] * Quu[t, s_, l] * kk[s_, l]
                        acc[l] += e if exact[l] else 0.0
        for l in range(L):
            v[i, l] = acc[l]
    for i in range(m):
        for l in range(L):
            dd1[l] += kk[i, l] * Qu[i, l]
        for j in range(m):
            for l in range(L):
                dd2[l] += kk[i, l] * Quu[i, j, l] * kk[j, l]


@njit(**JIT)
def _sweep_block(p0, L, A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2):
    """:func:`_sweep` of problems ``p0 .. p0+L-1`` at once, robot-last: the quadratic model
    and the value function in SIMD lanes, each lane's feedback by :func:`_feedback`."""
    N, n, m = U.shape[1], B.shape[2], B.shape[3]
    V, VA, Qxx, a = np.empty((n, n, L)), np.empty((n, n, L)), np.empty((n, n, L)), np.empty((n, n, L))
    VB, b, Quu, Qux = np.empty((n, m, L)), np.empty((n, m, L)), np.empty((m, m, L)), np.empty((m, n, L))
    v, vn, g, Qx, Qu = (
        np.empty((n, L)),
        np.empty((n, L)),
        np.empty((n, L)),
        np.empty((n, L)),
        np.empty((m, L)),
    )
    Kk, kk = np.empty((m, n, L)), np.empty((m, L))
    acc, reg, dd1, dd2 = np.empty(L), np.empty(L), np.zeros(L), np.zeros(L)
    exact = np.empty(L, dtype=np.bool_)
    quu1, qu1, qux1 = np.empty((m, m)), np.empty(m), np.empty((m, n))
    work = _feedback_work(m)
    for l in range(L):
        for i in range(n):
            v[i, l] = lx[p0 + l, N, i]
            for j in range(n):
                V[i, j, l] = lxx[p0 + l, N, i, j]
    _gather_step(p0, L, -1, A, B, lx, lu, lxx, luu, lux, gaps, a, b, g, Qx, Qu, Qxx, Quu, Qux)
    for k in range(N - 1, -1, -1):
        _gather_step(p0, L, k, A, B, lx, lu, lxx, luu, lux, gaps, a, b, g, Qx, Qu, Qxx, Quu, Qux)
        _q_block(V, v, a, b, g, Qx, Qu, Qxx, Quu, Qux, VA, VB, vn)
        for l in range(L):
            p = p0 + l
            for i in range(m):
                qu[p, k, i] = qu1[i] = Qu[i, l]
                for j in range(m):
                    quu1[i, j] = Quu[i, j, l]
                for j in range(n):
                    qux1[i, j] = Qux[i, j, l]
            if k == N - 1:  # regularisation relative to the scale of Q_uu at the last step
                scale = 0.0
                for i in range(m):
                    scale += quu1[i, i]
                scale = abs(scale / m)
                reg[l] = mu[p] * (scale if scale > 0.0 else 1.0)
            exact[l] = _feedback(p, k, quu1, qu1, qux1, U, lb, ub, limited, reg[l], mode, K, kff, work)
            for i in range(m):
                kk[i, l] = kff[p, k, i]
                for j in range(n):
                    Kk[i, j, l] = K[p, k, i, j]
        _value_block(Qx, Qu, Qxx, Quu, Qux, Kk, kk, exact, V, v, acc, dd1, dd2)
    for l in range(L):
        d1[p0 + l] = dd1[l]
        d2[p0 + l] = dd2[l]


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
    """:func:`backward_serial` with the problems spread over threads in blocks of up to
    :data:`BLOCK_PROBLEMS`, each block swept at once in SIMD lanes (:func:`_sweep_block`)."""
    P = B.shape[0]
    chunks = min(P, max(2, (P + BLOCK_PROBLEMS - 1) // BLOCK_PROBLEMS))  # a block per thread at least
    for c in prange(chunks):
        lo, hi = c * P // chunks, (c + 1) * P // chunks
        _sweep_block(
            lo, hi - lo, A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2
        )
