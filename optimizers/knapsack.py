"""The multi-objective 0/1 knapsack problem of Zitzler & Thiele (IEEE TEVC 1999), for pymoo.

``m`` knapsacks and ``n`` items; item ``j`` weighs ``w[i, j]`` in knapsack ``i`` and is
worth ``p[i, j]`` there. A solution ``x`` in {0, 1}^n maximises every knapsack's profit
``sum_j p[i, j] x_j`` subject to ``sum_j w[i, j] x_j <= c_i``. The generator draws
weights and profits as uniform integers in [10, 100] and sets every capacity to half the
knapsack's total weight (Zitzler & Thiele's distribution; their own random stream, and so
their exact instances, are not reproduced). pymoo minimises, so ``F = -profit``.

:class:`KnapsackRepair` (their greedy repair) removes selected items, lowest maximum
profit/weight ratio ``max_i p[i, j] / w[i, j]`` first, until every knapsack fits. Pass it
as an algorithm's ``repair=`` (NSGA-II, SPEA2, MQEA) and no infeasible solution is ever
evaluated. ``Knapsack._evaluate`` repairs too, so that an unrepaired input still
scores as the solution it becomes; its ``G`` is the load minus the capacity of what it
was given (``<= 0``, so a violation ``CV`` of 0, once repaired).

    >>> problem = Knapsack.generate(n_items=250, n_knapsacks=2, seed=1)
    >>> problem.n_var, problem.n_obj
    (250, 2)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pymoo.core.problem import Problem
from pymoo.core.repair import Repair

from optimizers._checks import integer


def _positive_matrix(name: str, value: ArrayLike) -> NDArray[np.float64]:
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be numbers (integers or floats), got dtype {raw.dtype}")
    arr = raw.astype(np.float64)
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty (knapsacks, items) matrix, got shape {arr.shape}")
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
        raise ValueError(f"{name} must be finite and > 0")
    return arr


class Knapsack(Problem):
    """Multi-objective 0/1 knapsack: ``n_items`` binary variables, one objective per knapsack.

    Args:
        weights: ``(m, n)`` positive weights.
        profits: ``(m, n)`` positive profits.
        capacities: ``(m,)`` positive capacities (default: half of each knapsack's total
            weight, as Zitzler & Thiele).
    """

    def __init__(self, weights: ArrayLike, profits: ArrayLike, capacities: ArrayLike | None = None) -> None:
        self.weights = _positive_matrix("weights", weights)
        self.profits = _positive_matrix("profits", profits)
        if self.profits.shape != self.weights.shape:
            raise ValueError(
                f"profits {self.profits.shape} and weights {self.weights.shape} must have one shape"
            )
        m, n = self.weights.shape
        if capacities is not None and np.asarray(capacities).dtype.kind not in "iuf":
            raise ValueError(f"capacities must be numbers, got {capacities!r}")
        cap = 0.5 * self.weights.sum(axis=1) if capacities is None else np.asarray(capacities, float)
        if cap.shape != (m,) or not (np.all(np.isfinite(cap)) and np.all(cap > 0)):
            raise ValueError(f"capacities must be {m} finite numbers > 0, got {capacities!r}")
        self.capacities = cap
        ratio = (self.profits / self.weights).max(axis=0)
        self.removal_order = np.argsort(ratio, kind="stable")
        """Items in the order the greedy repair drops them (lowest best ratio first)."""
        super().__init__(n_var=n, n_obj=m, n_ieq_constr=m, xl=0, xu=1, vtype=bool)

    @classmethod
    def generate(cls, n_items: int, n_knapsacks: int = 2, seed: int = 0) -> Knapsack:
        """A random instance from Zitzler & Thiele's distribution (integers in [10, 100])."""
        integer("n_items", n_items)
        integer("n_knapsacks", n_knapsacks)
        integer("seed", seed, minimum=0)
        rng = np.random.default_rng(seed)
        weights = rng.integers(10, 101, size=(n_knapsacks, n_items))
        profits = rng.integers(10, 101, size=(n_knapsacks, n_items))
        return cls(weights, profits)

    def _solutions(self, X: ArrayLike) -> NDArray[np.bool_]:
        """Solutions ``(P, n)`` of 0/1 (or bool) values, as bools; anything else a ValueError."""
        raw = np.asarray(X)
        if raw.ndim != 2 or raw.shape[1] != self.n_var:
            raise ValueError(f"solutions must have shape (P, {self.n_var}), got {raw.shape}")
        if raw.dtype != bool and not np.all((raw == 0) | (raw == 1)):
            raise ValueError("solutions must be 0/1 (or bool) in every item")
        return raw.astype(bool)

    def repair(self, X: ArrayLike) -> NDArray[np.bool_]:
        """Zitzler & Thiele's greedy repair of solutions ``(P, n)``, all at once: selected
        items leave in :attr:`removal_order` until every knapsack fits."""
        x = self._solutions(X)
        excess = x @ self.weights.T - self.capacities  # (P, m): weight to shed per knapsack
        xs = x[:, self.removal_order]  # selected items, in removal order
        shed = np.cumsum(xs[None, :, :] * self.weights[:, self.removal_order][:, None, :], axis=2)
        fits = np.all(shed >= excess.T[:, :, None], axis=0)  # (P, n): fits after dropping 0..t
        drop_upto = np.where(excess.max(axis=1) > 0, fits.argmax(axis=1), -1)
        keep = np.arange(self.n_var)[None, :] > drop_upto[:, None]
        out = np.zeros_like(x)
        out[:, self.removal_order] = xs & keep
        return out

    def profit(self, X: ArrayLike) -> NDArray[np.float64]:
        """Each knapsack's profit ``(P, m)`` of solutions ``(P, n)`` (as given, unrepaired)."""
        return self._solutions(X) @ self.profits.T

    def _evaluate(self, X: NDArray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        x = self._solutions(X)
        out["G"] = x @ self.weights.T - self.capacities
        out["F"] = -self.profit(self.repair(x))

    def normalised(self, F: ArrayLike) -> NDArray[np.float64]:
        """``1 - profit / total profit`` per knapsack, in [0, 1]: the hypervolume of these
        against the reference point 1 (no profit) is the fraction of the profit box
        ``[0, total]^m`` a front dominates."""
        return 1.0 + np.asarray(F, dtype=np.float64) / self.profits.sum(axis=1)


class KnapsackRepair(Repair):
    """pymoo's ``repair=`` for :class:`Knapsack`: its greedy repair, on the whole population."""

    def _do(self, problem: Any, X: NDArray, **kwargs: Any) -> NDArray[np.bool_]:
        return problem.repair(X)
