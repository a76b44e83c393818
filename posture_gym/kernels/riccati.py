"""The ILQR backward pass, compiled: a Riccati sweep per problem with box-limited controls.

Generic: it sees the linearised dynamics ``A_k`` (n, n), ``B_k`` (n, m) (or, for a
chain's semi-implicit Euler step, computes them itself: :func:`backward`'s ``euler``), the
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

import functools

import numpy as np
from numba import njit

from posture_gym.kernels import kernel_array
from posture_gym.kernels.box_qp import box_qp, factor_free
from posture_gym.kernels.dynamics import JIT, ChainData, cholesky_solve
from posture_gym.kernels.ilqr_blocks import euler_jacobians_range
from posture_gym.kernels.riccati_blocks import BOX_QP, CLAMP, LANES, sweep_block
from posture_gym.kernels.threads import run, shares

__all__ = ["BOX_QP", "CLAMP", "LANES", "MIN_LANES", "NO_EULER", "backward", "pieces", "sweep_each"]


@njit(**JIT)
def sweep_each(lo, hi, A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2):
    """The backward pass of problems ``lo:hi``, one after the other (arguments as
    :func:`backward`)."""
    for p in range(lo, hi):
        N, n, m = U.shape[1], B.shape[2], B.shape[3]
        V = lxx[p, lxx.shape[1] - 1].copy()  # the terminal Hessian: last, in either layout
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
            kx, ku = min(k, lxx.shape[1] - 2), min(k, luu.shape[1] - 1)  # a constant Hessian: one step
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
                    Qxx[i, j] = lxx[p, kx, i, j]
            for i in range(m):
                Qu[i] = lu[p, k, i]
                for j in range(m):
                    Quu[i, j] = luu[p, ku, i, j]
                for j in range(n):
                    Qux[i, j] = lux[p, ku, i, j]
            for t in range(n):
                vt = vn[t]
                for i in range(n):
                    ati = a[t, i]
                    Qx[i] += ati * vt
                    for j in range(i, n):  # the upper triangle: the value function reads no more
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
            use_qp = mode[p] == BOX_QP and limited
            if use_qp:
                for i in range(m):
                    lower[i] = lb[i] - U[p, k, i]
                    upper[i] = ub[i] - U[p, k, i]
                    x_qp[i] = kff[p, k, i]  # warm start: the last iteration's step
                box_qp(Quu, Qu, lower, upper, reg, x_qp, free, chol, inv_diag, g, dx, xc, scratch)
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
                factor_free(Quu, free, reg, chol, inv_diag)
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
            exact = use_qp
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


MIN_LANES = 8
"""A thread's share of fewer problems sweeps them one at a time (:func:`sweep_each`): a
block pays its loop set-ups a step whatever its width, which at a few lanes costs more
than it gains (measured per problem-step on one thread: 2.04 us in a block of 4 against
1.27 one at a time, 1.39 in a block of 8 against 1.56)."""


def pieces(P: int, threads: int = 1) -> list[list[tuple[int, int, bool]]]:
    """How ``P`` problems sweep on ``threads`` threads: a list per thread of ``(lo, hi,
    block)``: problems ``lo:hi`` in one block of lanes (at most ``LANES``, at least
    ``MIN_LANES`` problems) or, where ``block`` is false, one at a time. The threads take
    near-equal contiguous shares (at most one a problem)."""
    plan = []
    for lo, hi in shares(P, min(threads, P)):
        if hi - lo < MIN_LANES:
            plan.append([(lo, hi, False)])
        else:
            plan.append([(a + lo, b + lo, True) for a, b in shares(hi - lo, -(-(hi - lo) // LANES))])
    return plan


_SHARED_ARGUMENTS = (9, 10, 11)
"""The positions of :func:`backward`'s arguments that are not per problem (``lb, ub, limited``)."""


def _checked_euler(euler, u_shape: tuple, n: int) -> tuple:
    """``euler`` as the kernels take it (float ``dt``, bool ``held_start``, contiguous
    float64 ``X`` and ``F``), or ``ValueError`` where its shapes disagree with the
    problems' (``u_shape`` (P, N, m), ``n`` states): the kernels do not check bounds."""
    chain, X, F, dt, held_start = euler
    (P, N, m), X, F = u_shape, kernel_array(X), kernel_array(F)
    if X.ndim != 3 or X.shape[0] != P or X.shape[1] < (1 if held_start else N) or X.shape[2] != n:
        raise ValueError(
            f"euler's X must be ({P}, {1 if held_start else N}+, {n}) states, got shape {X.shape}"
        )
    if F.shape != (P, 2):
        raise ValueError(f"euler's F must be ({P}, 2) forces, got shape {F.shape}")
    if not isinstance(chain, ChainData):
        raise ValueError(f"euler's chain must be a ChainData (a model's .data), got {type(chain).__name__}")
    shapes = [np.shape(a) for a in chain[:5]]
    if shapes != [(m, m), (m, m), (m,), (m,), (m,)] or 2 * m != n:
        raise ValueError(f"euler's chain must have {m} links for {m} controls, got arrays of shapes {shapes}")
    chain = ChainData(*(kernel_array(a) for a in chain[:5]), float(chain.gravity), float(chain.total_mass))
    return chain, X, F, float(dt), bool(held_start)


def _sweep_pieces(share, args, euler) -> None:
    for lo, hi, block in share:
        if block:
            sweep_block(lo, hi - lo, *args, *euler)
        elif euler[1].shape[0] == 0:  # no states: A and B given
            sweep_each(lo, hi, *args)
        else:  # a few problems, one at a time: their Jacobians written out for them
            sweep_each(0, hi - lo, *_linearized(args, euler, lo, hi))


def _linearized(args, euler, lo, hi) -> list:
    """``args`` of problems ``lo:hi``, with their ``A`` and ``B`` from ``euler``: the
    linearisation's kernel (:func:`~posture_gym.kernels.ilqr_blocks.euler_jacobians_range`)
    rather than the per-problem sweep's own, which would compile the chain's derivatives
    into it a second time (10 s)."""
    chain, X, F, dt, held_start = euler
    lx, lu, U = args[2], args[3], args[8]
    P, steps, n, m = hi - lo, 1 if held_start else U.shape[1], lx.shape[2], lu.shape[2]
    rows = P * steps
    A, B = np.empty((rows, n, n)), np.empty((rows, n, m))
    x = np.ascontiguousarray(X[lo:hi, :steps]).reshape(rows, n)
    u = np.ascontiguousarray(U[lo:hi, :steps]).reshape(rows, m)
    euler_jacobians_range(chain, x, u, np.repeat(F[lo:hi], steps, axis=0), dt, A, B, 0, rows)
    sliced = [a if i in _SHARED_ARGUMENTS else a[lo:hi] for i, a in enumerate(args)]
    sliced[0], sliced[1] = A.reshape(P, steps, n, n), B.reshape(P, steps, n, m)
    return sliced


NO_EULER = (
    ChainData(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), np.zeros(1), np.zeros(1), 0.0, 0.0),
    np.zeros((0, 1, 1)),
    np.zeros((0, 2)),
    0.0,
    False,
)
""":func:`backward`'s ``euler`` when the sweep reads ``A`` and ``B``: no states (the
kernels' one signature takes a chain and states whether they use them or not)."""


def backward(
    A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2, threads=1, euler=None
):
    """The backward pass of every problem (see the module docstring).

    In: ``A`` (P, N, n, n), ``B`` (P, N, n, m) (or one step, (P, 1, ...), for all),
    ``lx`` (P, N+1, n), ``lu`` (P, N, m),
    ``lxx`` (P, N+1, n, n), ``luu`` (P, N, m, m), ``lux`` (P, N, m, n) (or, for Hessians
    constant along the trajectory, one running step and the terminal one: (P, 2, n, n),
    (P, 1, m, m), (P, 1, m, n)), ``gaps`` (P, N, n),
    the nominal controls ``U`` (P, N, m), the box ``lb``, ``ub`` (m,) if ``limited``,
    ``mu`` (P,) and each problem's box rule ``mode`` (P,). ``kff`` (P, N, m) is read as the box QP's warm
    start. Out: gains ``K`` (P, N, m, n), steps ``kff``, the control gradients ``qu``
    (P, N, m) (``Q_u`` at the nominal: the box QP's KKT residual), and the predicted cost change
    terms ``d1 = sum k' Q_u`` and ``d2 = sum k' Q_uu k`` (P,).

    ``euler``: ``(chain, X, F, dt, held_start)``, the dynamics a semi-implicit Euler step
    of ``dt`` of the chain (its :class:`~posture_gym.kernels.dynamics.ChainData`, of m
    links) along the states ``X`` (P, N+1, n) and ``U``, under the forces ``F`` (P, 2) at
    the push point (``held_start``: at ``X[:, 0]`` and ``U[:, 0]`` for every step); ``A``
    and ``B`` are then not read. A block of problems computes each step's ``A`` and ``B``
    in its lanes, bit for bit the linearisation's: writing 96 numbers a step and problem
    out and gathering them back into the lanes took about a third of the sweep. A share
    swept one problem at a time gets them written out for it. Raises ``ValueError`` for
    an ``euler`` whose shapes disagree with the problems'.

    The problems are shared among ``threads`` Python threads
    (:mod:`posture_gym.kernels.threads`); a share sweeps in blocks of lanes
    (:func:`~posture_gym.kernels.riccati_blocks.sweep_block`) or, if small, one problem at
    a time (:func:`sweep_each`), which compute the same (see :func:`pieces`).
    """
    euler = NO_EULER if euler is None else _checked_euler(euler, U.shape, lx.shape[2])
    args = (A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2)
    run([functools.partial(_sweep_pieces, share, args, euler) for share in pieces(U.shape[0], threads)])
