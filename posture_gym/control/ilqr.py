"""Iterative LQR (Li & Todorov 2004), batched over a population of problems and compiled.

The solver sees a *dynamics* object and a *cost*; it knows nothing of pendulums. The
dynamics provides ``state_dim`` (n), ``control_dim`` (m), ``target`` (n,),
``control_limits`` (``(lb, ub)`` or None), ``step(x, u)`` and ``linearize(x, u) ->
(A, B)`` batched over leading dimensions, and optionally a compiled
``feedback_rollout`` (see :mod:`posture_gym.control.discretization`, which builds them for any
planar chain: ``ILQR(discretize(model, dt), horizon)``). The cost is a
:class:`posture_gym.control.cost.Cost`; by default the paper's diagonal quadratic
(:class:`~posture_gym.control.cost.DiagonalQuadratic`) with per-problem weights
``w = [q (n), r (m)]``, ``Q = Qf = diag(q)``, ``R = diag(r)``::

    J = running_scale * sum_{k<N} 1/2 (dx_k' Q dx_k + u_k' R u_k)
        + terminal_scale * 1/2 dx_N' Qf dx_N

(``running_scale=1, terminal_scale=2``: the paper's eq. (8) literally; ``dt, 1``:
crocoddyl's convention), plus any ``cost_terms`` given to the solver.

Each iteration of every still-active problem, in one batch:

1. ``ILQR._linearize``: ``A_k, B_k`` along the nominal trajectories and the cost
   derivatives (for the compiled semi-implicit Euler step, whose
   ``backward_linearization`` gives its chain and ``dt``, the backward pass computes
   ``A_k, B_k`` itself, bit for bit the same, where it uses them);
2. the backward pass (:mod:`posture_gym.kernels.riccati`, compiled, in blocks of
   problems laid out for SIMD lanes, the blocks over numba's thread count) with the
   box rule ``box="clamp"`` (an active set taken at the nominal control, no inner
   iterations) or ``box="qp"`` (Tassa, Mansard & Todorov 2014's
   projected-Newton box QP);
3. ``ILQR._line_search``: closed-loop rollouts (compiled, parallel over
   candidates) of the full step, then the half step, then every shorter step at once,
   for the problems still unsatisfied;
4. Levenberg-Marquardt regularisation ``Q_uu + mu s I`` (``s`` the mean diagonal of
   ``Q_uu`` at the last step) shrinks after an accepted step and grows after a refused one.

An infeasible start (``init="hold"``: ``x0`` at every step, crocoddyl's default) carries
defects that the rollout closes as crocoddyl's FDDP does (``x+ = f(x, u) - (1 - alpha)
gap``); while defects remain the largest finite step is taken, afterwards a step must
lower the cost.

Modes: ``solve(x0, w, max_iter=3)`` runs exactly three iterations (the paper);
``solve(x0, w, max_iter=200, tol=1e-10)`` stops each problem when its relative cost
decrease falls below ``tol``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import choice, fast_path_applies, integer, is_number, positive, real_array
from posture_gym.control.candidates import Candidates
from posture_gym.control.cost import Cost, CostTerm, DiagonalQuadratic
from posture_gym.control.workspace import Workspace, workspace
from posture_gym.kernels import kernel_array, riccati, threads
from posture_gym.kernels.threads import thread_count

Array = NDArray[np.float64]

INITS = ("hold", "target", "rollout")
"""The starts :meth:`ILQR.solve` takes (``init=``)."""
BOX_RULES = {"clamp": riccati.CLAMP, "qp": riccati.BOX_QP}

ITERATION_LIMIT = 1000
"""The most ILQR iterations one solve may run (each is a Riccati sweep and line search in
compiled code, where Ctrl-C cannot stop it; converged solves take 5-30)."""

SHARE_MIN_PROBLEMS = 8
"""Problems a thread's share of a split solve has at least (smaller batches are solved
whole, their kernels split over the threads)."""
SHARE_MIN_STEPS = 2000
"""Problem-steps (problems times the horizon) a share has at least: 8 problems of 250
steps, 40 of 50 (measured: 16 problems of 50 steps ran 1.25x slower split)."""


class _ShareStopped(Exception):
    """A share of a split solve stopped because another share failed."""


def _stop_if_asked() -> None:
    split = threads.current_split()
    if split is not None and split.stop.is_set():
        raise _ShareStopped


CONVERGED, MAX_ITER, DIVERGED, STALLED = "converged", "max_iter", "diverged", "stalled"
"""Final per-problem status: the stopping rule was met; the iteration budget ran out
first; the rollout or cost stopped being finite; regularisation grew past ``mu_max``
without a decrease."""


def _check_cost(cost: Cost, n: int, m: int) -> None:
    """Terms that know their dimensions must fit the dynamics (a kernel would read past them)."""
    for term in cost.terms:
        dims = term.dimensions()
        if dims is not None and dims != (n, m):
            raise ValueError(
                f"cost term {type(term).__name__} is for states of {dims[0]} and controls of {dims[1]}, "
                f"the dynamics have {n} and {m}"
            )


@dataclass
class ILQRResult:
    """Trajectories and gains of a (batched) solve; leading axis P when batched.

    ``x`` (P, N+1, n), ``u`` (P, N, m), ``K`` (P, N, m, n) feedback gains and ``k``
    (P, N, m) feed-forward steps of the last backward pass (the policy
    ``u = u_k + K_k (x - x_k)`` tracks the returned trajectory), ``cost`` (P,),
    ``iterations`` (P,), ``status`` (P,), the cost after every iteration and ``grad_u``
    (P, N, m), the control gradient ``Q_u`` of the last backward pass at its nominal
    controls (at a box-constrained optimum: 0 on free controls, <= 0 at an upper and
    >= 0 at a lower bound).
    """

    x: Array
    u: Array
    K: Array
    k: Array
    cost: Array
    iterations: NDArray[np.int64]
    status: NDArray[np.str_]
    cost_history: list[Array] = field(default_factory=list)
    grad_u: Array | None = None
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
            None if self.grad_u is None else self.grad_u[p],
            batched=False,
        )


def joined(results: Sequence[ILQRResult]) -> ILQRResult:
    """The batched results of consecutive shares of a batch as one result, as if solved
    together: a share whose iterations ended first repeats its final costs in the cost
    history, as its problems' costs stay while the others iterate."""
    length = max(len(r.cost_history) for r in results)
    history = [
        np.concatenate([r.cost_history[i] if i < len(r.cost_history) else r.cost for r in results])
        for i in range(length)
    ]
    grad = None if any(r.grad_u is None for r in results) else np.concatenate([r.grad_u for r in results])
    fields = ("x", "u", "K", "k", "cost", "iterations", "status")
    return ILQRResult(
        *(np.concatenate([getattr(r, name) for r in results]) for name in fields), history, grad
    )


@dataclass
class _Solve:
    """The state of one batched solve (allocated once per solve)."""

    x0: Array  # (P, n)
    X: Array  # (P, N+1, n)
    U: Array  # (P, N, m)
    gaps: Array | None  # (P, N, n): defects f(x_k, u_k) - x_{k+1} while any problem has some
    infeasible: NDArray[np.bool_]  # (P,): the problems whose trajectory still has defects
    cost: Cost
    J: Array  # (P,)
    K: Array  # (P, N, m, n)
    kff: Array  # (P, N, m)
    grad_u: Array  # (P, N, m)
    mu: Array  # (P,)
    active: NDArray[np.bool_]
    status: NDArray[np.str_]
    iterations: NDArray[np.int64]
    history: list[Array] = field(default_factory=list)
    derivatives: Any = None  # the cost derivatives' buffers, reused between iterations
    work: Workspace = field(default_factory=Workspace)  # work arrays kept between solves
    force: Array | None = None  # (P, 2): each problem's constant external force, or None


class ILQR:
    """Batched iterative LQR with box-constrained controls.

    Args:
        dynamics: discrete dynamics (see the module docstring), e.g.
            ``posture_gym.control.discretization.discretize(model, dt)``.
        horizon: number of control steps N.
        running_scale, terminal_scale: the paper's cost's factors (paper: 1 and 2).
        cost_terms: further :class:`~posture_gym.control.cost.CostTerm` objects added to the
            paper's cost in every solve.
        box: ``"clamp"`` (default) or ``"qp"``, the backward pass's rule for the torque box.
        line_search: backtrack on ``alphas`` until the cost decreases; without it every
            full step is taken.
        mu_init, mu_min, mu_max, mu_factor: Levenberg-Marquardt regularisation.
        use_limits: enforce the dynamics' ``control_limits``.
    """

    def __init__(
        self,
        dynamics: Any,
        horizon: int = 500,
        running_scale: float = 1.0,
        terminal_scale: float = 2.0,
        cost_terms: Sequence[CostTerm] = (),
        box: str = "clamp",
        line_search: bool = True,
        alphas: ArrayLike = tuple(0.5**i for i in range(10)),
        mu_init: float = 1e-8,
        mu_min: float = 1e-12,
        mu_max: float = 1e10,
        mu_factor: float = 10.0,
        use_limits: bool = True,
    ) -> None:
        if not all(hasattr(dynamics, a) for a in ("step", "linearize", "state_dim", "control_dim")):
            raise ValueError(
                "dynamics must provide state_dim, control_dim, step(x, u) and linearize(x, u); for a "
                "robot use posture_gym.control.discretization.discretize(model, dt)"
            )
        integer("horizon", horizon, minimum=1)
        positive("running_scale", running_scale, allow_zero=True)
        positive("terminal_scale", terminal_scale, allow_zero=True)
        if not all(is_number(v) for v in (mu_init, mu_min, mu_max, mu_factor)) or not (
            0 < mu_min <= mu_init <= mu_max and mu_factor > 1
        ):
            raise ValueError("need 0 < mu_min <= mu_init <= mu_max and mu_factor > 1")
        choice("box", box, sorted(BOX_RULES))
        steps = np.asarray(alphas, dtype=np.float64)
        if steps.ndim != 1 or steps.size == 0 or not np.all((steps > 0) & (steps <= 1)) or steps[0] != 1.0:
            raise ValueError(f"alphas must be step lengths in (0, 1] starting with 1, got {alphas!r}")
        self.dynamics = dynamics
        self.horizon = int(horizon)
        self.running_scale, self.terminal_scale = float(running_scale), float(terminal_scale)
        self.n, self.m = int(dynamics.state_dim), int(dynamics.control_dim)
        target = getattr(dynamics, "target", None)
        self.target = None if target is None else np.asarray(target, dtype=np.float64)
        if self.target is not None and self.target.shape != (self.n,):
            raise ValueError(f"dynamics.target must have shape ({self.n},), got {self.target.shape}")
        self.cost_terms = list(cost_terms)
        if self.cost_terms:
            _check_cost(Cost(self.cost_terms), self.n, self.m)
        self.box = box
        self.line_search = bool(line_search)
        self.alphas = steps if line_search else np.ones(1)
        self.mu_init, self.mu_min, self.mu_max, self.mu_factor = mu_init, mu_min, mu_max, mu_factor
        limits = getattr(dynamics, "control_limits", None) if use_limits else None
        self.limits = None if limits is None else tuple(np.asarray(b, dtype=np.float64) for b in limits)

    # ------------------------------------------------------------------ cost
    def paper_cost(self, weights: ArrayLike) -> Cost:
        """The paper's cost for weights (P, n+m), plus the solver's ``cost_terms``."""
        if self.target is None:
            raise ValueError("the paper's cost tracks dynamics.target, which these dynamics lack; pass cost=")
        w = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        n = self.n
        quadratic = DiagonalQuadratic(
            self.target, w[:, :n], w[:, n:], None, None, self.running_scale, self.terminal_scale
        )
        return Cost([quadratic, *self.cost_terms])

    def cost(self, X: Array, U: Array, W: Array) -> Array:
        """Total cost of trajectories ``X`` (P, N+1, n), ``U`` (P, N, m) under weights ``W``."""
        return self.paper_cost(W).value(X, U, np.arange(len(X)))

    # ------------------------------------------------------------------ input
    def _inputs(
        self, x0: ArrayLike, weights: ArrayLike | None, cost: Cost | None, u_init: ArrayLike | None
    ) -> tuple[Array, Cost, Array, bool]:
        n, m, N = self.n, self.m, self.horizon
        x = real_array("x0", x0)
        if x.ndim not in (1, 2) or x.shape[-1] != n:
            raise ValueError(f"x0 must have shape ({n},) or (P, {n}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("x0 must be finite (got NaN or inf)")
        if (weights is None) == (cost is None):
            raise ValueError("pass either weights (the paper's cost) or cost=, not both or neither")
        batched = x.ndim == 2
        if cost is None:
            w = real_array("weights", weights)
            if w.ndim not in (1, 2) or w.shape[-1] != n + m:
                raise ValueError(f"weights must have shape ({n + m},) or (P, {n + m}), got {w.shape}")
            if not np.all(np.isfinite(w)):
                raise ValueError("weights must be finite (got NaN or inf)")
            if np.any(w < 0):
                raise ValueError(f"weights must be >= 0, got a minimum of {w.min():g}")
            batched |= w.ndim == 2
            size = len(w) if w.ndim == 2 else None
        else:
            if not isinstance(cost, Cost):
                raise ValueError(f"cost must be a posture_gym.control.cost.Cost, got {type(cost).__name__}")
            _check_cost(cost, n, m)
            size = cost.size
            batched |= size is not None
        X0 = np.atleast_2d(x)
        if len(X0) == 0 or size == 0:
            raise ValueError("an empty batch: x0 and the weights need at least one problem")
        extra = Cost(self.cost_terms).size if self.cost_terms and cost is None else None
        sizes = {s for s in (len(X0), size, extra) if s is not None and s != 1}
        if len(sizes) > 1:
            sized = "the weights" if cost is None else "the cost"
            given = {"x0": len(X0), sized: size, "the cost terms": extra}
            counts = ", ".join(f"{what} {count}" for what, count in given.items() if count is not None)
            raise ValueError(f"the inputs disagree on the number of problems: {counts}")
        P = sizes.pop() if sizes else 1
        batched |= extra is not None and extra > 1  # the solver's cost terms are per problem
        X0 = kernel_array(np.broadcast_to(X0, (P, n)))
        if cost is None:
            cost = self.paper_cost(np.broadcast_to(np.atleast_2d(w), (P, n + m)))
        if u_init is None:
            U = np.zeros((P, N, m))
        else:
            U = real_array("u_init", u_init)
            if U.shape not in ((N, m), (P, N, m)):
                raise ValueError(f"u_init must have shape ({N}, {m}) or ({P}, {N}, {m}), got {U.shape}")
            if not np.all(np.isfinite(U)):
                raise ValueError("u_init must be finite (got NaN or inf)")
            U = np.broadcast_to(U, (P, N, m)).copy()
        return X0, cost, self._clip(U), batched

    def _force(self, external_force: ArrayLike | None, P: int) -> Array | None:
        """``external_force`` checked and broadcast to (P, 2), or None."""
        if external_force is None:
            return None
        if not getattr(self.dynamics, "accepts_force", False):
            raise ValueError(
                "external_force needs dynamics that take one (accepts_force): "
                f"{type(self.dynamics).__name__} does not; use posture_gym.control.discretize(model, dt)"
            )
        F = real_array("external_force", external_force)
        if F.shape not in ((2,), (P, 2)):
            raise ValueError(f"external_force must have shape (2,) or ({P}, 2), got {F.shape}")
        if not np.all(np.isfinite(F)):
            raise ValueError("external_force must be finite (got NaN or inf)")
        return kernel_array(np.broadcast_to(F, (P, 2)))

    def _clip(self, u: Array) -> Array:
        return u if self.limits is None else np.clip(u, self.limits[0], self.limits[1])

    # ------------------------------------------------------------ trajectories
    def rollout(self, x0: Array, U: Array, external_force: Array | None = None) -> Array:
        """Open-loop states of controls ``U`` (P, N, m) from ``x0`` (P, n), under each
        problem's constant ``external_force`` (P, 2) if given."""
        P = len(x0)
        zeros = np.zeros((P, self.horizon, self.m, self.n))
        X = np.repeat(x0[:, None], self.horizon + 1, axis=1)
        free = Candidates(x0, X, U, zeros, np.zeros_like(U), np.ones(P), np.arange(P), None, external_force)
        return self._rollouts(free)[0]

    def gaps(self, X: Array, U: Array, external_force: Array | None = None) -> Array:
        """Defects ``f(x_k, u_k) - x_{k+1}`` of a trajectory, all steps in one call (under
        each problem's constant ``external_force`` (P, 2) if given)."""
        with np.errstate(all="ignore"):
            if external_force is None:
                return self.dynamics.step(X[:, :-1], U) - X[:, 1:]
            return self.dynamics.step(X[:, :-1], U, external_force[:, None]) - X[:, 1:]

    def _rollouts(self, c: Candidates) -> tuple[Array, Array]:
        """Closed-loop rollouts of the candidates (:mod:`posture_gym.control.candidates`): by
        the dynamics' own compiled ``feedback_rollout`` if it has one, else step by step."""
        lb, ub = (
            self.limits if self.limits is not None else (np.full(self.m, -np.inf), np.full(self.m, np.inf))
        )
        compiled = getattr(self.dynamics, "feedback_rollout", None)
        if compiled is not None:
            return compiled(c, lb, ub)
        x0, X, U, K, kff, alpha, src, gaps, force = c
        C, N = len(src), self.horizon
        Xn, Un = np.empty((C, N + 1, self.n)), np.empty((C, N, self.m))
        Xn[:, 0] = x = x0[src]
        a = alpha[:, None]
        with np.errstate(all="ignore"):
            for k in range(N):
                u = U[src, k] + a * kff[src, k] + np.einsum("cij,cj->ci", K[src, k], x - X[src, k])
                Un[:, k] = u = np.clip(u, lb, ub)
                x = self.dynamics.step(x, u) if force is None else self.dynamics.step(x, u, force[src])
                if gaps is not None:
                    x = x - (1.0 - a) * gaps[src, k]
                Xn[:, k + 1] = x
        return Xn, Un

    def _x_init(self, x_init: ArrayLike | None, P: int) -> Array | None:
        """``x_init`` checked and broadcast to (P, N+1, n) (a read-only view), or None."""
        if x_init is None:
            return None
        N, n = self.horizon, self.n
        X = real_array("x_init", x_init)
        if X.shape not in ((N + 1, n), (P, N + 1, n)):
            raise ValueError(f"x_init must have shape ({N + 1}, {n}) or ({P}, {N + 1}, {n}), got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("x_init must be finite (got NaN or inf)")
        return np.broadcast_to(X, (P, N + 1, n))

    def _shares(self, P: int, paper_cost: bool) -> list[tuple[int, int]]:
        """The problems' shares of a solve split over the threads (one share: not split).

        Each problem's solve depends on none of its batch-mates, so a batch splits into
        independent solves, one a thread, each with single-threaded kernels: a thread then
        also runs its share's Python between the kernel calls, and no thread waits at the
        end of every kernel call for the slowest share of it (split call by call, a
        generation of 50 problems kept 1.5 of the 2 cores busy). A share that ends first
        (its problems converged, ``tol``) hands its thread to the others, whose kernel
        calls then split over it as an unsplit solve's do (:class:`~posture_gym.kernels.
        threads.SplitThreads`). It splits only where that holds and pays:

        * the dynamics and every cost term say each row is computed as alone
          (``splits_by_problem``: the compiled ones; numpy's products round a row by its
          batch, and user code may keep state), with the paper's cost (a ``cost=`` the
          caller built is one object over the batch) and terms every problem shares;
        * shares of :data:`SHARE_MIN_PROBLEMS` problems and :data:`SHARE_MIN_STEPS`
          problem-steps at least (below, starting the threads costs more than they gain).
        """
        terms = Cost(self.cost_terms) if self.cost_terms else None
        splits = getattr(self.dynamics, "splits_by_problem", False) and (
            terms is None or (terms.size is None and all(t.splits_by_problem for t in terms.terms))
        )
        parts = min(thread_count(), P // SHARE_MIN_PROBLEMS, P * self.horizon // SHARE_MIN_STEPS)
        inside_a_share = threads.current_split() is not None
        if not (splits and paper_cost) or inside_a_share or parts < 2:
            return [(0, P)]
        return threads.shares(P, parts)

    def _solve_in_shares(
        self,
        shares: list[tuple[int, int]],
        X0: Array,
        weights: ArrayLike,
        max_iter: int,
        tol: float | None,
        U: Array,
        init: str,
        X_init: Array | None,
        force: Array | None,
    ) -> ILQRResult:
        """The batch solved as independent shares, one a thread, joined in order. A share
        that fails (an error, Ctrl-C in the caller's thread) stops the others at their next
        iteration, and its error is raised once they have (from Python 3.11 on, with another
        share's error as a note)."""
        W = np.broadcast_to(np.atleast_2d(np.asarray(weights, dtype=np.float64)), (len(X0), self.n + self.m))
        split = threads.SplitThreads(thread_count(), len(shares))

        def solve_share(lo: int, hi: int) -> ILQRResult | BaseException:
            try:
                with threads.sharing(split):  # ILQR's own solve: a subclass's override ran once
                    return ILQR.solve(
                        self, X0[lo:hi], weights=W[lo:hi], max_iter=max_iter, tol=tol, u_init=U[lo:hi],
                        init=init, x_init=None if X_init is None else X_init[lo:hi],
                        external_force=None if force is None else force[lo:hi],
                    )  # fmt: skip
            except BaseException as error:  # Ctrl-C too: the others must stop
                split.stop.set()
                return error

        try:
            results = threads.run_returning([functools.partial(solve_share, lo, hi) for lo, hi in shares])
        except BaseException:
            split.stop.set()  # interrupted while waiting for a share: it stops at its next iteration
            raise
        errors = [r for r in results if isinstance(r, BaseException) and not isinstance(r, _ShareStopped)]
        if errors:
            first = errors[0]
            for other in errors[1:]:  # the others' errors, read in its traceback
                note = f"another share of the batch failed too: {type(other).__name__}: {other}"
                if hasattr(first, "add_note"):  # Python 3.11
                    first.add_note(note)
            raise first
        return joined(results)  # type: ignore[arg-type]

    def _initial(
        self,
        X0: Array,
        U: Array,
        init: str,
        max_iter: int,
        x_init: ArrayLike | None = None,
        force: Array | None = None,
    ) -> tuple[Array, Array | None]:
        """The nominal states of iteration 1 and their defects (None for a rollout);
        ``x_init`` as :meth:`_x_init` returns it."""
        if x_init is not None:
            if max_iter == 0:  # no iteration to close its gaps: the rollout, as for any init
                return self.rollout(X0, U, force), None
            X = x_init.copy()
            X[:, 0] = X0
            return X, self.gaps(X, U, force)
        if init == "rollout" or max_iter == 0:
            return self.rollout(X0, U, force), None
        start = X0 if init == "hold" else np.broadcast_to(self.target, X0.shape)
        X = np.repeat(start[:, None], self.horizon + 1, axis=1)
        X[:, 0] = X0
        N = self.horizon
        if N > 2 and getattr(self.dynamics, "splits_by_problem", False) and (U == U[:, :1]).all():
            # from the second step on, every step's defect is the second's (the same state and
            # control; rows computed as alone): two steps computed, not N
            gaps = np.empty((len(X), N, self.n))
            gaps[:, :2] = self.gaps(X[:, :3], U[:, :2], force)
            gaps[:, 2:] = gaps[:, 1:2]
            return X, gaps
        return X, self.gaps(X, U, force)

    # ------------------------------------------------------------ one iteration
    def _linearize(self, s: _Solve, act: NDArray[np.intp]) -> tuple[Array, Array, Any, tuple | None]:
        """``A, B`` along the nominal trajectories of problems ``act``, the cost derivatives,
        and the backward pass's ``euler`` (:func:`posture_gym.kernels.riccati.backward`):
        for dynamics whose backward pass linearises them itself
        (``backward_linearization``), ``A`` and ``B`` are empty and ``euler`` says what it
        needs; else None.

        A held start (the same point at every step, no control) is linearised once: ``A``
        and ``B`` then have one step, which the backward pass uses at every step.
        """
        every = len(act) == len(s.X)
        X, U = (s.X, s.U) if every else (s.X[act], s.U[act])
        held = not U.any() and np.array_equal(X[:, :-1], np.broadcast_to(X[:, :1], X[:, :-1].shape))
        x, u = (X[:, :1], U[:, :1]) if held else (X[:, :-1], U)
        steps, n, m = (1 if held else self.horizon), self.n, self.m
        if s.derivatives is None or len(s.derivatives.lx) != len(act):
            s.derivatives = None  # reallocated only when the number of active problems changes
        s.derivatives = s.cost.derivatives(X, U, act, out=s.derivatives)
        if (linearization := self._linearized_in_backward()) is not None:
            chain, dt = linearization
            F = np.zeros((len(act), 2)) if s.force is None else s.force[act]
            none = np.zeros((0, 1, n, n)), np.zeros((0, 1, n, m))
            return (*none, s.derivatives, (chain, kernel_array(X), kernel_array(F), float(dt), bool(held)))
        pushed = () if s.force is None else (np.broadcast_to(s.force[act][:, None], (len(act), steps, 2)),)
        if not fast_path_applies(self.dynamics, "linearize_into", "linearize"):
            A, B = self.dynamics.linearize(x, u, *pushed)
        else:  # the dynamics write into work arrays kept between solves
            A = s.work.array("A", (len(act), steps, n, n))
            B = s.work.array("B", (len(act), steps, n, m))
            self.dynamics.linearize_into(x, u, A, B, *pushed)
        if np.shape(A) != (len(act), steps, n, n) or np.shape(B) != (len(act), steps, n, m):
            raise ValueError(
                f"dynamics.linearize must return A (..., {n}, {n}) and B (..., {n}, {m}), "
                f"got {np.shape(A)} and {np.shape(B)}"
            )
        return kernel_array(A), kernel_array(B), s.derivatives, None

    def _linearized_in_backward(self) -> tuple | None:
        """What the backward pass computes the dynamics' Jacobians from itself, or None:
        for dynamics that offer it and say so (``backward_linearization()`` not None: for
        :class:`~posture_gym.control.discretization.SemiImplicitEuler`, a linearisation no
        subclass, patch or spy changed)."""
        offer = getattr(self.dynamics, "backward_linearization", None)
        return None if offer is None else offer()

    def _backward(self, s: _Solve, act: NDArray[np.intp]) -> tuple[Array, Array]:
        """Gains for problems ``act`` into ``s.K, s.kff``; returns the predicted ``d1, d2``
        (first, once an iteration: a share of a split solve stops if another failed)."""
        _stop_if_asked()
        A, B, d, euler = self._linearize(s, act)
        P, every = len(act), len(act) == len(s.X)
        if s.gaps is None:
            gaps = s.work.array("no gaps", (P, self.horizon, self.n), zeros=True)
        else:
            gaps = s.gaps if every else s.gaps[act]
        lb, ub = self.limits if self.limits is not None else (np.zeros(self.m), np.zeros(self.m))
        K = s.K if every else np.empty((P, self.horizon, self.m, self.n))
        kff = s.kff if every else s.kff[act]
        qu = s.grad_u if every else np.empty((P, self.horizon, self.m))
        d1, d2 = np.empty(P), np.empty(P)
        with np.errstate(all="ignore"):
            riccati.backward(
                A, B, d.lx, d.lu, d.lxx, d.luu, d.lux, gaps, s.U if every else s.U[act],
                lb, ub, self.limits is not None, s.mu[act], self._box_rules(s, act), K, kff, qu, d1, d2,
                threads=thread_count(), euler=euler,
            )  # fmt: skip
        if not every:
            s.K[act], s.kff[act], s.grad_u[act] = K, kff, qu
        return d1, d2

    def _box_rules(self, s: _Solve, act: NDArray[np.intp]) -> NDArray[np.int64]:
        """Each problem's box rule in the backward pass: the clamping rule while its
        trajectory has defects (a box QP solved at a held nominal zeroes the feedback of
        every saturated channel, and the gap-closing rollout then falls), afterwards the
        chosen one."""
        return np.where(s.infeasible[act], BOX_RULES["clamp"], BOX_RULES[self.box]).astype(np.int64)

    def _line_search(self, s: _Solve, act: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Try the full step, then the half step, then every shorter step in one batch, for
        the problems still unsatisfied; returns which of ``act`` accepted a step.

        A problem whose trajectory still has defects takes the largest step whose
        rollout is finite (and closes that fraction of its defects); a feasible one needs
        a lower cost (without a line search: any finite full step).
        """
        accepted = np.zeros(act.size, dtype=bool)
        for alphas in (self.alphas[:1], self.alphas[1:2], self.alphas[2:]):
            todo = np.flatnonzero(~accepted)
            if todo.size == 0 or alphas.size == 0:
                break
            rows = act[todo]
            src = np.repeat(rows, alphas.size)
            step = np.tile(alphas, todo.size)
            Xn, Un = self._rollouts(Candidates(s.x0, s.X, s.U, s.K, s.kff, step, src, s.gaps, s.force))
            Jn = s.cost.value(Xn, Un, src).reshape(todo.size, alphas.size)
            closing = (s.infeasible[rows] | (not self.line_search))[:, None]
            ok = np.where(closing, np.isfinite(Jn), Jn < s.J[rows][:, None])
            found = ok.any(axis=1)
            choice = np.argmax(ok, axis=1)[found]  # the largest step that did
            pick = np.flatnonzero(found) * alphas.size + choice
            good = rows[found]
            s.X[good], s.U[good], s.J[good] = Xn[pick], Un[pick], Jn[found, choice]
            accepted[todo[found]] = True
            if s.gaps is not None:
                s.gaps[good] *= (1.0 - alphas[choice])[:, None, None]
                s.infeasible[good] &= alphas[choice] < 1.0
        if s.gaps is not None and not s.infeasible.any():
            s.gaps = None  # every trajectory is a rollout now
        return accepted

    def _update(
        self,
        s: _Solve,
        act: NDArray[np.intp],
        accepted: NDArray[np.bool_],
        was_infeasible: NDArray[np.bool_],
        J_old: Array,
        d: tuple,
        tol: float | None,
    ) -> None:
        """Regularisation, convergence and failure of the problems ``act`` after a step.

        A problem with defects none of whose steps gave a finite rollout has diverged.
        """
        s.mu[act[accepted]] = np.maximum(s.mu[act[accepted]] / self.mu_factor, self.mu_min)
        s.mu[act[~accepted]] *= self.mu_factor
        scale = np.maximum(np.abs(J_old), 1e-300)
        with np.errstate(all="ignore"):
            rel = (J_old - s.J[act]) / scale
            expected = -(d[0] + 0.5 * d[1]) / scale
        feasible = ~s.infeasible[act]
        if tol is not None:
            done = feasible & ((accepted & (rel >= 0) & (rel < tol)) | (~accepted & (expected < tol)))
            self._finish(s, act[done], CONVERGED)
        else:  # the paper's fixed budget, but a refused step that could gain nothing is an optimum
            self._finish(s, act[feasible & ~accepted & (np.abs(expected) < 1e-13)], CONVERGED)
        self._finish(s, act[~np.isfinite(s.J[act]) | (was_infeasible & ~accepted)], DIVERGED)
        self._finish(s, act[(s.mu[act] > self.mu_max) & s.active[act]], STALLED)

    @staticmethod
    def _finish(s: _Solve, rows: NDArray[np.intp], status: str) -> None:
        rows = rows[s.active[rows]]
        s.status[rows] = status
        s.active[rows] = False

    # ------------------------------------------------------------------- solve
    def solve(
        self,
        x0: ArrayLike,
        weights: ArrayLike | None = None,
        max_iter: int = 3,
        tol: float | None = None,
        u_init: ArrayLike | None = None,
        init: str = "hold",
        cost: Cost | None = None,
        x_init: ArrayLike | None = None,
        external_force: ArrayLike | None = None,
    ) -> ILQRResult:
        """Solve one problem (``x0`` (n,), ``weights`` (n+m,)) or a batch ((P, n), (P, n+m)).

        ``weights`` give the paper's cost plus the solver's ``cost_terms``; or pass any
        ``cost``, which is then used as it is (without ``cost_terms``). ``max_iter``
        iterations at most (the paper: 3); with ``tol``, a problem
        stops when an accepted step lowers its cost by less than ``tol`` relatively.
        Controls start at ``u_init`` (default zeros), clipped to the limits. The nominal
        states start as ``init``:

        * ``"hold"``: ``x0`` at every step (crocoddyl's default): an infeasible
          trajectory whose gaps the first iteration closes with a full step, which
          makes the first backward pass linearise near the start instead of along a
          fall;
        * ``"target"``: the target at every step after ``x0``, likewise;
        * ``"rollout"``: the open-loop rollout of ``u_init`` (classic ILQR; from zero
          torque the robot falls, and the linearisation follows the fall).

        ``x_init`` ((N+1, n) or (P, N+1, n)) gives the nominal states instead of
        ``init`` (its first state replaced by ``x0``): an infeasible start whose gaps
        the iterations close, as crocoddyl's ``solve(xs, us)`` warm start, e.g. the last
        solution of a receding-horizon controller shifted by a step.

        ``external_force`` ((2,) or (P, 2), N) is a horizontal and vertical force at the
        push point that each problem's dynamics carry over its whole horizon (say, a push
        a disturbance observer has measured, :class:`~posture_gym.control.mpc.MPCPolicy`'s
        ``observer``); it needs dynamics with ``accepts_force`` (those of
        :func:`~posture_gym.control.discretization.discretize`). The cost terms do not see
        it (the contact constraints are those of the unpushed robot).

        A large enough batch with the paper's cost and compiled dynamics is solved in
        independent shares, one a kernel thread, giving the whole batch's result bit for bit.
        """
        integer("max_iter", max_iter, minimum=0, maximum=ITERATION_LIMIT)
        if tol is not None:
            positive("tol", tol, allow_zero=True)
        choice("init", init, INITS)
        if init == "target" and self.target is None:
            raise ValueError("init='target' needs dynamics.target")
        paper_cost = cost is None
        X0, cost, U, batched = self._inputs(x0, weights, cost, u_init)
        P, N = len(X0), self.horizon
        force, X_init = self._force(external_force, P), self._x_init(x_init, P)
        if len(shares := self._shares(P, paper_cost)) > 1:
            return self._solve_in_shares(shares, X0, weights, max_iter, tol, U, init, X_init, force)
        X, gaps = self._initial(X0, U, init, max_iter, X_init, force)
        J = cost.value(X, U, np.arange(P))
        infeasible = np.zeros(P, bool) if gaps is None else np.any(gaps != 0, axis=(1, 2))
        s = _Solve(
            X0, X, U, gaps, infeasible, cost, J,
            np.zeros((P, N, self.m, self.n)), np.zeros((P, N, self.m)), np.zeros((P, N, self.m)),
            np.full(P, self.mu_init),
            np.ones(P, dtype=bool), np.full(P, MAX_ITER, dtype="<U9"), np.zeros(P, dtype=np.int64),
            force=force,
        )  # fmt: skip
        self._finish(s, np.flatnonzero(~np.isfinite(J)), DIVERGED)
        with workspace() as s.work:
            for _ in range(max_iter):
                act = np.flatnonzero(s.active)
                if act.size == 0:
                    break
                d = self._backward(s, act)
                s.iterations[act] += 1
                J_old, was_infeasible = s.J[act].copy(), s.infeasible[act].copy()
                accepted = self._line_search(s, act)
                self._update(s, act, accepted, was_infeasible, J_old, d, tol)
                s.history.append(s.J.copy())
        result = ILQRResult(s.X, s.U, s.K, s.kff, s.J, s.iterations, s.status, s.history, s.grad_u)
        return result if batched else result[0]
