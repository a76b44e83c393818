"""PSSA: preferred-solution selection with a lambda-fuzzy measure and a fuzzy integral.

A pymoo decision-making method: ``PSSA(preferences=(10, 2, 1), xi=0.25).do(res.F)``
returns the index of the preferred solution among the candidates ``F`` (minimised).

Steps (docs/specification.md section 3): preference ratios or a pairwise comparison matrix give
criterion weights; the interaction degree ``xi`` gives lambda (belief measure for
``xi < 0.5``, plausibility for ``xi > 0.5``, additive at 0.5) and the densities; each
candidate's partial evaluations ``h`` (1 = best on that objective among the candidates)
are integrated by the Choquet (or Sugeno) integral; the highest global evaluation wins.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pymoo.core.decision_making import DecisionMaking
from pymoo.util.normalization import PreNormalization

from optimizers._checks import keywords, refuse_unknown
from optimizers.fuzzy import (
    Capacity,
    LambdaMeasure,
    check_capacity,
    choquet,
    lambda_from_xi,
    pairwise_matrix,
    partial_evaluations,
    sugeno,
    weights_from_pairwise,
)

MEASURES = {"belief": 0.25, "plausibility": 0.75, "additive": 0.5}
"""Interaction degrees of the named measures (the paper's 0.25 and 0.75)."""

INTEGRALS = {"choquet": choquet, "sugeno": sugeno}


class PSSA(DecisionMaking):
    """Preferred-solution selection by a fuzzy integral over a lambda-fuzzy measure.

    Args:
        preferences: preference ratios per objective, e.g. ``(10, 2, 1)``
            (``a_ij = p_i / p_j``). Give this or ``pairwise``.
        pairwise: a positive reciprocal pairwise comparison matrix.
        xi: interaction degree in (0, 1); or
        measure: ``"belief"`` (xi = 0.25), ``"plausibility"`` (0.75) or ``"additive"`` (0.5).
            Default: belief.
        integral: ``"choquet"`` (default) or ``"sugeno"``.
        capacity: instead of the lambda-measure, any capacity on the objectives (a
            mapping from frozenset to value, or a callable); checked to be monotone and
            normalised.
        ideal, nadir, zero_to_one: pymoo's normalisation arguments. Partial evaluations
            use ``ideal``/``nadir`` as the bounds when given (here or to :meth:`do`), else
            the candidates' own min and max; given bounds must be finite, one per
            objective, with ``ideal < nadir`` in each.

    Example:
        >>> import numpy as np
        >>> F = np.array([[3.32, 231.03, 1.69], [2.76, 398.03, 2.59], [4.26, 188.59, 1.11]])
        >>> PSSA(preferences=(10, 2, 1), measure="plausibility").do(F)
        1
    """

    def __init__(
        self,
        preferences: ArrayLike | None = None,
        pairwise: ArrayLike | None = None,
        xi: float | None = None,
        measure: str | None = None,
        integral: str = "choquet",
        capacity: Capacity | None = None,
        **kwargs: Any,
    ) -> None:
        pymoo_keywords = keywords(PreNormalization.__init__)
        own = keywords(type(self).__init__, PSSA.__init__)
        refuse_unknown(type(self).__name__, kwargs, pymoo_keywords, own + pymoo_keywords)
        super().__init__(**kwargs)
        given = sum(v is not None for v in (preferences, pairwise, capacity))
        if given != 1:
            raise ValueError("give exactly one of preferences, pairwise or capacity")
        if xi is not None and measure is not None:
            raise ValueError("give xi or measure, not both")
        if measure is not None and measure not in MEASURES:
            raise ValueError(f"measure must be one of {sorted(MEASURES)}, got {measure!r}")
        if integral not in INTEGRALS:
            raise ValueError(f"integral must be one of {sorted(INTEGRALS)}, got {integral!r}")
        self.integral = integral
        if capacity is not None:
            if xi is not None or measure is not None:
                raise ValueError("xi and measure define a lambda-measure; a given capacity needs neither")
            self.capacity, self.weights, self.xi = capacity, None, None
            return
        matrix = pairwise_matrix(preferences) if preferences is not None else pairwise
        self.weights = weights_from_pairwise(matrix)
        self.xi = float(xi) if xi is not None else MEASURES[measure or "belief"]
        lambda_from_xi(self.xi)  # validates xi
        self.capacity = LambdaMeasure.from_weights(self.weights, self.xi)

    @property
    def n_criteria(self) -> int | None:
        return None if self.weights is None else len(self.weights)

    def do(
        self,
        F: ArrayLike,
        *args: Any,
        ideal: ArrayLike | None = None,
        nadir: ArrayLike | None = None,
        **kwargs: Any,
    ) -> Any:
        """Index of the preferred row of ``F``; None for an empty ``F`` (pymoo's convention).

        ``ideal`` and ``nadir`` bound the partial evaluations of this call (default: the
        constructor's, else the candidates' own range). ``return_global_evaluation=True``
        also returns every candidate's global evaluation.
        """
        F = np.asarray(F, dtype=np.float64)
        if F.ndim == 1:
            F = F[None, :] if F.size else F.reshape(0, 0)
        if F.ndim != 2:
            raise ValueError(f"F must have shape (n_points, n_objectives), got {F.shape}")
        if len(F) == 0:
            return None
        if not np.all(np.isfinite(F)):
            raise ValueError("F contains NaN or inf")
        n = self.n_criteria
        if n is not None and F.shape[1] != n:
            raise ValueError(f"F has {F.shape[1]} objectives but {n} preferences were given")
        lower = check_bound("ideal", self.ideal if ideal is None else ideal, F.shape[1])
        upper = check_bound("nadir", self.nadir if nadir is None else nadir, F.shape[1])
        if lower is not None and upper is not None and np.any(lower >= upper):
            raise ValueError(
                f"ideal must be below nadir in every objective, got ideal {lower.tolist()} "
                f"and nadir {upper.tolist()}"
            )
        low = F.min(axis=0) if lower is None else lower
        high = F.max(axis=0) if upper is None else upper
        with np.errstate(over="ignore"):
            span = high - low
        if not np.all(np.isfinite(span)):
            raise ValueError(
                f"the range of the objectives (nadir - ideal, or of F itself) overflows a float: "
                f"{span.tolist()}; rescale the objectives"
            )
        return super().do(F, *args, bounds=(lower, upper), **kwargs)

    def _do(
        self,
        F: NDArray[np.float64],
        return_global_evaluation: bool = False,
        bounds: tuple[NDArray[np.float64] | None, NDArray[np.float64] | None] = (None, None),
        **kwargs: Any,
    ) -> Any:
        if not isinstance(self.capacity, LambdaMeasure):
            check_capacity(self.capacity, F.shape[1])
        h = partial_evaluations(F, *bounds)
        scores = np.asarray(INTEGRALS[self.integral](h, self.capacity), dtype=np.float64)
        best = self._argmax_with_ties(scores, h)
        return (best, scores) if return_global_evaluation else best

    def _argmax_with_ties(self, scores: NDArray[np.float64], h: NDArray[np.float64]) -> int:
        """argmax; ties go to the candidate better on the most-weighted objective."""
        top = np.flatnonzero(scores >= scores.max() - 1e-12)
        if len(top) == 1:
            return int(top[0])
        key = int(np.argmax(self.weights)) if self.weights is not None else 0
        return int(top[np.argmax(h[top, key])])


def check_bound(name: str, value: ArrayLike | None, n_objectives: int) -> NDArray[np.float64] | None:
    """An ideal or nadir point: None, or ``n_objectives`` finite numbers."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n_objectives,):
        raise ValueError(f"{name} must have one value per objective ({n_objectives}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr
