"""The box-constrained quadratic program of one ILQR step, compiled.

``min 1/2 x' (H + reg I) x + q' x`` subject to ``lower <= x <= upper``, by the
projected Newton method of Tassa, Mansard & Todorov (2014): Newton steps on the free
set (the channels not held at a bound by the gradient), an Armijo search along the
projected step, warm-started. :func:`factor_free` is also the clamping rule's factor.
"""

from __future__ import annotations

from numba import njit

from posture_gym.kernels.dynamics import cholesky, cholesky_solve
from posture_gym.kernels.options import JIT

BOX_QP_MAX_ITER = 50
BOX_QP_TOL = 1e-10
ARMIJO = 0.1
STEP_SHRINK = 0.6


@njit(inline="always", **JIT)
def factor_free(H, free, reg, chol, inv_diag):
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
def box_qp(H, q, lower, upper, reg, x, free, chol, inv_diag, g, dx, xc, scratch):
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
        factor_free(H, free, reg, chol, inv_diag)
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
