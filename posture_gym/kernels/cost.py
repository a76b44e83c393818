"""Cost terms, compiled: values and derivatives of a diagonal quadratic tracking cost.

Batched over trajectories ``X`` (B, N+1, n), ``U`` (B, N, m) with one weight row per
trajectory. Derivatives are *added* into the arrays given (so terms sum), terminal
ones at step N. Serial: they are memory-bound, and waking threads costs more.
"""

from __future__ import annotations

from numba import njit

from posture_gym.kernels.dynamics import JIT


@njit(**JIT)
def diagonal_quadratic_value(X, U, x_ref, u_ref, q, r, qf, running_scale, terminal_scale, out):
    """``out[b] = rs/2 sum_k (dx' q dx + du' r du) + ts/2 dx_N' qf dx_N``."""
    B, N1, n = X.shape
    m = U.shape[2]
    for b in range(B):
        running = 0.0
        for k in range(N1 - 1):
            for i in range(n):
                d = X[b, k, i] - x_ref[i]
                running += q[b, i] * d * d
            for i in range(m):
                d = U[b, k, i] - u_ref[i]
                running += r[b, i] * d * d
        terminal = 0.0
        for i in range(n):
            d = X[b, N1 - 1, i] - x_ref[i]
            terminal += qf[b, i] * d * d
        out[b] = 0.5 * (running_scale * running + terminal_scale * terminal)


@njit(**JIT)
def diagonal_quadratic_derivatives(
    X, U, x_ref, u_ref, q, r, qf, running_scale, terminal_scale, lx, lu, lxx, luu, hessian
):
    """Add the term's gradient into ``lx, lu`` and, if ``hessian``, its (exact, diagonal,
    constant) Hessian into ``lxx, luu``: at every step if they have one (``lxx`` (B, N+1, n,
    n)), or once if they hold one running step and the terminal one (``lxx`` (B, 2, n, n),
    ``luu`` (B, 1, m, m))."""
    B, N1, n = X.shape
    m = U.shape[2]
    for b in range(B):
        for k in range(N1 - 1):
            for i in range(n):
                lx[b, k, i] += running_scale * q[b, i] * (X[b, k, i] - x_ref[i])
            for i in range(m):
                lu[b, k, i] += running_scale * r[b, i] * (U[b, k, i] - u_ref[i])
        for i in range(n):
            lx[b, N1 - 1, i] += terminal_scale * qf[b, i] * (X[b, N1 - 1, i] - x_ref[i])
        if hessian:
            for k in range(lxx.shape[1] - 1):
                for i in range(n):
                    lxx[b, k, i, i] += running_scale * q[b, i]
            for k in range(luu.shape[1]):
                for i in range(m):
                    luu[b, k, i, i] += running_scale * r[b, i]
            for i in range(n):
                lxx[b, lxx.shape[1] - 1, i, i] += terminal_scale * qf[b, i]
