"""Readings of the paper's open details scored against its Table III, on random controllers."""

from __future__ import annotations

from typing import Any

import numpy as np

from posture_gym.experiments.paper import PAPER_TABLE_III, READINGS
from posture_gym.tuning.problem import PostureProblem

SAMPLES = 40
"""Random weight vectors per reading."""


def table_iii_distance(f: Any) -> float:
    """Median over Table III's twelve numbers of ``|log10(ours / paper)|``, with ``ours`` the
    reading's median ``(f1, f2, f3)`` for every case (f1 floored at 0.01 degrees)."""
    ours = np.maximum(np.asarray(f, dtype=np.float64), [0.01, 1e-9, 1e-9])
    paper = np.array(list(PAPER_TABLE_III.values()))
    return float(np.median(np.abs(np.log10(ours / paper))))


def readings_sweep(seed: int, samples: int = SAMPLES) -> list[dict[str, Any]]:
    """Percentiles of f1-f3 over random weights under other readings of the paper (the same
    uniform draws scaled to each reading's weight bounds); a reading with constraints
    counts only its feasible controllers as standing."""
    rng = np.random.default_rng(seed)
    draws = rng.random((samples, 12))
    rows = []
    for _, name, kwargs in READINGS:
        problem = PostureProblem(record_history=False, **kwargs)
        weights = problem.xl + draws[:, : problem.n_var] * (problem.xu - problem.xl)
        obj, _, traj = problem.simulate(weights)
        ok = ~obj.fell
        if problem.feasibility is not None:
            ok &= np.all(problem.constraints(traj) <= 0, axis=1)
        row: dict[str, Any] = {"reading": name, "falls": int((~ok).sum()), "samples": samples}
        for key, values in (("f1", obj.f1), ("f2", obj.f2), ("f3", obj.f3)):
            row[key] = np.percentile(values[ok], [10, 50, 90]).tolist() if ok.any() else None
        medians = [row[k][1] if row[k] is not None else None for k in ("f1", "f2", "f3")]
        row["distance"] = table_iii_distance(medians) if None not in medians else None
        rows.append(row)
    return rows
