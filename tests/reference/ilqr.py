"""The numpy ILQR of posture-gym 0.1 (before the compiled solver), kept only as a test reference.

Iterative LQR (Li & Todorov 2004), batched over a population of problems.

The solver sees only discrete dynamics ``x+ = f(x, u)`` with Jacobians and a quadratic
cost; it knows nothing of pendulums. A *dynamics* object provides ``state_dim`` (n),
``control_dim`` (m), ``target`` (n,), ``control_limits`` (``(lb, ub)`` or None),
``step(x, u)`` and ``linearize(x, u) -> (A, B)``, batched over leading dimensions
(see :mod:`posture_gym.control.discretization`).

Cost of problem ``p`` with weights ``w = [q (n), r (m)]``, ``Q = Qf = diag(q)``,
``R = diag(r)`` and ``dx = x - target``::

    J = running_scale * sum_{k<N} 1/2 (dx_k' Q dx_k + u_k' R u_k)
        + terminal_scale * 1/2 dx_N' Qf dx_N

The defaults (``running_scale=1``, ``terminal_scale=2``) are the paper's eq. (8)
literally; ``running_scale=dt, terminal_scale=1`` is crocoddyl's convention.

Each iteration linearises all problems over the whole horizon in one call, runs a
Riccati backward pass over time (vectorised over problems; states, controls and the
cost folded into one augmented matrix per step) and a forward rollout with the
feedback gains and a backtracking line search. Torque limits: controls are clamped
in the rollout, and in the backward pass a channel that sits at its bound with the
gradient pushing outward is held fixed (its gains zeroed, the other channels solved
on the free subspace) -- the active-set rule of Tassa, Mansard & Todorov (2014)
taken at the nominal control, which costs no inner QP iterations; a fixed point of
the iteration satisfies the box-constrained KKT conditions. Levenberg-Marquardt
regularisation ``Quu + mu s I``, with ``s`` the mean diagonal of ``Quu`` so that ``mu``
is unit-free, keeps zero weights from making the problem singular and grows when a
step fails.

Modes: ``solve(x0, w, max_iter=3)`` runs exactly three iterations (the paper);
``solve(x0, w, max_iter=200, tol=1e-10)`` stops each problem when its relative cost
decrease falls below ``tol``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

INITS = ("hold", "target", "rollout")

CONVERGED, MAX_ITER, DIVERGED, STALLED = "converged", "max_iter", "diverged", "stalled"
"""Per-problem status: the stopping rule was met; the iteration budget ran out; the
rollout or cost is not finite; regularisation grew past ``mu_max`` without a decrease."""


@dataclass
class ILQRResult:
    """Trajectories and gains of a (batched) solve; leading axis P when batched.

    ``x`` (P, N+1, n), ``u`` (P, N, m), ``K`` (P, N, m, n) feedback gains and ``k``
    (P, N, m) feed-forward steps of the last backward pass (the policy
    ``u = u_k + K_k (x - x_k)`` tracks the returned trajectory), ``cost`` (P,),
    ``iterations`` (P,), ``status`` (P,) and the cost after every iteration.
    """

    x: Array
    u: Array
    K: Array
    k: Array
    cost: Array
    iterations: NDArray[np.int64]
    status: NDArray[np.str_]
    cost_history: list[Array] = field(default_factory=list)
    batched: bool = True

    @property
    def diverged(self) -> NDArray[np.bool_]:
        return self.status == DIVERGED

    def __getitem__(self, p: int) -> ILQRResult:
        """The result of problem ``p`` alone (unbatched arrays)."""
        return ILQRResult(
            self.x[p],
            self.u[p],
            self.K[p],
            self.k[p],
            self.cost[p],
            self.iterations[p],
            self.status[p],
            [c[p] for c in self.cost_history],
            batched=False,
        )


def _as_dynamics(dynamics: Any, dt: float | None, scheme: str) -> Any:
    if hasattr(dynamics, "linearize") and hasattr(dynamics, "step"):
        return dynamics
    if hasattr(dynamics, "forward_dynamics_derivatives"):  # a continuous model: discretize it
        from posture_gym.control.discretization import discretize

        return discretize(dynamics, 0.01 if dt is None else dt, scheme)
    raise ValueError("dynamics must provide step(x, u) and linearize(x, u), or be a FourLinkModel")


class NumpyILQR:
    """Batched iterative LQR with box-constrained controls.

    Args:
        dynamics: discrete dynamics (see module docstring), or a ``FourLinkModel``,
            discretised with ``dt`` and ``scheme`` (``"euler"`` or ``"rk4"``).
        horizon: number of control steps N.
        running_scale, terminal_scale: cost factors (paper: 1 and 2).
        line_search: backtrack on ``alphas`` until the cost decreases; without it
            every full step is taken.
        mu_init, mu_min, mu_max, mu_factor: Levenberg-Marquardt regularisation.
        use_limits: enforce the dynamics' ``control_limits``.
    """

    def __init__(
        self,
        dynamics: Any,
        dt: float | None = None,
        horizon: int = 500,
        scheme: str = "euler",
        running_scale: float = 1.0,
        terminal_scale: float = 2.0,
        line_search: bool = True,
        alphas: ArrayLike = tuple(0.5**i for i in range(10)),
        mu_init: float = 1e-8,
        mu_min: float = 1e-12,
        mu_max: float = 1e10,
        mu_factor: float = 10.0,
        use_limits: bool = True,
    ) -> None:
        self.dynamics = _as_dynamics(dynamics, dt, scheme)
        if not (isinstance(horizon, (int, np.integer)) and horizon >= 1):
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        for name, v in (("running_scale", running_scale), ("terminal_scale", terminal_scale)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not (0 < mu_min <= mu_init <= mu_max and mu_factor > 1):
            raise ValueError("need 0 < mu_min <= mu_init <= mu_max and mu_factor > 1")
        self.horizon = int(horizon)
        self.running_scale, self.terminal_scale = float(running_scale), float(terminal_scale)
        self.line_search = bool(line_search)
        self.alphas = np.asarray(alphas, dtype=np.float64) if line_search else np.ones(1)
        self.mu_init, self.mu_min, self.mu_max, self.mu_factor = mu_init, mu_min, mu_max, mu_factor
        self.n, self.m = int(self.dynamics.state_dim), int(self.dynamics.control_dim)
        self.target = np.asarray(self.dynamics.target, dtype=np.float64)
        limits = getattr(self.dynamics, "control_limits", None) if use_limits else None
        self.limits = None if limits is None else tuple(np.asarray(b, dtype=np.float64) for b in limits)

    # ------------------------------------------------------------------ input
    def _inputs(
        self, x0: ArrayLike, weights: ArrayLike, u_init: ArrayLike | None
    ) -> tuple[Array, Array, Array, bool]:
        n, m, N = self.n, self.m, self.horizon
        w = np.asarray(weights, dtype=np.float64)
        x = np.asarray(x0, dtype=np.float64)
        if w.ndim not in (1, 2) or w.shape[-1] != n + m:
            raise ValueError(f"weights must have shape ({n + m},) or (P, {n + m}), got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError("weights must be finite (got NaN or inf)")
        if np.any(w < 0):
            raise ValueError(f"weights must be >= 0, got a minimum of {w.min():g}")
        if x.ndim not in (1, 2) or x.shape[-1] != n:
            raise ValueError(f"x0 must have shape ({n},) or (P, {n}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("x0 must be finite (got NaN or inf)")
        batched = w.ndim == 2 or x.ndim == 2
        W, X0 = np.atleast_2d(w), np.atleast_2d(x)
        P = max(len(W), len(X0))
        if len(W) not in (1, P) or len(X0) not in (1, P):
            raise ValueError(f"x0 and weights disagree on the batch size: {len(X0)} vs {len(W)}")
        W, X0 = np.broadcast_to(W, (P, n + m)).copy(), np.broadcast_to(X0, (P, n)).copy()
        if u_init is None:
            U = np.zeros((P, N, m))
        else:
            U = np.asarray(u_init, dtype=np.float64)
            if U.shape not in ((N, m), (P, N, m)) or not np.all(np.isfinite(U)):
                raise ValueError(
                    f"u_init must be finite with shape ({N}, {m}) or ({P}, {N}, {m}), got {U.shape}"
                )
            U = np.broadcast_to(U, (P, N, m)).copy()
        return X0, W, self._clip(U), batched

    def _clip(self, u: Array) -> Array:
        return u if self.limits is None else np.clip(u, self.limits[0], self.limits[1])

    # ------------------------------------------------------------------ pieces
    def cost(self, X: Array, U: Array, W: Array) -> Array:
        """Total cost of trajectories ``X`` (P, N+1, n), ``U`` (P, N, m) under weights ``W``."""
        n = self.n
        q, r = W[:, :n], W[:, n:]
        with np.errstate(all="ignore"):
            dx2 = (X - self.target) ** 2
            running = np.einsum("pki,pi->p", dx2[:, :-1], q) + np.einsum("pki,pi->p", U**2, r)
            terminal = np.einsum("pi,pi->p", dx2[:, -1], q)
            total = 0.5 * (self.running_scale * running + self.terminal_scale * terminal)
        return np.where(np.isfinite(total), total, np.inf)

    def rollout(self, x0: Array, U: Array) -> Array:
        """Open-loop states of controls ``U`` (P, N, m) from ``x0`` (P, n)."""
        X = np.empty((len(x0), self.horizon + 1, self.n))
        X[:, 0] = x = x0
        step = self.dynamics.step
        with np.errstate(all="ignore"):
            for k in range(self.horizon):
                X[:, k + 1] = x = step(x, U[:, k])
        return X

    def _forward(
        self, x0: Array, X: Array, U: Array, gains: Array, alpha: ArrayLike, gaps: Array | None
    ) -> tuple[Array, Array]:
        """Closed-loop rollout ``u = clip(u_k + alpha k_k + K_k (x - x_k))``, ``alpha`` a
        step length or one per problem.

        With gaps (an infeasible nominal), ``x+ = f(x, u) - (1 - alpha) gap_k`` as in
        crocoddyl's FDDP: a full step closes every gap.
        """
        n, N = self.n, self.horizon
        alpha = np.broadcast_to(np.asarray(alpha, dtype=np.float64), (len(x0),))[:, None, None]
        carry = None if gaps is None or np.all(alpha == 1.0) else (1.0 - alpha) * gaps
        feedforward = U + alpha * gains[..., n]
        feedback = gains[..., :n]
        Xn = np.empty_like(X)
        Un = np.empty_like(U)
        Xn[:, 0] = x = x0
        step = self.dynamics.step
        lo, hi = self.limits if self.limits is not None else (-np.inf, np.inf)
        with np.errstate(all="ignore"):
            for k in range(N):
                u = feedforward[:, k] + (feedback[:, k] @ (x - X[:, k])[:, :, None])[:, :, 0]
                Un[:, k] = u = np.clip(u, lo, hi)
                x = step(x, u)
                if carry is not None:
                    x = x - carry[:, k]
                Xn[:, k + 1] = x
        return Xn, Un

    def _backward(
        self, X: Array, U: Array, W: Array, mu: Array, gaps: Array | None
    ) -> tuple[Array, Array, Array]:
        """Riccati sweep on the augmented variables ``[dx, 1, du]``.

        ``gaps`` (P, N, n) are the defects ``f(x_k, u_k) - x_{k+1}`` of an infeasible
        nominal trajectory (None when it is a rollout). Returns gains (P, N, m, n+1) --
        the last column the feed-forward step -- and the first- and second-order
        predicted cost changes of the full step.
        """
        n, m, N = self.n, self.m, self.horizon
        na = n + 1
        P = len(X)
        # time-major, so that each step reads contiguous memory
        Xt = np.ascontiguousarray(X.transpose(1, 0, 2))
        Ut = np.ascontiguousarray(U.transpose(1, 0, 2))
        if np.array_equal(Xt[:-1], np.broadcast_to(Xt[:1], Xt[:-1].shape)) and not Ut.any():
            # a held start: the same point at every step, linearised once
            A1, B1 = self.dynamics.linearize(Xt[:1], Ut[:1])
            A, B = np.broadcast_to(A1, (N, *A1.shape[1:])), np.broadcast_to(B1, (N, *B1.shape[1:]))
        else:
            A, B = self.dynamics.linearize(Xt[:-1], Ut)  # (N, P, n, n), (N, P, n, m)
        dX = Xt - self.target
        q, r = W[:, :n], W[:, n:]
        rs, ts = self.running_scale, self.terminal_scale
        # the augmented step map [dx, 1, du] -> [dx', 1], filled step by step in one buffer
        Fk = np.zeros((P, na, na + m))
        Fk[:, n, n] = 1.0
        FkT = Fk.transpose(0, 2, 1)
        gaps_t = None if gaps is None else np.ascontiguousarray(gaps.transpose(1, 0, 2))
        # the running cost: a constant diagonal plus a gradient row and column per step
        L_diag = np.zeros((P, na + m, na + m))
        ix, iu = np.arange(n), np.arange(na, na + m)
        L_diag[:, ix, ix] = rs * q
        L_diag[:, iu, iu] = rs * r
        grad_t = np.zeros((N, P, na + m))
        grad_t[..., :n] = rs * q * dX[:-1]
        grad_t[..., na:] = rs * r * Ut
        V = np.zeros((P, na, na))
        V[:, ix, ix] = ts * q
        V[:, ix, n] = V[:, n, ix] = ts * q * dX[-1]
        eye_m = np.eye(m)
        # Levenberg-Marquardt: mu relative to the scale of Quu at the last step
        quu_end = np.einsum("pim,pi,pim->pm", B[-1], ts * q, B[-1]) + rs * r
        reg = (mu * np.maximum(quu_end.mean(axis=1), 1e-300))[:, None, None] * eye_m
        held_any = None
        if self.limits is not None:
            span = self.limits[1] - self.limits[0]
            at_ub = Ut >= self.limits[1] - 1e-9 * span
            at_lb = Ut <= self.limits[0] + 1e-9 * span
            held_any = (at_ub | at_lb).any(axis=(1, 2))
        gains = np.empty((N, P, m, na))
        grads = np.empty((N, P, m))
        quus = np.empty((N, P, m, m))
        for k in range(N - 1, -1, -1):
            Fk[:, :n, :n] = A[k]
            Fk[:, :n, na:] = B[k]
            if gaps_t is not None:
                Fk[:, :n, n] = gaps_t[k]
            H = FkT @ (V @ Fk)
            H += L_diag
            H[:, n] += grad_t[k]
            H[:, :, n] += grad_t[k]
            quu, hux = H[:, na:, na:], H[:, na:, :na]
            quu_r = quu + reg
            rhs = hux
            if held_any is not None and held_any[k]:
                grad = hux[:, :, n]
                held = (at_ub[k] & (grad < 0)) | (at_lb[k] & (grad > 0))
                if held.any():
                    quu_r = np.where(held[:, :, None] | held[:, None, :], eye_m, quu_r)
                    rhs = np.where(held[:, :, None], 0.0, hux)
            g = gains[k]
            np.matmul(np.linalg.inv(quu_r), rhs, out=g)
            np.negative(g, out=g)
            # V = Hxx + Hux' g (the Schur complement on the free channels), symmetrised:
            # rounding asymmetry would otherwise grow with the unstable dynamics.
            V = hux.transpose(0, 2, 1) @ g
            V += H[:, :na, :na]
            V += V.transpose(0, 2, 1)
            V *= 0.5
            grads[k] = hux[:, :, n]
            quus[k] = quu
        step = gains[..., n]
        d1 = np.einsum("kpi,kpi->p", step, grads)
        d2 = np.einsum("kpi,kpij,kpj->p", step, quus, step)
        return gains.transpose(1, 0, 2, 3), d1, d2

    # ------------------------------------------------------------------- solve
    def gaps(self, X: Array, U: Array) -> Array:
        """Defects ``f(x_k, u_k) - x_{k+1}`` of a trajectory, all steps in one call."""
        with np.errstate(all="ignore"):
            return self.dynamics.step(X[:, :-1], U) - X[:, 1:]

    def solve(
        self,
        x0: ArrayLike,
        weights: ArrayLike,
        max_iter: int = 3,
        tol: float | None = None,
        u_init: ArrayLike | None = None,
        init: str = "hold",
    ) -> ILQRResult:
        """Solve one problem (``x0`` (n,), ``weights`` (n+m,)) or a batch ((P, n), (P, n+m)).

        ``max_iter`` iterations at most (the paper: 3); with ``tol``, a problem stops
        when an accepted step lowers its cost by less than ``tol`` relatively.
        Controls start at ``u_init`` (default zeros), clipped to the limits. The
        nominal states start as ``init``:

        * ``"hold"``: ``x0`` at every step (crocoddyl's default): an infeasible
          trajectory whose gaps the first iteration closes with a full step, which
          makes the first backward pass linearise near the start instead of along a
          fall;
        * ``"target"``: the target at every step after ``x0``, likewise;
        * ``"rollout"``: the open-loop rollout of ``u_init`` (classic ILQR; from zero
          torque the robot falls, and the linearisation follows the fall).

        While gaps remain the largest step with a finite rollout is taken; on a
        feasible trajectory the line search needs a cost decrease.
        """
        if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 0):
            raise ValueError(f"max_iter must be an integer >= 0, got {max_iter!r}")
        if tol is not None and not (math.isfinite(tol) and tol >= 0):
            raise ValueError(f"tol must be finite and >= 0, got {tol}")
        if init not in INITS:
            raise ValueError(f"init must be one of {INITS}, got {init!r}")
        X0, W, U, batched = self._inputs(x0, weights, u_init)
        P, N = len(X0), self.horizon
        if init == "rollout" or max_iter == 0:
            X, gaps = self.rollout(X0, U), None
        else:
            X = np.repeat(
                (X0 if init == "hold" else np.broadcast_to(self.target, X0.shape))[:, None], N + 1, 1
            )
            X[:, 0] = X0
            gaps = self.gaps(X, U)
        J = self.cost(X, U, W)
        gains = np.zeros((P, N, self.m, self.n + 1))
        mu = np.full(P, self.mu_init)
        status = np.full(P, MAX_ITER, dtype="<U9")
        status[~np.isfinite(J)] = DIVERGED
        iterations = np.zeros(P, dtype=np.int64)
        history = []
        for _ in range(max_iter):
            act = np.flatnonzero(status == MAX_ITER)
            if act.size == 0:
                break
            act_gaps = None if gaps is None else gaps[act]
            g, d1, d2 = self._backward(X[act], U[act], W[act], mu[act], act_gaps)
            gains[act] = g
            iterations[act] += 1
            accepted = np.zeros(act.size, dtype=bool)
            J_old = J[act].copy()
            # the full step, then the half step, then every shorter step in one batched
            # rollout for the problems still unsatisfied (a rollout's cost is mostly per
            # time step, not per problem, so this bounds the line search at three rollouts)
            for alphas in (self.alphas[:1], self.alphas[1:2], self.alphas[2:]):
                todo = np.flatnonzero(~accepted)
                if todo.size == 0 or alphas.size == 0:
                    break
                rows, rep = act[todo], np.repeat(np.arange(todo.size), alphas.size)
                step = np.tile(alphas, todo.size)
                todo_gaps = None if act_gaps is None else act_gaps[todo][rep]
                Xn, Un = self._forward(
                    X0[rows][rep], X[rows][rep], U[rows][rep], g[todo][rep], step, todo_gaps
                )
                Jn = self.cost(Xn, Un, W[rows][rep]).reshape(todo.size, alphas.size)
                if gaps is not None or not self.line_search:
                    ok = np.isfinite(Jn)  # closing gaps: the largest finite step
                else:
                    ok = Jn < J[rows][:, None]
                found = ok.any(axis=1)
                choice = np.argmax(ok, axis=1)[found]  # the largest step that did
                pick = np.flatnonzero(found) * alphas.size + choice
                good = act[todo[found]]
                X[good], U[good], J[good] = Xn[pick], Un[pick], Jn[found, choice]
                accepted[todo[found]] = True
                if gaps is not None:
                    gaps[good] *= (1.0 - alphas[choice])[:, None, None]
            if gaps is not None and not np.any(gaps):
                gaps = None  # every trajectory is a rollout now
            mu[act[accepted]] = np.maximum(mu[act[accepted]] / self.mu_factor, self.mu_min)
            mu[act[~accepted]] *= self.mu_factor
            if tol is not None:
                rel = (J_old - J[act]) / np.maximum(np.abs(J_old), 1e-300)
                expected = -(d1 + 0.5 * d2) / np.maximum(np.abs(J_old), 1e-300)
                feasible = np.ones(act.size, bool) if gaps is None else ~np.any(gaps[act], axis=(1, 2))
                done = feasible & ((accepted & (rel >= 0) & (rel < tol)) | (~accepted & (expected < tol)))
                status[act[done]] = CONVERGED
            status[act[~np.isfinite(J[act])]] = DIVERGED
            status[act[(mu[act] > self.mu_max) & (status[act] == MAX_ITER)]] = STALLED
            history.append(J.copy())
        result = ILQRResult(X, U, gains[..., : self.n], gains[..., self.n], J, iterations, status, history)
        return result if batched else result[0]
