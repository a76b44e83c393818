"""Batch-major kernels: the chain's forward dynamics and RK4 step for a block of robots at once.

The per-robot bodies of :mod:`posture_gym.kernels.dynamics` and
:mod:`posture_gym.kernels.integrators` run one robot's 4x4 products, whose loops are
too short for SIMD lanes. Here the same formulas run on a block of :data:`LANES`
robots laid out structure-of-arrays: every array has the robot as its last, contiguous
axis (``x[i, l]`` is state ``i`` of robot ``l``), and every innermost loop runs over
the block's lanes, a constant trip count that LLVM spreads over vector registers.

Each formula is the per-robot one, operation for operation in the same order, so a
lane computes what the per-robot body computes (the tests hold them equal, and the
env's step, which runs here, bit-identical between the single and the vector env).
The small pieces (angles, mass matrix, Cholesky factor and solve) are inlined where they
are used (the block steps here, the Riccati sweep's steps, the env step's outcome); the
block steps (:func:`state_derivative_block`, :func:`rk4_block`, :func:`euler_block`),
which several kernels call, stay ordinary calls, one call a block of robots (measured:
:mod:`posture_gym.kernels.options`).

Work arrays of one block, allocated once per chunk of the batch (:func:`block_work`):
``v`` (VEC_ROWS, n, LANES) the angles and their rows as in the per-robot ``v``,
``chol`` (n, n, LANES) the Cholesky factor of ``M_abs``, ``acc`` (2, LANES) lane
accumulators, ``stage`` (5, 2n, LANES) the RK4 stages and ``ry`` (LANES,).
"""

from __future__ import annotations

from math import sqrt

import numpy as np
from numba import njit

from posture_gym.kernels.dynamics import COS, DDPHI, DPHI, INVD, JIT, PHI, SIN, VEC_ROWS, W2
from posture_gym.kernels.elementary import sincos

LANES = 128
"""Robots per block at most (a batch splits into equal blocks): long enough that each
loop's vector body runs many times against its set-up (measured: 64 robots 133 ns, 128
robots 102 ns a robot's RK4 step), short enough that a block's work arrays stay in L2."""


@njit(**JIT)
def block_work(n, lanes):
    """The work arrays of one block of ``lanes`` robots of an ``n``-link chain (see the
    module's docstring)."""
    v = np.empty((VEC_ROWS, n, lanes))
    chol = np.empty((n, n, lanes))
    acc = np.empty((2, lanes))
    stage = np.empty((5, 2 * n, lanes))
    return v, chol, acc, stage


@njit(inline="always", **JIT)
def angles_block(x, n, v):
    """Absolute angles and rates of the block's states ``x`` (2n, LANES), their cosines,
    sines and squared rates into ``v``."""
    L = x.shape[1]
    for j in range(n):
        for l in range(L):
            a = x[j, l] + (v[PHI, j - 1, l] if j > 0 else 0.0)
            w = x[n + j, l] + (v[DPHI, j - 1, l] if j > 0 else 0.0)
            v[PHI, j, l] = a
            v[DPHI, j, l] = w
            v[W2, j, l] = w * w
    for j in range(n):
        phi, sn, cs = v[PHI, j], v[SIN, j], v[COS, j]
        for l in range(L):
            sn[l], cs[l] = sincos(phi[l])


@njit(inline="always", **JIT)
def mass_and_rhs_block(ch, v, tau, fx, fy, m_abs, rhs, acc):
    """The lower triangle of ``M_abs`` and ``rhs = T' tau + Q - h_abs`` of every lane
    (:func:`~posture_gym.kernels.dynamics.mass_and_rhs_abs`); ``rhs`` is (n, LANES)."""
    L = rhs.shape[1]
    n = v.shape[1]
    c, s, w2 = v[COS], v[SIN], v[W2]
    for j in range(n):
        for k in range(j):
            cjk = ch.inertia[j, k]
            for l in range(L):
                m_abs[j, k, l] = cjk * (c[j, l] * c[k, l] + s[j, l] * s[k, l])
        for l in range(L):
            m_abs[j, j, l] = ch.inertia[j, j]
    h = acc[0]
    for j in range(n):
        for l in range(L):
            h[l] = 0.0
        for k in range(n):
            cjk = ch.inertia[j, k]
            for l in range(L):
                h[l] += cjk * (s[j, l] * c[k, l] - c[j, l] * s[k, l]) * w2[k, l]
        gb, lever = ch.gravity * ch.moments[j], ch.push_levers[j]
        for l in range(L):
            t = tau[j, l] - tau[j + 1, l] if j + 1 < n else tau[j, l]
            cj, sj = c[j, l], s[j, l]
            rhs[j, l] = t - h[l] - gb * cj + lever * (-sj * fx[l] + cj * fy[l])


@njit(inline="always", **JIT)
def cholesky_block(a, inv_diag, t):
    """In-place Cholesky factors (lower triangles) of the lanes' matrices ``a`` (n, n, LANES);
    the reciprocals of their diagonals into ``inv_diag`` (n, LANES); ``t`` (LANES,) work."""
    L = a.shape[2]
    n = a.shape[0]
    for j in range(n):
        for l in range(L):
            t[l] = a[j, j, l]
        for k in range(j):
            for l in range(L):
                t[l] -= a[j, k, l] * a[j, k, l]
        for l in range(L):
            d = sqrt(t[l])
            a[j, j, l] = d
            inv_diag[j, l] = 1.0 / d
        for i in range(j + 1, n):
            for l in range(L):
                t[l] = a[i, j, l]
            for k in range(j):
                for l in range(L):
                    t[l] -= a[i, k, l] * a[j, k, l]
            for l in range(L):
                a[i, j, l] = t[l] * inv_diag[j, l]


@njit(inline="always", **JIT)
def cholesky_solve_block(chol, inv_diag, b, t):
    """Solve ``L L' x = b`` in place for every lane, ``b`` (n, LANES); ``t`` (LANES,) work."""
    L = b.shape[1]
    n = b.shape[0]
    for i in range(n):
        for l in range(L):
            t[l] = b[i, l]
        for k in range(i):
            for l in range(L):
                t[l] -= chol[i, k, l] * b[k, l]
        for l in range(L):
            b[i, l] = t[l] * inv_diag[i, l]
    for i in range(n - 1, -1, -1):
        for l in range(L):
            t[l] = b[i, l]
        for k in range(i + 1, n):
            for l in range(L):
                t[l] -= chol[k, i, l] * b[k, l]
        for l in range(L):
            b[i, l] = t[l] * inv_diag[i, l]


@njit(**JIT)
def state_derivative_block(ch, x, tau, fx, fy, out, ry, v, chol, acc):
    """``out = dx/dt = [dq, ddq]`` (2n, LANES) of every lane and the vertical ground
    reactions into ``ry`` (LANES,) (:func:`~posture_gym.kernels.dynamics.accelerations_one`)."""
    L = x.shape[1]
    n = tau.shape[0]
    angles_block(x, n, v)
    rhs = v[DDPHI]
    mass_and_rhs_block(ch, v, tau, fx, fy, chol, rhs, acc)
    cholesky_block(chol, v[INVD], acc[0])
    cholesky_solve_block(chol, v[INVD], rhs, acc[0])
    for j in range(n):
        for l in range(L):
            out[j, l] = x[n + j, l]
            out[n + j, l] = rhs[j, l] - (rhs[j - 1, l] if j > 0 else 0.0)
    base = ch.gravity * ch.total_mass
    for l in range(L):
        ry[l] = base - fy[l]
    for j in range(n):
        bj = ch.moments[j]
        for l in range(L):
            ry[l] += bj * (v[COS, j, l] * rhs[j, l] - v[SIN, j, l] * v[W2, j, l])


@njit(**JIT)
def rk4_block(ch, x, tau, fx, fy, h, out, ry, v, chol, acc, stage):
    """One RK4 step of every lane, of its own length ``h`` (LANES,) (0: the lane stays),
    into ``out`` (may be ``x``); the vertical reactions at the start into ``ry``
    (:func:`~posture_gym.kernels.integrators.rk4_one`)."""
    L = x.shape[1]
    n2 = x.shape[0]
    xs = stage[4]
    scratch = acc[1]
    for s in range(4):
        src, reaction = (x, ry) if s == 0 else (xs, scratch)
        state_derivative_block(ch, src, tau, fx, fy, stage[s], reaction, v, chol, acc)
        if s < 3:
            k = stage[s]
            for i in range(n2):
                for l in range(L):
                    a = h[l] if s == 2 else 0.5 * h[l]
                    xs[i, l] = x[i, l] + a * k[i, l]
    k1, k2, k3, k4 = stage[0], stage[1], stage[2], stage[3]
    for i in range(n2):
        for l in range(L):
            out[i, l] = x[i, l] + h[l] / 6.0 * (k1[i, l] + 2.0 * (k2[i, l] + k3[i, l]) + k4[i, l])


@njit(**JIT)
def euler_block(ch, x, tau, fx, fy, dt, out, xdot, ry, v, chol, acc):
    """One semi-implicit Euler step of ``dt`` of every lane into ``out`` (not ``x``);
    ``xdot`` (2n, LANES) work (:func:`~posture_gym.kernels.integrators.euler_one`)."""
    L = x.shape[1]
    n = tau.shape[0]
    state_derivative_block(ch, x, tau, fx, fy, xdot, ry, v, chol, acc)
    for i in range(n):
        for l in range(L):
            vel = x[n + i, l] + dt * xdot[n + i, l]
            out[i, l] = x[i, l] + dt * vel
            out[n + i, l] = vel
