"""Personal bests for ``MQEA(variant="isolation")``: each Q-bit individual's own niche.

Every Q-bit individual ``j`` owns a weight vector ``w_j`` and keeps a personal best
``b_j``: the best solution it has met under its own augmented Tchebycheff scalarisation

    g_j(F) = max_i w_ji F'_i + RHO * sum_i w_ji F'_i,   F' = (F - ideal) / (worst - ideal),

with ``ideal`` and ``worst`` the best and worst objective values of the feasible global
population (so the ordering adapts to the front's scale, as the posture objectives
need). Each generation ``b_j`` becomes the best of itself, the individual's ``K``
observations and the global population under ``g_j``; feasible solutions come first,
then infeasible ones by violation (pymoo's rule), then any with a NaN objective. This is
QEA's scalar lookup (Han & Kim 2002) applied per individual: an observation ``x`` is
"worse than ``b``" when its key is worse than ``b_j``'s. docs/mqea_sources.md says why
this reading of MQEA/I was chosen and what it measured.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from pymoo.core.population import Population
from pymoo.util.ref_dirs import get_reference_directions

from optimizers._checks import integer

RHO = 1e-4
"""Weight of the augmented Tchebycheff term: it breaks ties of the max toward the solution
that is better in the other objectives, so a weakly dominated best is always replaced."""


@lru_cache(maxsize=16)
def _simplex_directions(n_obj: int, n_individuals: int) -> NDArray[np.float64]:
    return get_reference_directions("energy", n_obj, n_individuals, seed=1)


def isolation_weights(n_obj: int, n_individuals: int) -> NDArray[np.float64]:
    """One weight vector per individual, spread over the simplex, ``(n_individuals, n_obj)``.

    One individual: equal weights; two objectives: evenly spaced, both extremes included;
    more objectives than individuals: the first unit directions; otherwise pymoo's
    Riesz-energy directions (seeded, so deterministic; they take seconds beyond a few
    hundred individuals). Zero weights are raised to ``1e-6``.
    """
    integer("n_obj", n_obj)
    integer("n_individuals", n_individuals)
    if n_obj == 1 or n_individuals == 1:
        w = np.full((n_individuals, n_obj), 1.0 / n_obj)
    elif n_obj == 2:
        t = np.linspace(0.0, 1.0, n_individuals)
        w = np.stack([t, 1.0 - t], axis=1)
    elif n_individuals < n_obj:
        w = np.eye(n_obj)[:n_individuals]
    else:
        w = _simplex_directions(n_obj, n_individuals).copy()
    return np.maximum(w, 1e-6)


def tchebycheff(
    pop: Population, weights: NDArray[np.float64], ideal: NDArray, span: NDArray
) -> NDArray[np.float64]:
    """Augmented Tchebycheff value of every member under every weight,
    ``(len(weights), len(pop))``: ``max_i w_i f'_i + RHO * sum_i w_i f'_i`` with
    ``f' = (F - ideal) / span``. NaN where an objective is NaN."""
    F = (np.asarray(pop.get("F"), dtype=float) - ideal) / span
    wf = weights[:, None, :] * F[None, :, :]
    return np.max(wf, axis=-1) + RHO * np.sum(wf, axis=-1)


def ranking_keys(pop: Population, g: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lexicographic keys ``(class, violation, g)`` of scalarised values ``g`` (q, len(pop)),
    smaller is better, shape ``(q, len(pop), 3)``: class 0 feasible with finite objectives,
    1 infeasible (ordered by violation, as pymoo's constraint domination), 2 with a NaN
    or infinite objective or violation."""
    cv = np.broadcast_to(np.asarray(pop.get("CV"), dtype=float).reshape(1, -1), g.shape)
    broken = ~np.isfinite(g) | ~np.isfinite(cv)
    cls = np.where(broken, 2.0, np.where(cv > 0, 1.0, 0.0))
    return np.stack([cls, np.where(cls == 1, cv, 0.0), np.where(cls == 0, g, 0.0)], axis=-1)


def _first(keys: NDArray[np.float64]) -> NDArray[np.int64]:
    """Index of the smallest key along axis 1 of ``(q, c, 3)``; ties go to the first."""
    return np.lexsort((keys[..., 2], keys[..., 1], keys[..., 0]), axis=-1)[:, 0]


def _worse(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Key ``a`` strictly worse than key ``b`` (broadcast over leading axes)."""
    a0, a1, a2, b0, b1, b2 = a[..., 0], a[..., 1], a[..., 2], b[..., 0], b[..., 1], b[..., 2]
    return (a0 > b0) | ((a0 == b0) & ((a1 > b1) | ((a1 == b1) & (a2 > b2))))


def personal_bests(
    weights: NDArray[np.float64],
    best: Population | None,
    observations: Population,
    population: Population,
    n_observations: int,
) -> tuple[Population, NDArray[np.bool_]]:
    """New personal bests, and which observations are not worse than their new best.

    ``observations`` holds each individual's ``n_observations`` in order (individual
    ``j``'s are ``j * K ... j * K + K - 1``); ``best`` is ``None`` at the first
    generation. The new best of ``j`` is the best under ``g_j`` of its old best, its
    observations and ``population``, ties in that order (an old best is kept unless
    something beats it). The normalisation is the ideal and worst objective values of the
    feasible members of ``population`` with finite objectives (of all members if none is
    feasible). Returns ``(bests, not_worse)`` with ``not_worse`` of shape
    ``(len(weights), n_observations)``: the lookup's third column.
    """
    q, k = len(weights), n_observations
    if len(observations) != q * k:
        raise ValueError(f"expected {q} x {k} observations, got {len(observations)}")
    F = np.asarray(population.get("F"), dtype=float)
    cv = np.asarray(population.get("CV"), dtype=float).reshape(-1)
    finite = np.all(np.isfinite(F), axis=1)
    use = finite & (cv <= 0) if np.any(finite & (cv <= 0)) else finite
    if np.any(use):
        ideal, worst = F[use].min(axis=0), F[use].max(axis=0)
    else:
        ideal, worst = np.zeros(F.shape[1]), np.ones(F.shape[1])
    span = np.where(worst > ideal, worst - ideal, 1.0)
    rows = np.arange(q)
    with np.errstate(invalid="ignore"):
        own = ranking_keys(observations, tchebycheff(observations, weights, ideal, span))
        own = own.reshape(q, q, k, 3)[rows, rows]  # (q, K, 3): j's observations under g_j
        pool = ranking_keys(population, tchebycheff(population, weights, ideal, span))
        candidates = [own, pool]
        if best is not None:
            old = ranking_keys(best, tchebycheff(best, weights, ideal, span))[rows, rows]
            candidates.insert(0, old[:, None, :])
    keys = np.concatenate(candidates, axis=1)
    choice = _first(keys)
    offset = 0 if best is None else 1
    members = Population.merge(*([best] if best is not None else []), observations, population)
    # flat index into members: old best j, observation j*K + c, population member
    flat = np.where(
        choice < offset,
        rows,
        np.where(
            choice < offset + k,
            (0 if best is None else q) + rows * k + (choice - offset),
            (0 if best is None else q) + q * k + (choice - offset - k),
        ),
    )
    new_keys = keys[rows, choice]
    return members[flat], ~_worse(own, new_keys[:, None, :])
