"""Fuzzy measures and fuzzy integrals for preference-based selection.

* Pairwise comparison matrices to criterion weights (row sums over the total).
* Sugeno lambda-measures: lambda from the interaction degree ``xi``, densities for a
  given lambda, lambda for given densities, the measure of any subset.
* Choquet and Sugeno integrals for any capacity: a mapping from ``frozenset`` of
  criterion indices to value, or a callable on such sets (monotone, ``g(empty) = 0``,
  ``g(all) = 1``; :func:`check_capacity` verifies it).

All integrals are vectorised over candidates: ``h`` of shape ``(n_points, n_criteria)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

Capacity = Mapping[frozenset, float] | Callable[[frozenset], float]
"""A fuzzy measure: its value on each subset of criteria, as a table or a function."""

_BELIEF_XI, _PLAUSIBILITY_XI = 0.25, 0.75


def _positive_vector(name: str, values: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-d sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be positive and finite, got {arr.tolist()}")
    return arr


def pairwise_matrix(preferences: ArrayLike) -> NDArray[np.float64]:
    """``a_ij = p_i / p_j`` from preference ratios ``p`` (e.g. ``(10, 2, 1)``)."""
    p = _positive_vector("preferences", preferences)
    return p[:, None] / p[None, :]


def check_pairwise(matrix: ArrayLike, rtol: float = 1e-9) -> NDArray[np.float64]:
    """Validate a pairwise comparison matrix: square, positive, ``a_ji = 1 / a_ij``."""
    a = np.asarray(matrix, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
        raise ValueError(f"a pairwise matrix must be square and non-empty, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError("a pairwise matrix must have positive finite entries")
    bad = ~np.isclose(a * a.T, 1.0, rtol=rtol, atol=0.0)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(
            f"a pairwise matrix must be reciprocal (a_ji = 1 / a_ij): a[{i},{j}] = {a[i, j]:g}, "
            f"a[{j},{i}] = {a[j, i]:g}"
        )
    return a


def weights_from_pairwise(matrix: ArrayLike) -> NDArray[np.float64]:
    """Criterion weights: row sums divided by the total sum of the matrix."""
    a = check_pairwise(matrix)
    return a.sum(axis=1) / a.sum()


XI_MIN = 1e-6
"""The interaction degree's distance from 0 and 1 (lambda 1e12 and -1 + 4e-6 at its ends)."""


def lambda_from_xi(xi: float) -> float:
    """``lambda = (1 - xi)^2 / xi^2 - 1``: 8 at xi = 0.25 (belief), 0 at 0.5, -8/9 at 0.75."""
    if not (isinstance(xi, (int, float, np.floating)) and 0.0 < xi < 1.0):
        raise ValueError(f"the interaction degree xi must lie in (0, 1), got {xi!r}")
    if not XI_MIN <= xi <= 1.0 - XI_MIN:  # lambda overflows near 0 and rounds to -1 near 1
        raise ValueError(
            f"the interaction degree xi = {xi!r} is too close to {0 if xi < 0.5 else 1} for a usable "
            f"lambda-measure; use xi in [{XI_MIN:g}, 1 - {XI_MIN:g}]"
        )
    return (1.0 - xi) ** 2 / xi**2 - 1.0


def densities_for_lambda(weights: ArrayLike, lam: float) -> NDArray[np.float64]:
    """Densities ``g_i = s w_i`` whose lambda-measure is normalised for the given lambda.

    The scale ``s > 0`` is the unique root of ``prod_i (1 + lam s w_i) = 1 + lam``.
    """
    w = _positive_vector("weights", weights)
    w = w / w.sum()
    if not (math.isfinite(lam) and lam > -1.0):
        raise ValueError(f"lambda must be finite and > -1, got {lam}")
    if abs(lam) < 1e-14 or w.size == 1:
        return w.copy()

    def excess(s: float) -> float:
        return float(np.prod(1.0 + lam * s * w) - (1.0 + lam))

    if lam > 0:  # the product grows from 1: root in (0, 1]
        s = brentq(excess, 0.0, 1.0, xtol=1e-15, rtol=1e-15)
    else:  # the product shrinks to 0 at s = -1 / (lam w_max): root before that
        s = brentq(excess, 0.0, -1.0 / (lam * w.max()), xtol=1e-15, rtol=1e-15)
    return s * w


def lambda_for_densities(densities: ArrayLike) -> float:
    """The classic direction: the lambda in (-1, 0) or (0, inf) normalising given densities.

    Solves ``prod_i (1 + lam g_i) = 1 + lam``; 0 when the densities sum to 1.
    """
    g = np.asarray(densities, dtype=np.float64)
    if g.ndim != 1 or g.size < 2 or not np.all(np.isfinite(g)) or np.any(g <= 0) or np.any(g >= 1):
        raise ValueError(f"densities must be at least two values in (0, 1), got {g.tolist()}")
    total = g.sum()
    if abs(total - 1.0) < 1e-12:
        return 0.0

    def reduced(lam: float) -> float:  # (prod(1 + lam g) - 1) / lam - 1, accurate near 0
        return float(np.expm1(np.log1p(lam * g).sum()) / lam - 1.0)

    if total > 1.0:
        return brentq(reduced, -1.0, -1e-300, xtol=1e-300, rtol=1e-15)
    hi = 1.0
    while reduced(hi) < 0:
        hi *= 2.0
    return brentq(reduced, 1e-300, hi, xtol=1e-15, rtol=1e-15)


class LambdaMeasure:
    """The Sugeno lambda-measure of densities ``g`` and parameter ``lam``.

    ``g(A) = (prod_{i in A} (1 + lam g_i) - 1) / lam`` (the sum when ``lam = 0``).
    Callable on any subset (an iterable of criterion indices).
    """

    def __init__(self, densities: ArrayLike, lam: float) -> None:
        self.densities = np.asarray(densities, dtype=np.float64)
        self.lam = float(lam)
        self.n = self.densities.size

    @classmethod
    def from_weights(cls, weights: ArrayLike, xi: float) -> LambdaMeasure:
        lam = lambda_from_xi(xi)
        return cls(densities_for_lambda(weights, lam), lam)

    def __call__(self, subset: Iterable[int]) -> float:
        idx = np.fromiter(subset, dtype=int)
        if idx.size and (idx.min() < 0 or idx.max() >= self.n):
            raise ValueError(f"subset {sorted(idx.tolist())} has criteria outside 0..{self.n - 1}")
        g = self.densities[idx]
        if abs(self.lam) < 1e-14:
            return float(g.sum())
        return float((np.prod(1.0 + self.lam * g) - 1.0) / self.lam)

    def table(self) -> NDArray[np.float64]:
        """The measure of every subset, indexed by bitmask (bit i = criterion i)."""
        return capacity_table(self, self.n)

    def __repr__(self) -> str:
        return f"LambdaMeasure(densities={self.densities.round(6).tolist()}, lam={self.lam:.6g})"


def _subset(mask: int, n: int) -> frozenset:
    return frozenset(i for i in range(n) if mask >> i & 1)


def capacity_table(capacity: Capacity, n: int) -> NDArray[np.float64]:
    """Values of a capacity on all ``2**n`` subsets, indexed by bitmask."""
    get = capacity.__getitem__ if isinstance(capacity, Mapping) else capacity
    try:
        table = np.array([float(get(_subset(m, n))) for m in range(1 << n)])
    except KeyError as exc:
        raise ValueError(f"the capacity has no value for the subset {set(exc.args[0])}") from None
    return table


def check_capacity(capacity: Capacity, n: int, atol: float = 1e-9) -> NDArray[np.float64]:
    """Verify a capacity on ``n`` criteria: ``g(empty) = 0``, ``g(all) = 1``, monotone.

    Returns its table (see :func:`capacity_table`); raises ``ValueError`` otherwise.
    """
    table = capacity_table(capacity, n)
    if not np.all(np.isfinite(table)):
        raise ValueError("a capacity must be finite on every subset")
    if abs(table[0]) > atol:
        raise ValueError(f"a capacity needs g(empty set) = 0, got {table[0]:g}")
    if abs(table[-1] - 1.0) > atol:
        raise ValueError(f"a capacity needs g(all criteria) = 1, got {table[-1]:g}")
    for mask in range(1 << n):
        for i in range(n):
            if not mask >> i & 1 and table[mask | 1 << i] < table[mask] - atol:
                raise ValueError(
                    f"a capacity must be monotone: g({set(_subset(mask | 1 << i, n))}) = "
                    f"{table[mask | 1 << i]:g} < g({set(_subset(mask, n))}) = {table[mask]:g}"
                )
    return table


def _sorted_with_tail_measures(
    h: ArrayLike, capacity: Capacity
) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    values = np.asarray(h, dtype=np.float64)
    single = values.ndim == 1
    values = np.atleast_2d(values)
    if values.ndim != 2 or values.shape[1] == 0:
        raise ValueError(
            f"partial evaluations must have shape (n_criteria,) or (n_points, n_criteria), got {values.shape}"
        )
    if not np.all(np.isfinite(values)):
        raise ValueError("partial evaluations must be finite")
    n = values.shape[1]
    table = capacity.table() if isinstance(capacity, LambdaMeasure) else check_capacity(capacity, n)
    if table.size != 1 << n:
        raise ValueError(f"the capacity is defined on {int(np.log2(table.size))} criteria, h has {n}")
    order = np.argsort(values, axis=1, kind="stable")
    ascending = np.take_along_axis(values, order, axis=1)
    bits = np.left_shift(1, order)
    tails = np.cumsum(bits[:, ::-1], axis=1)[:, ::-1]  # mask of criteria (k)..(n)
    return ascending, table[tails], single


def choquet(h: ArrayLike, capacity: Capacity) -> NDArray[np.float64] | float:
    """Choquet integral ``sum_k (h_(k) - h_(k-1)) g({(k), ..., (n)})`` of each row of ``h``."""
    ascending, tail, single = _sorted_with_tail_measures(h, capacity)
    steps = np.diff(ascending, axis=1, prepend=0.0)
    out = (steps * tail).sum(axis=1)
    return float(out[0]) if single else out


def sugeno(h: ArrayLike, capacity: Capacity) -> NDArray[np.float64] | float:
    """Sugeno integral ``max_k min(h_(k), g({(k), ..., (n)}))`` of each row of ``h``."""
    ascending, tail, single = _sorted_with_tail_measures(h, capacity)
    out = np.minimum(ascending, tail).max(axis=1)
    return float(out[0]) if single else out


def partial_evaluations(
    F: ArrayLike, lower: Sequence[float] | None = None, upper: Sequence[float] | None = None
) -> NDArray[np.float64]:
    """``h = (upper - f) / (upper - lower)`` in [0, 1], 1 = best, per objective (minimised).

    Bounds default to the candidates' own min and max; a constant objective gives 1.
    """
    F = np.asarray(F, dtype=np.float64)
    lo = F.min(axis=0) if lower is None else np.asarray(lower, dtype=np.float64)
    hi = F.max(axis=0) if upper is None else np.asarray(upper, dtype=np.float64)
    span = hi - lo
    flat = span <= 0
    h = (hi - F) / np.where(flat, 1.0, span)
    h[:, flat] = 1.0
    return np.clip(h, 0.0, 1.0)
