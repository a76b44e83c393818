"""The LQR about upright of each weight vector, and the ILQR starts built from it.

The infinite-horizon LQR of the chain linearised at upright (in the ILQR's own
discretisation) with the paper's running cost ``Q = diag(w[:2n])``, ``R = diag(w[2n:])``
is the MPC's terminal value (:class:`~posture_gym.control.mpc.MPCPolicy`) and one of the
ILQR starts a reading of the paper may take (:func:`initial_guess`). The other starts
built here hold the gravity torque of the start posture.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_are

from posture_gym.control.discretization import ModelDynamics
from posture_gym.control.ilqr import ILQR, INITS, ILQRResult

Array = NDArray[np.float64]

GUESSES = ("gravity", "lqr")
"""Starts of an ILQR beyond its own (:data:`~posture_gym.control.ilqr.INITS`): the rollout
of the start posture's gravity torque held, or the closed-loop rollout of the LQR about
upright."""
STARTS = (*INITS, *GUESSES)
"""Every start :func:`solve_started` takes."""


def solve_started(
    ilqr: ILQR, x0: Array, weights: Array, init: str, max_iter: int, tol: float | None
) -> ILQRResult:
    """The batched ILQR solve of ``weights`` from states ``x0`` (a row each), started as
    ``init`` says: one of the solver's own starts, or a guess of :data:`GUESSES` built here
    (in the solver's dynamics, with its running-cost factor)."""
    if init in GUESSES:
        X, U = initial_guess(init, ilqr.dynamics, x0, weights, ilqr.horizon, ilqr.running_scale)
        return ilqr.solve(x0, weights, max_iter=max_iter, tol=tol, u_init=U, x_init=X)
    return ilqr.solve(x0, weights, max_iter=max_iter, tol=tol, init=init)


def lqr_about_upright(
    dynamics: ModelDynamics, weights: Array, running_scale: float = 1.0
) -> tuple[Array, Array]:
    """The value matrices ``P`` (W, d, d) and gains ``K`` (W, m, d) of the discrete
    Riccati equation of ``dynamics`` linearised at upright (zero torque) and the running
    cost of each weight row (W, d + m), ``u = -K (x - x*)``. A row whose Riccati equation
    has no solution (weights of zero) gets zero matrices."""
    model = dynamics.model
    d, m = model.state_dim, model.n
    A, B = dynamics.linearize(model.upright_state[None], np.zeros((1, m)))
    A, B = A[0], B[0]
    rows = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    values, gains = np.zeros((len(rows), d, d)), np.zeros((len(rows), m, d))
    for i, w in enumerate(rows):
        Q = running_scale * np.diag(w[:d])
        R = running_scale * np.diag(np.maximum(w[d:], 1e-12))
        try:
            value = solve_discrete_are(A, B, Q, R)
            gain = np.linalg.solve(R + B.T @ value @ B, B.T @ value @ A)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if np.isfinite(value).all() and np.isfinite(gain).all():
            values[i], gains[i] = 0.5 * (value + value.T), gain
    return values, gains


def initial_guess(
    kind: str, dynamics: ModelDynamics, x0: Array, weights: Array, horizon: int, running_scale: float = 1.0
) -> tuple[Array, Array]:
    """States (P, N+1, d) and torques (P, N, m) of an ILQR start ``kind`` (:data:`GUESSES`)
    from the states ``x0`` (P, d), torques within the box: ``"gravity"`` holds each start
    posture's gravity torque; ``"lqr"`` runs each weight row's LQR about upright closed loop
    in the ILQR's own dynamics. Both are dynamically consistent (no gaps to close). A row
    whose guess stops being finite (an LQR that cannot hold the start) gets the held start
    instead (``x0`` at every step, zero torque), so that one controller does not end the
    solve of its population."""
    if kind not in GUESSES:
        raise ValueError(f"an initial guess is one of {', '.join(GUESSES)}, got {kind!r}")
    model = dynamics.model
    lo, hi = dynamics.control_limits
    x0 = np.atleast_2d(np.asarray(x0, dtype=np.float64))
    P, d, m = len(x0), model.state_dim, model.n
    X, U = np.empty((P, horizon + 1, d)), np.empty((P, horizon, m))
    X[:, 0] = x0
    if kind == "gravity":
        U[:] = np.clip(model.gravity_torque(x0[:, :m]), lo, hi)[:, None]
    else:
        gains = np.broadcast_to(lqr_about_upright(dynamics, weights, running_scale)[1], (P, m, d))
    for k in range(horizon):
        if kind == "lqr":
            error = X[:, k] - model.upright_state
            U[:, k] = np.clip(-np.einsum("pij,pj->pi", gains, np.nan_to_num(error, nan=0.0)), lo, hi)
        live = np.all(np.isfinite(X[:, k]), axis=-1)
        with np.errstate(all="ignore"):
            X[live, k + 1] = dynamics.step(X[live, k], U[live, k]) if live.any() else X[live, k]
        X[~live, k + 1] = np.nan
    lost = ~(np.isfinite(X).all(axis=(1, 2)) & np.isfinite(U).all(axis=(1, 2)))
    X[lost], U[lost] = x0[lost, None], 0.0  # a guess that diverged: the held start instead
    return X, U
