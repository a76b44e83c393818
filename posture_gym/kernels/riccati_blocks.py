"""The ILQR backward pass for a block of problems at once, laid out for SIMD lanes.

:func:`posture_gym.kernels.riccati` sweeps one problem at a time, whose 8x8 and 4x8
products are too short for vector registers. Here a block of up to :data:`LANES`
problems sweeps together, structure-of-arrays: every work array has the problem as its
last, contiguous axis (``V[i, j, l]`` is entry ``(i, j)`` of problem ``l``'s value
Hessian), and every innermost loop runs over the block's lanes with a runtime trip
count, which LLVM spreads over vector registers (as :mod:`posture_gym.kernels.blocks`
does for the env's step).

Each formula is the per-problem sweep's, operation for operation in the same order, so
a lane computes what :func:`~posture_gym.kernels.riccati.sweep_each` computes (the tests
hold them equal). The step's inputs are gathered into the lanes once per step (the
quantities ``Q_x .. Q_ux`` start as the cost's derivatives, so their gather is their
initialisation), the gains scattered back. A problem whose box rule is the box QP
solves its QP on its own (:func:`~posture_gym.kernels.box_qp.box_qp`, iterative, with
its own active set), its lane's factor replaced by the QP's.

For the semi-implicit Euler step of a chain (:func:`~posture_gym.kernels.riccati.backward`'s
``euler``), the step's ``A'`` and ``B'`` are computed in the lanes
(``_euler_jacobians``), not gathered: the linearisation wrote 96 numbers a problem and
step that the sweep then copied back into the lanes one lane at a time, and the copy
alone was a third of the sweep (500 steps of 25 problems on one thread: 8.1 against 11.4
ms without it). The ILQR's 50 problems, 3 iterations, took 0.85x the time (best of six
interleaved runs). The price is compilation: the chain's derivatives compile into the
sweep, 23 against 11 s for it alone on an empty cache. A thread's share swept one problem
at a time (:func:`~posture_gym.kernels.riccati.sweep_each`) reads ``A`` and ``B``
written out for it instead: its own derivatives would have cost it 10 s more.

The helpers are ordinary compiled functions, not inlined: one call covers a block, so
the call costs little against its work, and inlined they compiled slower (the sweep
15.5 against 11.7-13.0 s; :mod:`posture_gym.kernels.options`). They inline the block
Cholesky factor and solve of :mod:`posture_gym.kernels.blocks`. The exception
is ``_times``, called about 200 times a step on views of the work arrays: each call
(its views' reference counts) cost about as much as its work in blocks of under 64
problems. Inlined, a 500-step sweep on one thread takes 1.04 against 1.35 us a
problem-step in a block of 25 problems, 1.78 against 2.49 in one of 16 and 0.87 against
1.00 in one of 64 (bit for bit the same; 2 s more compilation).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from posture_gym.kernels.blocks import block_work, cholesky_block, cholesky_solve_block
from posture_gym.kernels.box_qp import box_qp
from posture_gym.kernels.ilqr_blocks import derivatives_block, euler_jacobians_block
from posture_gym.kernels.options import JIT

LANES = 128
"""Problems per block at most (a batch splits into near-equal blocks, at least one a
thread): each innermost loop's set-up (the run-time checks that its arrays do not overlap)
is paid once a loop, so longer loops pay: measured per problem-step on one thread, 0.92 us
in blocks of 32, 0.83 in blocks of 128 (the per-problem sweep 1.0-1.2). A block's work
arrays (about 20 of (8, 8, 128) doubles at most) stay in the L2 cache."""

TILE = 16
"""Lanes a copy between the problem-major arrays and the lanes moves at a time
(``_gather``): 16 took 0.48 us a lane and step against 0.64 for 4 and 0.86 a
problem at a time (500 steps of 25 or 128 problems, from the L3 cache)."""

PAD = 16
"""A block's lane count rounds up to a multiple of this, the idle lanes computing zeros:
LLVM's vector loops over the lanes run 16 at a time (AVX-512's 8 doubles, unrolled
twice), and a remainder runs one lane at a time."""

CLAMP, BOX_QP = 0, 1
"""Box rules of the backward pass (as :mod:`posture_gym.kernels.riccati`)."""


@njit(**JIT)
def _hessians(p0, L, kx, ku, lxx, luu, lux, Hxx, Huu, Hux):
    """The cost's Hessians of steps ``kx`` (``Q_xx``: its upper triangle, all the sweep
    reads) and ``ku`` (``Q_uu``, ``Q_ux``) of problems ``p0:p0 + L`` into the lanes,
    :data:`TILE` lanes at a time."""
    n, m = Hux.shape[1], Hux.shape[0]
    for l0 in range(0, L, TILE):
        l1 = min(l0 + TILE, L)
        for i in range(n):
            for j in range(i, n):
                for l in range(l0, l1):
                    Hxx[i, j, l] = lxx[p0 + l, kx, i, j]
        for i in range(m):
            for j in range(m):
                for l in range(l0, l1):
                    Huu[i, j, l] = luu[p0 + l, ku, i, j]
            for j in range(n):
                for l in range(l0, l1):
                    Hux[i, j, l] = lux[p0 + l, ku, i, j]


@njit(**JIT)
def _gather(p0, L, k, A, B, dynamics, lx, lu, gaps, U, Hxx, Huu, Hux, a, b, g, u, Qx, Qu, Qxx, Quu, Qux):
    """Step ``k`` of problems ``p0:`` into the lanes: with ``dynamics``, ``A', B'`` (into
    ``a``, ``b``; else :func:`_euler_jacobians` computed them there), the defects, the
    nominal controls and the cost's derivatives as the start of ``Q_x .. Q_ux`` (the
    Hessians from their lanes, ``Hxx .. Hux``).

    A problem's step is contiguous, a lane's entry is not: the copy goes :data:`TILE` lanes
    at a time, so that the cache lines it reads and writes stay in the L1 cache until
    filled (a problem at a time, each lane's write a separate line, it took about twice as
    long)."""
    W, n, m = a.shape[2], a.shape[0], b.shape[0]
    kk = min(k, A.shape[1] - 1)
    for l0 in range(0, L, TILE):
        l1 = min(l0 + TILE, L)
        for i in range(n):
            if dynamics:
                for j in range(n):
                    for l in range(l0, l1):
                        a[j, i, l] = A[p0 + l, kk, i, j]  # transposed: A'
                for j in range(m):
                    for l in range(l0, l1):
                        b[j, i, l] = B[p0 + l, kk, i, j]  # transposed: B'
            for l in range(l0, l1):
                g[i, l] = gaps[p0 + l, k, i]
                Qx[i, l] = lx[p0 + l, k, i]
        for i in range(m):
            for l in range(l0, l1):
                u[i, l] = U[p0 + l, k, i]
                Qu[i, l] = lu[p0 + l, k, i]
    for i in range(n):
        for j in range(i, n):  # the upper triangle: all the sweep reads
            for l in range(W):
                Qxx[i, j, l] = Hxx[i, j, l]
    for i in range(m):
        for j in range(m):
            for l in range(W):
                Quu[i, j, l] = Huu[i, j, l]
        for j in range(n):
            for l in range(W):
                Qux[i, j, l] = Hux[i, j, l]


@njit(**JIT)
def _euler_jacobians(ch, p0, L, k, X, U, F, dt, work, a, b):
    """The semi-implicit Euler step's ``A', B'`` of step ``k`` of problems ``p0:p0 + L``
    (states ``X``, controls ``U``, the push point's forces ``F`` (P, 2)), computed in the
    lanes into ``a``, ``b``: :func:`~posture_gym.kernels.ilqr_blocks.derivatives_block`
    and :func:`~posture_gym.kernels.ilqr_blocks.euler_jacobians_block`, the linearisation's
    formulas in lanes, so that they are its bit for bit. The idle lanes compute the
    block's first problem and are then zeroed. ``work``: the arrays of ``_euler_work``."""
    x, tau, fx, fy, xdot, v, chol, acc, mats, d, col = work
    W, n, m = a.shape[2], x.shape[0], tau.shape[0]
    for l in range(W):
        p = p0 + l if l < L else p0
        for i in range(n):
            x[i, l] = X[p, k, i]
        for i in range(m):
            tau[i, l] = U[p, k, i]
        fx[l], fy[l] = F[p, 0], F[p, 1]
    derivatives_block(ch, x, tau, fx, fy, xdot, acc[1], d[0], d[1], d[2], v, chol, acc, mats, col)
    euler_jacobians_block(dt, d[0], d[1], d[2], a, b)
    for l in range(L, W):
        for i in range(n):
            for j in range(n):
                a[j, i, l] = 0.0
            for j in range(m):
                b[j, i, l] = 0.0


@njit(**JIT)
def _euler_work(m, lanes):
    """The work arrays of ``_euler_jacobians`` for ``lanes`` lanes of an ``m``-link chain."""
    v, chol, acc, stage = block_work(m, lanes)
    x, tau, fx, fy = np.zeros((2 * m, lanes)), np.zeros((m, lanes)), np.zeros(lanes), np.zeros(lanes)
    mats, d, col = np.empty((5, m, m, lanes)), np.empty((3, m, m, lanes)), np.empty((m, lanes))
    return x, tau, fx, fy, stage[0], v, chol, acc, mats, d, col


@njit(**JIT)
def _scatter(p0, L, k, Qu, kb, Kb, qu, kff, K):
    """The step's gains and ``Q_u`` from the first ``L`` lanes into problems
    ``p0:p0 + L``, :data:`TILE` lanes at a time (as :func:`_gather`)."""
    m, n = Kb.shape[0], Kb.shape[1]
    for l0 in range(0, L, TILE):
        l1 = min(l0 + TILE, L)
        for i in range(m):
            for l in range(l0, l1):
                qu[p0 + l, k, i] = Qu[i, l]
                kff[p0 + l, k, i] = kb[i, l]
            for j in range(n):
                for l in range(l0, l1):
                    K[p0 + l, k, i, j] = Kb[i, j, l]


@njit(inline="always", **JIT)
def _times(out, left, right, L, start):
    """``out[l] = start + sum_t left[t, l] right[t, l]`` (``start`` None: ``out[l]``, else 0),
    the terms added in the order of ``t``, four a pass so that the sum stays in a register
    (one chained expression is the sequential sum, rounding for rounding)."""
    count = left.shape[0]
    if start:
        for l in range(L):
            out[l] = 0.0
    t = 0
    while t + 4 <= count:
        l0, l1, l2, l3 = left[t], left[t + 1], left[t + 2], left[t + 3]
        r0, r1, r2, r3 = right[t], right[t + 1], right[t + 2], right[t + 3]
        for l in range(L):
            out[l] = (((out[l] + l0[l] * r0[l]) + l1[l] * r1[l]) + l2[l] * r2[l]) + l3[l] * r3[l]
        t += 4
    while t < count:
        lt, rt = left[t], right[t]
        for l in range(L):
            out[l] += lt[l] * rt[l]
        t += 1


@njit(**JIT)
def _expand(V, v, aT, bT, g, vn, VAT, VBT, Qx, Qu, Qxx, Quu, Qux):
    """The quadratic model of the step: ``Q_* += `` the propagated value function.

    ``aT``, ``bT`` hold ``A'``, ``B'``, and ``VAT``, ``VBT`` receive ``(V A)'``, ``(V B)'``,
    so that every sum runs over rows. Every entry's terms are added in the per-problem
    sweep's order (over the shared index, ascending), four a pass (:func:`_times`).
    """
    L = aT.shape[2]
    n, m = aT.shape[0], bT.shape[0]
    for i in range(n):
        for l in range(L):
            vn[i, l] = v[i, l]
        _times(vn[i], V[i], g, L, False)
    for i in range(n):  # VA = V A, VB = V B
        for j in range(n):
            _times(VAT[j, i], V[i], aT[j], L, True)
        for j in range(m):
            _times(VBT[j, i], V[i], bT[j], L, True)
    for i in range(n):  # Q_x += A' vn, Q_xx += A' VA (upper triangle: all the value function reads)
        _times(Qx[i], aT[i], vn, L, False)
        for j in range(i, n):
            _times(Qxx[i, j], aT[i], VAT[j], L, False)
    for i in range(m):  # Q_u += B' vn, Q_uu += B' VB, Q_ux += B' VA
        _times(Qu[i], bT[i], vn, L, False)
        for j in range(m):
            _times(Quu[i, j], bT[i], VBT[j], L, False)
        for j in range(n):
            _times(Qux[i, j], bT[i], VAT[j], L, False)


@njit(**JIT)
def _clamped(u, Qu, Quu, lb, ub, limited, reg, free, chol, inv_diag, kb, t):
    """The clamping rule in every lane: free channels, the factor of ``Q_uu + reg I`` on
    them, and the feed-forward step ``kb``."""
    m, L = u.shape
    for i in range(m):
        span = ub[i] - lb[i]
        if not span < np.inf:
            span = max(1.0, abs(ub[i]) if ub[i] < np.inf else abs(lb[i]))
        for l in range(L):
            held = False
            if limited:  # at a finite bound (within 1e-9 of the box's span), pushed outward
                at_ub = ub[i] < np.inf and u[i, l] >= ub[i] - 1e-9 * span
                at_lb = lb[i] > -np.inf and u[i, l] <= lb[i] + 1e-9 * span
                held = (at_ub and Qu[i, l] < 0.0) or (at_lb and Qu[i, l] > 0.0)
            free[i, l] = not held
    for i in range(m):
        for j in range(m):
            for l in range(L):
                both = free[i, l] and free[j, l]
                diag = 1.0 if i == j else 0.0
                chol[i, j, l] = Quu[i, j, l] + (reg[l] if i == j else 0.0) if both else diag
    cholesky_block(chol, inv_diag, t)
    for i in range(m):
        for l in range(L):
            kb[i, l] = -Qu[i, l] if free[i, l] else 0.0
    cholesky_solve_block(chol, inv_diag, kb, t)


@njit(**JIT)
def _box_qp_lane(l, p, k, u, Qu, Quu, lb, ub, reg, kff, free, chol, inv_diag, kb, s):
    """The box QP of lane ``l`` (problem ``p``) on its own, warm-started from its last
    step; its step, free set and factor into the lane. ``s`` holds the scalar work."""
    H, q, lower, upper, x, fr, ch, inv, g, dx, xc, scratch = s
    m = q.shape[0]
    for i in range(m):
        q[i] = Qu[i, l]
        lower[i] = lb[i] - u[i, l]
        upper[i] = ub[i] - u[i, l]
        x[i] = kff[p, k, i]
        for j in range(m):
            H[i, j] = Quu[i, j, l]
    box_qp(H, q, lower, upper, reg[l], x, fr, ch, inv, g, dx, xc, scratch)
    for i in range(m):
        kb[i, l] = x[i]
        free[i, l] = fr[i]
        inv_diag[i, l] = inv[i]
        for j in range(m):
            chol[i, j, l] = ch[i, j]


@njit(**JIT)
def _gains(chol, inv_diag, free, Qux, Kb, rhs, t):
    """The feedback gains ``K = -Q_uu^-1 Q_ux`` on the free channels (none on held ones)."""
    m, n, L = Qux.shape
    for j in range(n):
        for i in range(m):
            for l in range(L):
                rhs[i, l] = -Qux[i, j, l] if free[i, l] else 0.0
        cholesky_solve_block(chol, inv_diag, rhs, t)
        for i in range(m):
            for l in range(L):
                Kb[i, j, l] = rhs[i, l] if free[i, l] else 0.0


@njit(**JIT)
def _value(Qx, Qu, Qxx, Quu, Qux, Kb, kb, exact, any_exact, V, v, dd1, dd2, t):
    """The value function of the step into ``V, v``, and the predicted-change sums."""
    m, n, L = Qux.shape
    for i in range(n):
        for j in range(i, n):
            for l in range(L):
                t[l] = Qxx[i, j, l]
            for r in range(m):
                for l in range(L):
                    t[l] += 0.5 * (Qux[r, i, l] * Kb[r, j, l] + Kb[r, i, l] * Qux[r, j, l])
            if any_exact:
                for r in range(m):
                    for l in range(L):
                        if exact[l]:
                            t[l] += 0.5 * (Kb[r, i, l] * Qux[r, j, l] + Qux[r, i, l] * Kb[r, j, l])
                    for s in range(m):
                        for l in range(L):
                            if exact[l]:
                                t[l] += Kb[r, i, l] * Quu[r, s, l] * Kb[s, j, l]
            for l in range(L):
                V[i, j, l] = t[l]
                V[j, i, l] = t[l]
        for l in range(L):
            t[l] = Qx[i, l]
        for r in range(m):
            for l in range(L):
                t[l] += 0.5 * (Qux[r, i, l] * kb[r, l] + Kb[r, i, l] * Qu[r, l])
        if any_exact:
            for r in range(m):
                for l in range(L):
                    if exact[l]:
                        t[l] += 0.5 * (Kb[r, i, l] * Qu[r, l] + Qux[r, i, l] * kb[r, l])
                for s in range(m):
                    for l in range(L):
                        if exact[l]:
                            t[l] += Kb[r, i, l] * Quu[r, s, l] * kb[s, l]
        for l in range(L):
            v[i, l] = t[l]
    for i in range(m):
        for l in range(L):
            dd1[l] += kb[i, l] * Qu[i, l]
        for j in range(m):
            for l in range(L):
                dd2[l] += kb[i, l] * Quu[i, j, l] * kb[j, l]


@njit(**JIT)
def sweep_block(
    p0, L, A, B, lx, lu, lxx, luu, lux, gaps, U, lb, ub, limited, mu, mode, K, kff, qu, d1, d2,
    ch, X, F, dt, held_start,
):  # fmt: skip
    """The backward pass of problems ``p0:p0 + L`` together (arguments as
    :func:`~posture_gym.kernels.riccati.sweep_each`, then
    :func:`~posture_gym.kernels.riccati.backward`'s ``euler``: with states, ``X`` of
    more than no rows, the step's Jacobians are computed here and ``A``, ``B`` not read)."""
    N, n, m = U.shape[1], lx.shape[2], lu.shape[2]
    euler = X.shape[0] > 0  # the Jacobians computed here, not read from A and B
    W = -(-L // PAD) * PAD  # lanes: L problems and, up to a multiple of PAD, idle lanes
    V, VA, Qxx, a = np.zeros((n, n, W)), np.zeros((n, n, W)), np.zeros((n, n, W)), np.zeros((n, n, W))
    VB, b = np.zeros((m, n, W)), np.zeros((m, n, W))  # transposed: (V B)', B'
    Quu, chol, Qux, Kb = np.zeros((m, m, W)), np.zeros((m, m, W)), np.zeros((m, n, W)), np.zeros((m, n, W))
    v, vn, Qx, g = np.zeros((n, W)), np.zeros((n, W)), np.zeros((n, W)), np.zeros((n, W))
    u, Qu, kb = np.zeros((m, W)), np.zeros((m, W)), np.zeros((m, W))
    rhs, inv_diag = np.zeros((m, W)), np.zeros((m, W))
    free = np.ones((m, W), dtype=np.bool_)
    reg, dd1, dd2, t = np.zeros(W), np.zeros(W), np.zeros(W), np.zeros(W)
    scalar = (
        np.empty((m, m)), np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.ones(m, dtype=np.bool_),
        np.empty((m, m)), np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m),
    )  # fmt: skip
    Hxx, Huu, Hux = np.zeros((n, n, W)), np.zeros((m, m, W)), np.zeros((m, n, W))
    for i in range(m):  # an idle lane's model: zero but Q_uu = I, so that every step stays zero
        for l in range(L, W):
            Huu[i, i, l] = 1.0
    work = _euler_work(m, W if euler else 1)
    exact = np.zeros(W, dtype=np.bool_)
    for l in range(L):
        exact[l] = mode[p0 + l] == BOX_QP and limited
        for i in range(n):
            v[i, l] = lx[p0 + l, N, i]
            for j in range(n):
                V[i, j, l] = lxx[p0 + l, lxx.shape[1] - 1, i, j]
    any_exact = exact.any()
    held_x = held_u = held_d = -1  # the steps whose Hessians and Jacobians the lanes hold
    for k in range(N - 1, -1, -1):
        kd = 0 if held_start else k  # a held start: one linearisation for every step
        if euler and kd != held_d:
            _euler_jacobians(ch, p0, L, kd, X, U, F, dt, work, a, b)
            held_d = kd
        kx, ku = min(k, lxx.shape[1] - 2), min(k, luu.shape[1] - 1)  # a constant Hessian: one step
        if kx != held_x or ku != held_u:  # gathered when their step changes: once for the paper's
            _hessians(p0, L, kx, ku, lxx, luu, lux, Hxx, Huu, Hux)
            held_x, held_u = kx, ku
        _gather(p0, L, k, A, B, not euler, lx, lu, gaps, U, Hxx, Huu, Hux, a, b, g, u, Qx, Qu, Qxx, Quu, Qux)
        _expand(V, v, a, b, g, vn, VA, VB, Qx, Qu, Qxx, Quu, Qux)
        if k == N - 1:  # regularisation relative to the scale of Q_uu at the last step
            for l in range(L):
                scale = 0.0
                for i in range(m):
                    scale += Quu[i, i, l]
                scale = abs(scale / m)
                reg[l] = mu[p0 + l] * (scale if scale > 0.0 else 1.0)  # no curvature in u: absolute
        _clamped(u, Qu, Quu, lb, ub, limited, reg, free, chol, inv_diag, kb, t)
        if any_exact:
            for l in range(L):
                if exact[l]:
                    _box_qp_lane(l, p0 + l, k, u, Qu, Quu, lb, ub, reg, kff, free, chol, inv_diag, kb, scalar)
        _gains(chol, inv_diag, free, Qux, Kb, rhs, t)
        _value(Qx, Qu, Qxx, Quu, Qux, Kb, kb, exact, any_exact, V, v, dd1, dd2, t)
        _scatter(p0, L, k, Qu, kb, Kb, qu, kff, K)
    for l in range(L):
        d1[p0 + l] = dd1[l]
        d2[p0 + l] = dd2[l]
