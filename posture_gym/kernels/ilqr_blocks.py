"""The ILQR's linearisation and closed-loop rollouts for a block of rows at once.

:func:`~posture_gym.kernels.dynamics.derivatives_one` differentiates one robot's
accelerations, with 4x4 products too short for SIMD lanes. Here the same formulas run on a
block of up to :data:`~posture_gym.kernels.blocks.LANES` rows (robots, or the steps of
trajectories) laid out robot-last, as :mod:`posture_gym.kernels.blocks` does for the
env's step: every array has the row as its last, contiguous axis and every innermost loop
runs over the block's lanes. Each formula is the per-robot one, operation for operation
in the same order, so a lane computes what the per-robot body computes, bit for bit (the
tests hold them equal).

:func:`euler_jacobians_range` is the ILQR's linearisation of the semi-implicit Euler
step (:func:`~posture_gym.kernels.integrators.euler_jacobians_serial`'s formulas): rows
are gathered into the lanes, the Jacobians scattered back. :func:`feedback_rollout_range`
is the line search's closed-loop rollouts
(:func:`~posture_gym.kernels.integrators.feedback_rollout_serial`'s): every candidate's
feedback law in its lane, the dynamics of the block's candidates together.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from posture_gym.kernels.blocks import (
    LANES,
    block_work,
    cholesky_solve_block,
    euler_block,
    rk4_block,
    state_derivative_block,
)
from posture_gym.kernels.dynamics import COS, DDPHI, DPHI, INVD, SIN, W2
from posture_gym.kernels.integrators import (
    EULER,
    euler_jacobians_from,
    feedback_rollout_robots,
)
from posture_gym.kernels.options import JIT

FEW_CANDIDATES = 7
"""Fewer candidates than this roll out robot by robot (a converged solve's line search
tries one step at a time): a block of a few lanes pays its loops' set-up, and the
per-robot body computes the same (measured per candidate-step on one thread: 0.25 us
robot by robot at any count; in a block 0.33 us at 4 candidates, 0.27 at 6, 0.20 at 8)."""

MABS, DABS, INV, Y, G = range(5)
"""Matrices of the block's work array ``mats`` (5, n, n, LANES)."""


@njit(**JIT)
def _inverse_and_products(ch, v, chol, mats, col, t):
    """``M_abs``, ``D``, ``M_abs^-1`` (from the factor ``chol``) and ``Y = M_abs^-1 D`` of
    every lane into ``mats``."""
    n, L = col.shape
    m_abs, d_abs, inv, y = mats[MABS], mats[DABS], mats[INV], mats[Y]
    c, s = v[COS], v[SIN]
    for j in range(n):
        for k in range(n):
            cjk = ch.inertia[j, k]
            for l in range(L):
                m_abs[j, k, l] = cjk * (c[j, l] * c[k, l] + s[j, l] * s[k, l])
                d_abs[j, k, l] = cjk * (s[j, l] * c[k, l] - c[j, l] * s[k, l])
    inv_diag = v[INVD]
    for cc in range(n):  # M_abs^-1, column by column
        for i in range(n):
            for l in range(L):
                col[i, l] = 1.0 if i == cc else 0.0
        cholesky_solve_block(chol, inv_diag, col, t)
        for i in range(n):
            for l in range(L):
                inv[i, cc, l] = col[i, l]
    for i in range(n):
        for cc in range(n):
            for l in range(L):
                t[l] = 0.0
            for k in range(n):
                for l in range(L):
                    t[l] += inv[i, k, l] * d_abs[k, cc, l]
            for l in range(L):
                y[i, cc, l] = t[l]


@njit(**JIT)
def _joint_space(g, work, out, t):
    """``out = -T g S`` for every lane (``reverse_cumsum_columns`` then
    ``difference_rows(., -1)`` of :mod:`posture_gym.kernels.dynamics`); ``work`` (n, n, L)."""
    n, L = g.shape[0], g.shape[2]
    for i in range(n):
        for l in range(L):
            t[l] = 0.0
        for cc in range(n - 1, -1, -1):
            for l in range(L):
                t[l] += g[i, cc, l]
                work[i, cc, l] = t[l]
    for i in range(n - 1, -1, -1):
        for cc in range(n):
            for l in range(L):
                out[i, cc, l] = -1.0 * (work[i, cc, l] - work[i - 1, cc, l] if i > 0 else work[i, cc, l])


@njit(**JIT)
def derivatives_block(ch, x, tau, fx, fy, xdot, ry, d_q, d_dq, d_tau, v, chol, acc, mats, col):
    """``dx/dt`` (2n, L), the vertical reactions and the acceleration Jacobians ``d_q``,
    ``d_dq``, ``d_tau`` (n, n, L) of every lane
    (:func:`~posture_gym.kernels.dynamics.derivatives_one`)."""
    n, L = tau.shape
    state_derivative_block(ch, x, tau, fx, fy, xdot, ry, v, chol, acc)
    _inverse_and_products(ch, v, chol, mats, col, acc[0])
    m_abs, d_abs, inv, y, g = mats[MABS], mats[DABS], mats[INV], mats[Y], mats[G]
    ddphi, w2, dphi = v[DDPHI], v[W2], v[DPHI]
    diag, t = col, acc[0]
    for j in range(n):
        gb, lever = ch.gravity * ch.moments[j], ch.push_levers[j]
        for l in range(L):
            t[l] = -gb * v[SIN, j, l]
            t[l] += lever * (v[COS, j, l] * fx[l] + v[SIN, j, l] * fy[l])
        for k in range(n):
            for l in range(L):
                t[l] += m_abs[j, k, l] * w2[k, l] - d_abs[j, k, l] * ddphi[k, l]
        for l in range(L):
            diag[j, l] = t[l]
    for i in range(n):  # d ddq / d q = -T g_phi S
        for j in range(n):
            for l in range(L):
                g[i, j, l] = (
                    y[i, j, l] * ddphi[j, l] + inv[i, j, l] * diag[j, l] - (w2[i, l] if i == j else 0.0)
                )
    _joint_space(g, m_abs, d_q, t)
    for i in range(n):  # d ddq / d dq = -T g_dphi S
        for j in range(n):
            for l in range(L):
                g[i, j, l] = 2.0 * y[i, j, l] * dphi[j, l]
    _joint_space(g, m_abs, d_dq, t)
    for i in range(n - 1, -1, -1):  # d ddq / d tau = T M_abs^-1 T'
        for cc in range(n):
            for l in range(L):
                g[i, cc, l] = 1.0 * (inv[i, cc, l] - inv[i - 1, cc, l] if i > 0 else inv[i, cc, l])
    for i in range(n):
        for cc in range(n - 1, -1, -1):
            for l in range(L):
                d_tau[i, cc, l] = g[i, cc, l] - g[i, cc - 1, l] if cc > 0 else g[i, cc, l]


@njit(**JIT)
def euler_jacobians_range(ch, X, U, F, dt, A, Bm, lo, hi):
    """Jacobians ``A = dx+/dx`` (B, 2n, 2n) and ``Bm = dx+/du`` (B, 2n, n) of semi-implicit
    Euler steps of rows ``lo:hi`` of ``X`` (B, 2n), ``U`` (B, n), ``F`` (B, 2), in blocks."""
    n = U.shape[1]
    count = hi - lo
    blocks = max(1, (count + LANES - 1) // LANES)
    for c in range(blocks):
        b0, b1 = lo + c * count // blocks, lo + (c + 1) * count // blocks
        L = b1 - b0
        v, chol, acc, stage = block_work(n, L)
        mats, d = np.empty((5, n, n, L)), np.empty((3, n, n, L))
        x, tau, fx, fy, col = (
            np.empty((2 * n, L)),
            np.empty((n, L)),
            np.empty(L),
            np.empty(L),
            np.empty((n, L)),
        )
        for l in range(L):
            r = b0 + l
            for i in range(2 * n):
                x[i, l] = X[r, i]
            for i in range(n):
                tau[i, l] = U[r, i]
            fx[l], fy[l] = F[r, 0], F[r, 1]
        derivatives_block(ch, x, tau, fx, fy, stage[0], acc[1], d[0], d[1], d[2], v, chol, acc, mats, col)
        fq, fv, fu = d[0], d[1], d[2]
        for l in range(L):
            euler_jacobians_from(dt, fq[:, :, l], fv[:, :, l], fu[:, :, l], A[b0 + l], Bm[b0 + l])


@njit(inline="always", **JIT)
def euler_jacobians_block(dt, fq, fv, fu, aT, bT):
    """:func:`~posture_gym.kernels.integrators.euler_jacobians_from` in lanes, transposed:
    from the acceleration Jacobians ``fq, fv, fu`` (n, n, L), ``aT`` (2n, 2n, L) receives
    ``A'`` and ``bT`` (n, 2n, L) ``B'`` of every lane (the layout of the Riccati blocks'
    sweep, which calls it), each entry by its operations, in their order."""
    m, L = fq.shape[0], fq.shape[2]
    n = 2 * m
    for i in range(m):  # dv+/dx = [dt fq, I + dt fv], dv+/du = dt fu
        for j in range(m):
            for l in range(L):
                aT[j, m + i, l] = dt * fq[i, j, l]
                aT[m + j, m + i, l] = dt * fv[i, j, l] + (1.0 if i == j else 0.0)
                bT[j, m + i, l] = dt * fu[i, j, l]
    for i in range(m):  # dq+/dx = [I, 0] + dt dv+/dx, dq+/du = dt dv+/du
        for j in range(n):
            for l in range(L):
                aT[j, i, l] = dt * aT[j, m + i, l] + (1.0 if i == j else 0.0)
        for j in range(m):
            for l in range(L):
                bT[j, i, l] = dt * bT[j, m + i, l]


@njit(**JIT)
def _feedback_block(U, kff, K, X, ps, al, k, x, lb, ub, dx, fb, tau, Un, b0):
    """Step ``k``'s controls of the block's candidates (lanes), each its problem ``ps[l]``'s
    feedback law with step length ``al[l]``, into ``tau`` and ``Un[b0 + l, k]``:
    ``integrators.feedback_control``'s sums, in its order, over
    the lanes (one lane at a time, its loops of eight products did not vectorise)."""
    n, d, L = tau.shape[0], x.shape[0], x.shape[1]
    for l in range(L):
        p = ps[l]
        for j in range(d):
            dx[j, l] = x[j, l] - X[p, k, j]
    for i in range(n):
        for l in range(L):
            fb[l] = 0.0
        for j in range(d):
            for l in range(L):
                fb[l] += K[ps[l], k, i, j] * dx[j, l]
        for l in range(L):
            p = ps[l]
            u = U[p, k, i] + al[l] * kff[p, k, i]
            u += fb[l]
            if u > ub[i]:
                u = ub[i]
            elif u < lb[i]:
                u = lb[i]
            tau[i, l] = u
            Un[b0 + l, k, i] = u


@njit(**JIT)
def feedback_rollout_range(ch, scheme, h, X0, F, X, U, K, kff, alpha, src, gaps, lb, ub, Xn, Un, lo, hi):
    """Candidates ``lo:hi`` of :func:`~posture_gym.kernels.integrators.feedback_rollout_serial`
    (same arguments), in blocks of lanes."""
    if hi - lo < FEW_CANDIDATES:  # loops of a lane or two pay their set-up: the per-robot body
        feedback_rollout_robots(ch, scheme, h, X0, F, X, U, K, kff, alpha, src, gaps, lb, ub, Xn, Un, lo, hi)
        return
    N, n = U.shape[1], U.shape[2]
    count = hi - lo
    blocks = max(1, (count + LANES - 1) // LANES)
    closing = gaps.shape[0] > 0
    for c in range(blocks):
        b0, b1 = lo + c * count // blocks, lo + (c + 1) * count // blocks
        L = b1 - b0
        v, chol, acc, stage = block_work(n, L)
        x, nxt, tau = np.empty((2 * n, L)), np.empty((2 * n, L)), np.empty((n, L))
        fx, fy, hs, ry = np.empty(L), np.empty(L), np.full(L, h), np.empty(L)
        dx, fb, ps, al = np.empty((2 * n, L)), np.empty(L), np.empty(L, dtype=np.intp), np.empty(L)
        for l in range(L):
            p = src[b0 + l]
            ps[l], al[l] = p, alpha[b0 + l]
            fx[l], fy[l] = F[p, 0], F[p, 1]
            for j in range(2 * n):
                x[j, l] = X0[p, j]
                Xn[b0 + l, 0, j] = X0[p, j]
        for k in range(N):
            _feedback_block(U, kff, K, X, ps, al, k, x, lb, ub, dx, fb, tau, Un, b0)
            if scheme == EULER:
                euler_block(ch, x, tau, fx, fy, h, nxt, stage[0], ry, v, chol, acc)
            else:
                rk4_block(ch, x, tau, fx, fy, hs, nxt, ry, v, chol, acc, stage)
            for l in range(L):
                cand = b0 + l
                p, a = src[cand], alpha[cand]
                for j in range(2 * n):
                    if closing and a != 1.0:
                        nxt[j, l] -= (1.0 - a) * gaps[p, k, j]
                    x[j, l] = nxt[j, l]
                    Xn[cand, k + 1, j] = nxt[j, l]
