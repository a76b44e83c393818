"""Readings of the paper's open details scored against its Table III.

Two measures of how near a reading comes to the paper's numbers, both the median over
Table III's twelve numbers of ``|log10(ours / paper)|`` (f1 floored at 0.01 degrees;
0 is the paper, 0.3 a factor of two, 1 a factor of ten):

* :func:`table_iii_distance` of the median objectives of random controllers (stage 1 of
  a search, :func:`score_reading`: cheap, no optimizer);
* :func:`picks_distance` of PSSA's four picks after a whole optimization (stage 2).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from posture_gym.experiments.paper import PAPER_TABLE_III
from posture_gym.experiments.reading import BUILT_IN, Reading

SAMPLES = 40
"""Random weight vectors per reading."""
FLOOR = np.array([0.01, 1e-9, 1e-9])
"""The floors of f1 (degrees), f2 and f3 before their logarithms: a dead f1 of 0 counts as
0.01 degrees."""


def log_ratios(ours: Any, paper: Any) -> np.ndarray:
    """``|log10(ours / paper)|`` of each number, ours floored by :data:`FLOOR`."""
    ours = np.maximum(np.asarray(ours, dtype=np.float64), FLOOR)
    return np.abs(np.log10(ours / np.asarray(paper, dtype=np.float64)))


def table_iii_distance(f: Any) -> float:
    """Median over Table III's twelve numbers of ``|log10(ours / paper)|``, with ``ours`` the
    reading's median ``(f1, f2, f3)`` for every case (f1 floored at 0.01 degrees)."""
    paper = np.array(list(PAPER_TABLE_III.values()))
    return float(np.median(log_ratios(np.broadcast_to(f, paper.shape), paper)))


def picks_distance(selections: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """How far PSSA's picks are from Table III: ``distance`` (the median over the twelve
    numbers), each case's own median (``cases``) and the largest of the twelve (``worst``)."""
    ratios = {
        case: log_ratios([selections[case][k] for k in ("f1", "f2", "f3")], paper)
        for case, paper in PAPER_TABLE_III.items()
    }
    every = np.concatenate(list(ratios.values()))
    return {
        "distance": float(np.median(every)),
        "worst": float(every.max()),
        "cases": {case: float(np.median(r)) for case, r in ratios.items()},
    }


def weight_draws(seed: int, samples: int = SAMPLES) -> np.ndarray:
    """The uniform draws (samples, 12) every reading scales to its own weight bounds."""
    return np.random.default_rng(seed).random((samples, 12))


def score_reading(reading: Reading, draws: np.ndarray) -> dict[str, Any]:
    """Random controllers (``draws`` scaled to the reading's weight bounds) under
    ``reading``: how many fall (a reading with constraints counts only its feasible
    controllers as standing), the 10th, 50th and 90th percentiles of f1-f3 of those that
    stand, and the distance of their medians to Table III (None if none stands)."""
    problem = reading.problem(record_history=False)
    weights = problem.xl + draws[:, : problem.n_var] * (problem.xu - problem.xl)
    obj, _, traj = problem.simulate(weights)
    ok = ~obj.fell
    if problem.feasibility is not None:
        ok &= np.all(problem.constraints(traj) <= 0, axis=1)
    samples = len(draws)
    row: dict[str, Any] = {
        "name": reading.name,
        "reading": reading.description,
        "falls": int((~ok).sum()),
        "samples": samples,
        "standing": float(ok.mean()) if samples else 0.0,
    }
    for key, values in (("f1", obj.f1), ("f2", obj.f2), ("f3", obj.f3)):
        row[key] = np.percentile(values[ok], [10, 50, 90]).tolist() if ok.any() else None
    medians = [row[k][1] if row[k] is not None else None for k in ("f1", "f2", "f3")]
    row["distance"] = table_iii_distance(medians) if None not in medians else None
    return row


def readings_sweep(seed: int, samples: int = SAMPLES) -> list[dict[str, Any]]:
    """:func:`score_reading` of every built-in reading on the same random weights."""
    return [score() for score in reading_scores(seed, samples)]


def reading_scores(seed: int, samples: int = SAMPLES) -> list[Callable[[], dict[str, Any]]]:
    """:func:`readings_sweep` as steps, one a reading (for work beside another)."""
    draws = weight_draws(seed, samples)
    return [functools.partial(score_reading, reading, draws) for reading in BUILT_IN.values()]
