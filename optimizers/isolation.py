"""Personal bests for ``MQEA(variant="isolation")``: each Q-bit individual's own niche.

Every Q-bit individual ``j`` owns a weight vector ``w_j`` and keeps a personal best
``b_j``: the best solution it has met under its own Tchebycheff scalarisation

    g_j(F) = max_i w_ji (F_i - z_i) / (nadir_i - z_i),

with ``z`` and ``nadir`` the ideal and nadir of the feasible global population (so the
ordering adapts to the front's scale, as the posture objectives need). Each generation
``b_j`` becomes the best of itself, the individual's ``K`` observations and the global
population under ``g_j``; infeasible solutions rank after every feasible one, by
violation. This is QEA's scalar lookup (Han & Kim 2002) applied per individual: the
observation ``x`` is "worse than ``b``" when ``g_j(x) > g_j(b_j)``. docs/mqea_sources.md
says why this reading of MQEA/I was chosen and what it measured.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from pymoo.core.population import Population
from pymoo.util.ref_dirs import get_reference_directions

INFEASIBLE = 1e12
"""Scalarised value added to a violation, so every infeasible solution ranks last."""


@lru_cache(maxsize=16)
def _simplex_directions(n_obj: int, n_individuals: int) -> NDArray[np.float64]:
    return get_reference_directions("energy", n_obj, n_individuals, seed=1)


def isolation_weights(n_obj: int, n_individuals: int) -> NDArray[np.float64]:
    """One weight vector per individual, spread over the simplex, ``(n_individuals, n_obj)``.

    One individual: equal weights; two objectives: evenly spaced, both extremes included;
    more objectives than individuals: the first unit directions; otherwise pymoo's
    Riesz-energy directions (seeded, so deterministic). Zero weights are raised to ``1e-6`` so every
    objective counts a little (no weakly dominated personal bests).
    """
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
    """``g_j`` of every member under every weight, ``(len(weights), len(pop))``."""
    F = (np.asarray(pop.get("F"), dtype=float) - ideal) / span
    g = np.max(weights[:, None, :] * F[None, :, :], axis=-1)
    cv = np.asarray(pop.get("CV"), dtype=float).reshape(1, -1)
    return np.where(cv > 0, INFEASIBLE + cv, g)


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
    generation. Returns ``(bests, not_worse)`` with ``not_worse`` of shape
    ``(len(weights), n_observations)``: the lookup's third column.
    """
    q, k = len(weights), n_observations
    if len(observations) != q * k:
        raise ValueError(f"expected {q} x {k} observations, got {len(observations)}")
    feasible = population[np.asarray(population.get("CV"), dtype=float).reshape(-1) <= 0]
    front = np.asarray((feasible if len(feasible) else population).get("F"), dtype=float)
    ideal, nadir = front.min(axis=0), front.max(axis=0)
    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    rows = np.arange(q)
    g_obs = tchebycheff(observations, weights, ideal, span).reshape(q, q, k)[rows, rows]
    g_pop = tchebycheff(population, weights, ideal, span)
    own, other = np.argmin(g_obs, axis=1), np.argmin(g_pop, axis=1)
    from_pop = g_pop[rows, other] < g_obs[rows, own]
    new = observations[rows * k + own]
    new[from_pop] = population[other[from_pop]]
    g_new = np.where(from_pop, g_pop[rows, other], g_obs[rows, own])
    if best is not None:
        g_old = tchebycheff(best, weights, ideal, span)[rows, rows]
        keep = g_old <= g_new
        new[keep] = best[keep]
        g_new = np.where(keep, g_old, g_new)
    return new, g_obs <= g_new[:, None]
