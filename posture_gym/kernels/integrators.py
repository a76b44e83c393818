"""Time integration of the chain, compiled: semi-implicit Euler and RK4, with exact Jacobians.

States are ``x = [q (n), dq (n)]``; the torque ``u`` (n) and the push force ``F``
(2) are held over a step.

* semi-implicit (symplectic) Euler, crocoddyl's scheme: ``v+ = v + dt a(q, v, u)``,
  ``q+ = q + dt v+``;
* classic RK4 over ``h``, optionally ``substeps`` times per call (the env's integrator).

Batched kernels work on a range of rows (``*_range(..., lo, hi)``): one compiled build,
which :func:`posture_gym.kernels.threads.over_rows` spreads over threads from
:data:`PARALLEL_MIN_BATCH` rows (they release the GIL). Before, each had a serial and a
``prange`` build: twice the compilation (the RK4 Jacobians' parallel build alone took
12 s), and numba's OpenMP workers spinning between calls slowed the processes beside them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from posture_gym.kernels.dynamics import (
    JIT,
    MAT_COUNT,
    VEC_ROWS,
    accelerations_one,
    derivatives_one,
)

PARALLEL_MIN_BATCH = 256
"""Below this many robots a kernel runs on one thread (measured: thread start-up
costs more than the split gains under a few hundred robots)."""


PARALLEL_CHUNKS = 32
"""A ``prange`` kernel (the vector env's step) splits its batch into this many chunks (at
most), each a serial loop with its own work arrays; numba spreads the chunks over its
threads. (A fixed number: asking numba for its thread count inside a kernel would stop it
from being cached.)"""


# --------------------------------------------------------------------- per robot
@njit(inline="always", **JIT)
def state_derivative_one(ch, x, u, fx, fy, out, v, mats):
    """``out = dx/dt = [dq, ddq]``; returns the vertical ground reaction."""
    n = u.shape[0]
    for i in range(n):
        out[i] = x[n + i]
    return accelerations_one(ch, x[:n], x[n:], u, fx, fy, out[n:], v, mats)


@njit(**JIT)
def rk4_one(ch, x, u, fx, fy, h, out, stage, v, mats):
    """One RK4 step of length ``h`` into ``out`` (may be ``x``); ``stage`` is (5, 2n) work.

    Returns the vertical ground reaction at the start of the step (for the ZMP).
    """
    n2 = x.shape[0]
    xs = stage[4]
    ry = 0.0
    for s in range(4):
        src = x if s == 0 else xs
        r = state_derivative_one(ch, src, u, fx, fy, stage[s], v, mats)
        if s == 0:
            ry = r
        if s < 3:
            a = h if s == 2 else 0.5 * h
            k = stage[s]
            for i in range(n2):
                xs[i] = x[i] + a * k[i]
    k1, k2, k3, k4 = stage[0], stage[1], stage[2], stage[3]
    h6 = h / 6.0
    for i in range(n2):
        out[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    return ry


@njit(**JIT)
def rk4_substeps_one(ch, x, u, fx, fy, h, substeps, out, stage, v, mats):
    """``substeps`` RK4 steps of ``h``; returns the vertical reaction at the start."""
    ry = rk4_one(ch, x, u, fx, fy, h, out, stage, v, mats)
    for _ in range(substeps - 1):
        rk4_one(ch, out, u, fx, fy, h, out, stage, v, mats)
    return ry


@njit(**JIT)
def pushed_step_one(ch, x, tau, fx, force_time, h, substeps, out, stage, v, mats):
    """One control step of ``substeps`` RK4 steps of ``h`` under torques ``tau``, with the
    horizontal push force ``fx`` at the push point for its first ``force_time`` seconds
    (0: no force; a step partly under the force is split into a pushed and a free part,
    so that a push of any duration acts exactly as long). Returns the vertical ground
    reaction at the step's start state."""
    dt = h * substeps
    if not force_time > 1e-12:
        return rk4_substeps_one(ch, x, tau, 0.0, 0.0, h, substeps, out, stage, v, mats)
    if force_time >= dt - 1e-12:
        return rk4_substeps_one(ch, x, tau, fx, 0.0, h, substeps, out, stage, v, mats)
    pushed = max(1, int(np.ceil(force_time / h - 1e-9)))
    ry = rk4_substeps_one(ch, x, tau, fx, 0.0, force_time / pushed, pushed, out, stage, v, mats)
    rest = dt - force_time
    free = max(1, int(np.ceil(rest / h - 1e-9)))
    rk4_substeps_one(ch, out, tau, 0.0, 0.0, rest / free, free, out, stage, v, mats)
    return ry


@njit(**JIT)
def euler_one(ch, x, u, fx, fy, dt, out, acc, v, mats):
    """One semi-implicit Euler step into ``out`` (may be ``x``); ``acc`` is (n,) work."""
    n = u.shape[0]
    accelerations_one(ch, x[:n], x[n:], u, fx, fy, acc, v, mats)
    for i in range(n):
        vel = x[n + i] + dt * acc[i]
        out[i] = x[i] + dt * vel
        out[n + i] = vel


# ------------------------------------------------------------------ batched steps
@njit(**JIT)
def rk4_range(ch, X, U, F, h, substeps, out, ry, lo, hi):
    """RK4 over ``substeps * h`` for rows ``lo:hi`` of states X (B, 2n), torques U (B, n),
    forces F (B, 2) into ``out``, the vertical reactions at the start into ``ry`` (B,)."""
    n = U.shape[1]
    stage = np.empty((5, 2 * n))
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    for i in range(lo, hi):
        ry[i] = rk4_substeps_one(ch, X[i], U[i], F[i, 0], F[i, 1], h, substeps, out[i], stage, v, mats)


@njit(**JIT)
def euler_range(ch, X, U, F, dt, out, lo, hi):
    """Semi-implicit Euler steps of rows ``lo:hi`` of states X (B, 2n) under U (B, n) and
    F (B, 2) into ``out``."""
    n = U.shape[1]
    acc = np.empty(n)
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    for i in range(lo, hi):
        euler_one(ch, X[i], U[i], F[i, 0], F[i, 1], dt, out[i], acc, v, mats)


# ------------------------------------------------------------------- Jacobians
@njit(inline="always", **JIT)
def _continuous_jacobians(ch, x, u, fx, fy, k, fq, fv, fu, v, mats):
    """``k = dx/dt`` and the acceleration Jacobians ``fq, fv, fu`` (n, n) each."""
    n = u.shape[0]
    for i in range(n):
        k[i] = x[n + i]
    derivatives_one(ch, x[:n], x[n:], u, fx, fy, k[n:], fq, fv, fu, v, mats)


@njit(**JIT)
def _euler_jacobian_range(ch, X, U, F, dt, A, Bm, lo, hi):
    n = U.shape[1]
    k = np.empty(2 * n)
    fq, fv, fu = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    for p in range(lo, hi):
        _continuous_jacobians(ch, X[p], U[p], F[p, 0], F[p, 1], k, fq, fv, fu, v, mats)
        euler_jacobians_from(dt, fq, fv, fu, A[p], Bm[p])


@njit(inline="always", **JIT)
def euler_jacobians_from(dt, fq, fv, fu, a, b):
    """One Euler step's ``a = dx+/dx`` (2n, 2n) and ``b = dx+/du`` (2n, n) from the
    acceleration Jacobians ``fq, fv, fu`` (n, n)."""
    n = fq.shape[0]
    # dv+/dx = [dt fq, I + dt fv];  dq+/dx = [I, 0] + dt dv+/dx
    for i in range(n):
        for j in range(n):
            a[n + i, j] = dt * fq[i, j]
            a[n + i, n + j] = dt * fv[i, j] + (1.0 if i == j else 0.0)
            b[n + i, j] = dt * fu[i, j]
    for i in range(n):
        for j in range(2 * n):
            a[i, j] = dt * a[n + i, j] + (1.0 if i == j else 0.0)
        for j in range(n):
            b[i, j] = dt * b[n + i, j]


@njit(**JIT)
def euler_jacobians_serial(ch, X, U, F, dt, A, Bm):
    """Jacobians ``A = dx+/dx`` (B, 2n, 2n) and ``Bm = dx+/du`` (B, 2n, n) of Euler steps,
    robot by robot: the reference of the ILQR's block kernel
    (:func:`posture_gym.kernels.ilqr_blocks.euler_jacobians_range`), which the tests
    hold equal to it."""
    _euler_jacobian_range(ch, X, U, F, dt, A, Bm, 0, X.shape[0])


@njit(**JIT)
def _flow_times(fq, fv, m, out):
    """``out = [[0, I], [fq, fv]] m`` for ``m`` (2n, c): the continuous Jacobian times ``m``."""
    n = fq.shape[0]
    for i in range(n):
        for c in range(m.shape[1]):
            out[i, c] = m[n + i, c]
            acc = 0.0
            for k in range(n):
                acc += fq[i, k] * m[k, c] + fv[i, k] * m[n + k, c]
            out[n + i, c] = acc


@njit(**JIT)
def rk4_jacobians_range(ch, X, U, F, h, A, Bm, lo, hi):
    """Jacobians ``A`` (B, 2n, 2n) and ``Bm`` (B, 2n, n) of one RK4 step of ``h`` of rows
    ``lo:hi``."""
    n = U.shape[1]
    n2 = 2 * n
    k = np.empty((4, n2))
    xs = np.empty(n2)
    fq, fv, fu = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    kx = np.empty((4, n2, n2))  # d k_s / dx
    ku = np.empty((4, n2, n))  # d k_s / du
    dx = np.empty((n2, n2))
    du = np.empty((n2, n))
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    for p in range(lo, hi):
        x, u, fx, fy = X[p], U[p], F[p, 0], F[p, 1]
        for s in range(4):
            # stage s at xs = x + c_s h k_{s-1}, with d xs/dx and d xs/du
            c = 0.0 if s == 0 else (0.5 if s < 3 else 1.0)
            for i in range(n2):
                xs[i] = x[i] + (c * h * k[s - 1, i] if s > 0 else 0.0)
                for j in range(n2):
                    dx[i, j] = (1.0 if i == j else 0.0) + (c * h * kx[s - 1, i, j] if s > 0 else 0.0)
                for j in range(n):
                    du[i, j] = c * h * ku[s - 1, i, j] if s > 0 else 0.0
            _continuous_jacobians(ch, xs, u, fx, fy, k[s], fq, fv, fu, v, mats)
            _flow_times(fq, fv, dx, kx[s])
            _flow_times(fq, fv, du, ku[s])
            for i in range(n):
                for j in range(n):
                    ku[s, n + i, j] += fu[i, j]
        h6 = h / 6.0
        for i in range(n2):
            for j in range(n2):
                A[p, i, j] = (1.0 if i == j else 0.0) + h6 * (
                    kx[0, i, j] + 2.0 * (kx[1, i, j] + kx[2, i, j]) + kx[3, i, j]
                )
            for j in range(n):
                Bm[p, i, j] = h6 * (ku[0, i, j] + 2.0 * (ku[1, i, j] + ku[2, i, j]) + ku[3, i, j])


# -------------------------------------------------------------- tracking rollout
@njit(**JIT)
def tracking_rollout_range(
    ch, X0, XP, UP, K, u_lo, u_hi, closed, h, substeps, noise, delay, FX, FT, X, U, lo, hi
):
    """Simulate robots ``lo:hi`` of X0 (P, 2n) for ``U.shape[1]`` steps of ``substeps * h`` (RK4) under
    the command ``c_k = clip(UP_k + K_k (x_k + noise_k - XP_k))`` (``closed``) or
    ``clip(UP_k)``, the plan's last step held past its horizon; the torque applied at step
    ``k`` is ``c_{k - delay}`` (zero for the first ``delay`` steps). ``noise`` (T, 2n) is
    the sensor error added to every robot's measured state (length 0: none). A push the
    controller acts in: the force FX (P,) (N) at the push point during the first FT[k]
    seconds of each step k < len(FT) (length 0: none). Writes the states X (P, T+1, 2n)
    and applied torques U (P, T, n)."""
    n = UP.shape[2]
    horizon = UP.shape[1]
    T = U.shape[1]
    noisy = noise.shape[0] > 0
    stage = np.empty((5, 2 * n))
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    cmd = np.zeros((T, n))
    for p in range(lo, hi):
        X[p, 0] = X0[p]
        for k in range(T):
            kk = min(k, horizon - 1)
            for i in range(n):
                u = UP[p, kk, i]
                if closed:
                    for j in range(2 * n):
                        x_meas = X[p, k, j] + noise[k, j] if noisy else X[p, k, j]
                        u += K[p, kk, i, j] * (x_meas - XP[p, kk, j])
                if u > u_hi[i]:
                    u = u_hi[i]
                elif u < u_lo[i]:
                    u = u_lo[i]
                cmd[k, i] = u
                U[p, k, i] = cmd[k - delay, i] if k >= delay else 0.0
            if k < FT.shape[0]:  # a push the controller acts in
                pushed_step_one(ch, X[p, k], U[p, k], FX[p], FT[k], h, substeps, X[p, k + 1], stage, v, mats)
            else:
                rk4_substeps_one(ch, X[p, k], U[p, k], 0.0, 0.0, h, substeps, X[p, k + 1], stage, v, mats)


# ------------------------------------------------------------ ILQR forward rollout
EULER, RK4 = 0, 1
"""Schemes of :func:`feedback_rollout_serial`."""


@njit(inline="always", **JIT)
def feedback_control(U, kff, K, X, p, k, i, a, x, lb, ub):
    """Channel ``i`` of a line-search candidate's control at step ``k`` from the state ``x``:
    ``clip(U_k + a k_k + K_k (x - X_k))`` of problem ``p``."""
    u = U[p, k, i] + a * kff[p, k, i]
    fb = 0.0
    for j in range(x.shape[0]):
        fb += K[p, k, i, j] * (x[j] - X[p, k, j])
    u += fb
    if u > ub[i]:
        u = ub[i]
    elif u < lb[i]:
        u = lb[i]
    return u


@njit(**JIT)
def feedback_rollout_robots(ch, scheme, h, X0, F, X, U, K, kff, alpha, src, gaps, lb, ub, Xn, Un, lo, hi):
    """Candidates ``lo:hi`` of :func:`feedback_rollout_serial`, robot by robot."""
    N, n = U.shape[1], U.shape[2]
    stage = np.empty((5, 2 * n))
    acc = np.empty(n)
    v = np.empty((VEC_ROWS, n))
    mats = np.empty((MAT_COUNT, n, n))
    for c in range(lo, hi):
        p, a = src[c], alpha[c]
        Xn[c, 0] = X0[p]
        for k in range(N):
            for i in range(n):
                Un[c, k, i] = feedback_control(U, kff, K, X, p, k, i, a, Xn[c, k], lb, ub)
            if scheme == EULER:
                euler_one(ch, Xn[c, k], Un[c, k], F[p, 0], F[p, 1], h, Xn[c, k + 1], acc, v, mats)
            else:
                rk4_one(ch, Xn[c, k], Un[c, k], F[p, 0], F[p, 1], h, Xn[c, k + 1], stage, v, mats)
            if gaps.shape[0] > 0 and a != 1.0:
                for j in range(2 * n):
                    Xn[c, k + 1, j] -= (1.0 - a) * gaps[p, k, j]


@njit(**JIT)
def feedback_rollout_serial(ch, scheme, h, X0, F, X, U, K, kff, alpha, src, gaps, lb, ub, Xn, Un):
    """Closed-loop rollouts of ILQR candidates: candidate ``c`` follows problem ``src[c]``'s
    nominal ``X, U`` with step length ``alpha[c]``:
    ``u = clip(U_k + alpha k_k + K_k (x - X_k))``, ``x+ = f(x, u) - (1 - alpha) gap_k``
    (crocoddyl's FDDP: a full step closes every defect; ``gaps`` of length 0: none).
    ``X0`` (P, 2n), ``F`` (P, 2) each problem's constant external force at the push point
    (N; zeros: none), ``X`` (P, N+1, 2n), ``U`` (P, N, n), ``K`` (P, N, n, 2n), ``kff``
    (P, N, n), ``alpha`` (C,), ``src`` (C,); writes ``Xn`` (C, N+1, 2n) and ``Un`` (C, N, n).

    Robot by robot: the reference of the ILQR's block kernel
    (:func:`posture_gym.kernels.ilqr_blocks.feedback_rollout_range`), which the tests hold
    equal to it."""
    feedback_rollout_robots(ch, scheme, h, X0, F, X, U, K, kff, alpha, src, gaps, lb, ub, Xn, Un, 0, len(src))
