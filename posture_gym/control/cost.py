"""Costs for the ILQR: a sum of terms, each with its value, gradient and Gauss-Newton Hessian.

A term sees trajectories ``X`` (B, N+1, n) and ``U`` (B, N, m) of B problems of a
population (``rows`` says which, for terms with per-problem parameters) and provides::

    value(X, U, rows) -> (B,)                      # the term's total cost per trajectory
    add_derivatives(X, U, rows, d: CostDerivatives) # adds l_x, l_u, l_xx, l_uu, l_ux

with terminal derivatives at step N. :class:`Cost` sums terms; the solver never knows
what a term means, so a ZMP margin, a joint-range barrier or a centre-of-mass term is
added without editing it. :class:`DiagonalQuadratic` is the paper's cost (eq. 8):

    J = running_scale * sum_{k<N} 1/2 (dx_k' Q dx_k + du_k' R du_k)
        + terminal_scale * 1/2 dx_N' Qf dx_N,     dx = x - x_ref, du = u - u_ref

with ``Q = Qf = diag(q)``, ``R = diag(r)``; the paper's scales are 1 and 2 (its running
cost has the 1/2, its terminal cost not), crocoddyl's ``dt`` and 1.

    >>> import numpy as np
    >>> term = DiagonalQuadratic(x_ref=np.zeros(2), q=[1.0, 2.0], r=[0.5])
    >>> X, U = np.ones((1, 3, 2)), np.ones((1, 2, 1))
    >>> float(term.value(X, U, np.arange(1))[0])  # 2 steps of (1 + 2 + 0.5)/2 + 2 (1 + 2)/2
    6.5
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import fast_path_applies, positive
from posture_gym.kernels import cost as kc
from posture_gym.kernels import kernel_array

Array = NDArray[np.float64]


@dataclass
class CostDerivatives:
    """First and (Gauss-Newton) second derivatives of a cost along B trajectories."""

    lx: Array  # (B, N+1, n)
    lu: Array  # (B, N, m)
    lxx: Array  # (B, N+1, n, n)
    luu: Array  # (B, N, m, m)
    lux: Array  # (B, N, m, n)
    hessian_of: tuple | None = field(default=None, repr=False)
    """The cost and rows whose constant Hessians these arrays hold (see :meth:`Cost.derivatives`)."""

    @classmethod
    def zeros(cls, batch: int, horizon: int, n: int, m: int, constant: bool = False) -> CostDerivatives:
        """Zero derivatives; with ``constant``, Hessians held once (a running step and the
        terminal one: ``lxx`` (B, 2, n, n), ``luu`` (B, 1, m, m), ``lux`` (B, 1, m, n)) for
        costs whose Hessians do not change along the trajectory."""
        hx, hu = (2, 1) if constant else (horizon + 1, horizon)
        return cls(
            np.zeros((batch, horizon + 1, n)),
            np.zeros((batch, horizon, m)),
            np.zeros((batch, hx, n, n)),
            np.zeros((batch, hu, m, m)),
            np.zeros((batch, hu, m, n)),
        )

    @property
    def constant(self) -> bool:
        """Whether the Hessians are held once for every step (see :meth:`zeros`)."""
        return self.luu.shape[1] == 1


class CostTerm:
    """Base of a cost term; subclasses implement :meth:`CostTerm.value` and
    :meth:`CostTerm.add_derivatives`.

    A term whose Hessians do not depend on the trajectory sets ``constant_hessian`` and
    implements :meth:`CostTerm.add_gradient`: an ILQR then writes its Hessians once a solve,
    not once an iteration. Terms are immutable once built.
    """

    constant_hessian = False

    splits_by_problem = False
    """A term that sets it computes each problem's row as alone (bit for bit), reads
    per-problem parameters only as :meth:`problems` says and may be called from several
    threads at once: an ILQR solves a batch of such terms as independent shares in threads."""

    def value(self, X: Array, U: Array, rows: NDArray[np.intp]) -> Array:
        raise NotImplementedError

    def add_derivatives(self, X: Array, U: Array, rows: NDArray[np.intp], d: CostDerivatives) -> None:
        raise NotImplementedError

    def add_gradient(self, X: Array, U: Array, rows: NDArray[np.intp], d: CostDerivatives) -> None:
        """Add the gradient only (``d.lx``, ``d.lu``): for terms with ``constant_hessian``."""
        raise NotImplementedError

    def problems(self) -> int | None:
        """How many problems the term has parameters for (None: the same for all)."""
        return None

    def dimensions(self) -> tuple[int, int] | None:
        """The (state, control) sizes the term is written for, if it knows them; the solver
        refuses a term that does not fit its dynamics."""
        return None


def _rows_of(name: str, value: ArrayLike, size: int) -> Array:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim not in (1, 2) or arr.shape[-1] != size:
        raise ValueError(f"{name} must have shape ({size},) or (P, {size}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (got NaN or inf)")
    if np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got a minimum of {arr.min():g}")
    return np.atleast_2d(arr)


class DiagonalQuadratic(CostTerm):
    """A quadratic tracking cost with diagonal weights, one weight row per problem or shared.

    Args:
        x_ref: the target state (n,).
        q, r: state and control weights, (n,) and (m,) or (P, n) and (P, m); >= 0.
        qf: terminal state weights (default ``q``).
        u_ref: the control reference (default 0).
        running_scale, terminal_scale: the factors of the running and terminal sums.
    """

    splits_by_problem = True

    def __init__(
        self,
        x_ref: ArrayLike,
        q: ArrayLike,
        r: ArrayLike,
        qf: ArrayLike | None = None,
        u_ref: ArrayLike | None = None,
        running_scale: float = 1.0,
        terminal_scale: float = 2.0,
    ) -> None:
        self.x_ref = kernel_array(x_ref, dtype=np.float64)
        if self.x_ref.ndim != 1 or not np.all(np.isfinite(self.x_ref)):
            raise ValueError(f"x_ref must be a finite 1-d state, got shape {self.x_ref.shape}")
        n = self.x_ref.size
        self.q = _rows_of("q", q, n)
        self.r = _rows_of("r", r, np.shape(r)[-1] if np.ndim(r) else 1)
        self.qf = self.q if qf is None else _rows_of("qf", qf, n)
        m = self.r.shape[1]
        self.u_ref = np.zeros(m) if u_ref is None else kernel_array(u_ref, dtype=np.float64)
        if self.u_ref.shape != (m,):
            raise ValueError(f"u_ref must have shape ({m},), got {self.u_ref.shape}")
        self.running_scale = positive("running_scale", running_scale, allow_zero=True)
        self.terminal_scale = positive("terminal_scale", terminal_scale, allow_zero=True)
        sizes = {len(a) for a in (self.q, self.r, self.qf)} - {1}
        if len(sizes) > 1:
            raise ValueError(f"q, r and qf disagree on the number of problems: {sorted(sizes)}")
        self._problems = sizes.pop() if sizes else None

    def problems(self) -> int | None:
        return self._problems

    def dimensions(self) -> tuple[int, int]:
        return self.x_ref.size, self.r.shape[1]

    def _weights(self, rows: NDArray[np.intp]) -> tuple[Array, Array, Array]:
        def pick(a: Array) -> Array:
            return kernel_array(np.broadcast_to(a, (len(rows), a.shape[1])) if len(a) == 1 else a[rows])

        return pick(self.q), pick(self.r), pick(self.qf)

    def value(self, X: Array, U: Array, rows: NDArray[np.intp]) -> Array:
        out = np.empty(len(X))
        kc.diagonal_quadratic_value(
            X, U, self.x_ref, self.u_ref, *self._weights(rows), self.running_scale, self.terminal_scale, out
        )
        return out

    constant_hessian = True

    def add_derivatives(self, X: Array, U: Array, rows: NDArray[np.intp], d: CostDerivatives) -> None:
        self._add(X, U, rows, d, True)

    def add_gradient(self, X: Array, U: Array, rows: NDArray[np.intp], d: CostDerivatives) -> None:
        self._add(X, U, rows, d, False)

    def _add(self, X: Array, U: Array, rows: NDArray[np.intp], d: CostDerivatives, hessian: bool) -> None:
        q, r, qf = self._weights(rows)
        kc.diagonal_quadratic_derivatives(
            X, U, self.x_ref, self.u_ref, q, r, qf, self.running_scale, self.terminal_scale,
            d.lx, d.lu, d.lxx, d.luu, hessian,
        )  # fmt: skip


class TerminalQuadratic(CostTerm):
    """``1/2 (x_N - x_ref)' P (x_N - x_ref)`` on the last state: a cost-to-go beyond the
    horizon, such as the infinite-horizon LQR value of a receding-horizon controller.

    Args:
        P: the symmetric matrix (n, n), or one per problem (B, n, n).
        x_ref: the state it is about (n,).
    """

    def __init__(self, P: ArrayLike, x_ref: ArrayLike) -> None:
        if np.iscomplexobj(P) or np.iscomplexobj(x_ref):
            raise ValueError("P and x_ref must be real")
        self.x_ref = np.asarray(x_ref, dtype=np.float64)
        self.P = np.asarray(P, dtype=np.float64)
        if self.x_ref.ndim != 1 or not np.all(np.isfinite(self.x_ref)):
            raise ValueError(f"x_ref must be a finite 1-d state, got shape {self.x_ref.shape}")
        n = self.x_ref.shape[-1]
        if self.P.shape[-2:] != (n, n) or self.P.ndim not in (2, 3) or not np.all(np.isfinite(self.P)):
            raise ValueError(f"P must be finite, of shape ({n}, {n}) or (B, {n}, {n}); got {self.P.shape}")
        scale = max(float(np.abs(self.P).max()), 1e-300)
        if not np.allclose(self.P, np.swapaxes(self.P, -1, -2), rtol=0.0, atol=1e-9 * scale):
            raise ValueError("P must be symmetric (a cost-to-go's Hessian)")
        if np.linalg.eigvalsh(self.P).min() < -1e-9 * scale:
            raise ValueError("P must be positive semi-definite (a cost-to-go's Hessian)")

    def problems(self) -> int | None:
        return None if self.P.ndim == 2 else len(self.P)

    def _matrices(self, rows: NDArray[np.intp], count: int) -> Array:
        """The matrices of trajectories of problems ``rows``: (count, n, n)."""
        P = self.P[None] if self.P.ndim == 2 else self.P[rows]
        return np.broadcast_to(P, (count, *self.P.shape[-2:]))

    def value(self, X: Array, U: Array, rows: NDArray[np.intp]) -> Array:
        dx = X[:, -1] - self.x_ref
        return 0.5 * np.einsum("bi,bij,bj->b", dx, self._matrices(rows, len(dx)), dx)

    constant_hessian = True

    def add_derivatives(self, X: Array, U: Array, rows: NDArray[np.intp], d: CostDerivatives) -> None:
        self.add_gradient(X, U, rows, d)
        d.lxx[:, -1] += self._matrices(rows, len(X))

    def add_gradient(self, X: Array, U: Array, rows: NDArray[np.intp], d: CostDerivatives) -> None:
        d.lx[:, -1] += np.einsum("bij,bj->bi", self._matrices(rows, len(X)), X[:, -1] - self.x_ref)


def _constant_hessian(term: CostTerm) -> bool:
    """A term's ``constant_hessian``, honoured only where its ``add_gradient`` is defined at
    least as far down the class tree as its ``add_derivatives`` (a subclass overriding
    ``add_derivatives`` alone gets it called every iteration)."""
    return term.constant_hessian and fast_path_applies(term, "add_gradient", "add_derivatives")


def _check_out(out: CostDerivatives, B: int, N: int, n: int, m: int) -> None:
    """``out`` must be writable float64 derivatives of B trajectories of N steps, in either
    layout (see :meth:`CostDerivatives.zeros`)."""
    arrays = (out.lx, out.lu, out.lxx, out.luu, out.lux)
    shapes = tuple(a.shape for a in arrays)
    layouts = [
        ((B, N + 1, n), (B, N, m), (B, hx, n, n), (B, hu, m, m), (B, hu, m, n))
        for hx, hu in ((N + 1, N), (2, 1))
    ]
    if shapes not in layouts or not all(a.dtype == np.float64 and a.flags.writeable for a in arrays):
        raise ValueError(
            f"out must hold the derivatives of {B} trajectories of {N} steps ({n} states, {m} "
            f"controls), writable float64 (CostDerivatives.zeros({B}, {N}, {n}, {m})); got lx "
            f"{out.lx.shape}, lxx {out.lxx.shape}"
        )


class Cost:
    """A sum of cost terms."""

    def __init__(self, terms: Sequence[CostTerm]) -> None:
        self.terms = list(terms)
        if not self.terms:
            raise ValueError("a cost needs at least one term")
        for term in self.terms:
            if not isinstance(term, CostTerm):
                raise ValueError(f"cost terms must be CostTerm instances, got {type(term).__name__}")
        sizes = {t.problems() for t in self.terms} - {None}
        if len(sizes) > 1:
            raise ValueError(f"cost terms disagree on the number of problems: {sorted(sizes)}")
        self.size = sizes.pop() if sizes else None

    def __add__(self, other: Cost | CostTerm) -> Cost:
        return Cost(self.terms + (other.terms if isinstance(other, Cost) else [other]))

    def value(self, X: Array, U: Array, rows: NDArray[np.intp]) -> Array:
        """Total cost per trajectory (B,); inf where it is not finite."""
        X, U = kernel_array(X), kernel_array(U)
        with np.errstate(all="ignore"):
            total = sum(t.value(X, U, rows) for t in self.terms)
        return np.where(np.isfinite(total), total, np.inf)

    def derivatives(
        self, X: Array, U: Array, rows: NDArray[np.intp], out: CostDerivatives | None = None
    ) -> CostDerivatives:
        """Derivatives along trajectories, summed over the terms (into ``out``, zeroed, if given).

        When every term's Hessians are constant, they are held once for every step
        (:meth:`CostDerivatives.zeros` with ``constant``), and if ``out`` already holds this
        cost's Hessians for the same ``rows`` (an ILQR's next iteration), only the gradients
        are recomputed: the Hessians are most of the arrays, and writing them (and reading
        them in the backward pass) dominated the step. An ``out`` of the other layout is
        replaced.
        """
        B, N1, n = X.shape
        rows = np.asarray(rows)
        constant = all(_constant_hessian(t) for t in self.terms)
        kept = (
            constant
            and out is not None
            and out.hessian_of is not None
            and out.hessian_of[0] is self
            and np.array_equal(out.hessian_of[1], rows)
        )
        if out is not None:
            _check_out(out, B, N1 - 1, n, U.shape[2])
        if out is None or (out.constant != constant and N1 > 2):
            out = CostDerivatives.zeros(B, N1 - 1, n, U.shape[2], constant)
        else:
            for a in (out.lx, out.lu) if kept else (out.lx, out.lu, out.lxx, out.luu, out.lux):
                a.fill(0.0)
        X, U = kernel_array(X), kernel_array(U)
        for t in self.terms:
            (t.add_gradient if kept else t.add_derivatives)(X, U, rows, out)
        out.hessian_of = (self, rows.copy()) if constant else None
        return out
