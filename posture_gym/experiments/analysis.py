"""What a run's front says: PSSA's picks re-simulated, rank correlations, the paper's findings."""

from __future__ import annotations

from typing import Any

import numpy as np

from optimizers import PSSA
from posture_gym.experiments.paper import CASES, PAPER_TABLE_III
from posture_gym.tuning.problem import PostureProblem


def select(front: np.ndarray, standing: np.ndarray) -> dict[str, int]:
    """PSSA's pick for each case, among the front's standing members (all if none stand)."""
    pool = np.flatnonzero(standing) if standing.any() else np.arange(len(front))
    return {label: int(pool[PSSA(preferences=prefs, xi=xi).do(front[pool])]) for label, prefs, xi in CASES}


def selections_of(problem: PostureProblem, front_pop: Any) -> dict[str, Any]:
    """PSSA's four picks on an archive, re-simulated: their objectives, weights and trajectories."""
    front, X = front_pop.get("F"), front_pop.get("X")
    standing = front_pop.get("fell") == 0
    picks = select(front, standing)
    labels = list(picks)
    obj, _, traj = problem.simulate(X[[picks[label] for label in labels]])
    selections = {
        label: {
            "index": picks[label],
            "weights": X[picks[label]].tolist(),
            **obj.row(k),
            "paper": dict(zip(("f1", "f2", "f3"), PAPER_TABLE_III[label], strict=True)),
        }
        for k, label in enumerate(labels)
    }
    corr = rank_correlations(front[standing] if standing.sum() >= 3 else front)
    return {
        "front": front,
        "X": X,
        "standing": standing,
        "picks": picks,
        "traj": traj,
        "selections": selections,
        "correlations": corr,
        "checks": qualitative_checks(front, standing, picks, corr),
    }


def average_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n with ties averaged (scipy.stats.rankdata's "average", without importing
    scipy.stats, which takes half a second)."""
    sorter = np.argsort(x, kind="mergesort")
    inverse = np.empty(len(x), dtype=np.intp)
    inverse[sorter] = np.arange(len(x))
    xs = x[sorter]
    new = np.r_[True, xs[1:] != xs[:-1]]
    dense = new.cumsum()[inverse]
    count = np.r_[np.nonzero(new)[0], len(x)]
    return 0.5 * (count[dense] + count[dense - 1] + 1)


def rank_correlations(front: np.ndarray) -> dict[str, float | None]:
    """Spearman rank correlations between the objectives over a front."""
    out: dict[str, float | None] = {}
    for a, b in ((0, 1), (0, 2), (1, 2)):
        if len(front) < 3 or np.ptp(front[:, a]) == 0 or np.ptp(front[:, b]) == 0:
            out[f"f{a + 1}-f{b + 1}"] = None
        else:
            ra, rb = average_ranks(front[:, a]), average_ranks(front[:, b])
            out[f"f{a + 1}-f{b + 1}"] = float(np.corrcoef(ra, rb)[0, 1])
    return out


def imbalance(front: np.ndarray, i: int) -> float:
    """The worst of a solution's objectives, each scaled to [0, 1] over the front."""
    span = np.where(np.ptp(front, axis=0) > 0, np.ptp(front, axis=0), 1.0)
    return float(((front[i] - front.min(axis=0)) / span).max())


def qualitative_checks(
    front: np.ndarray, standing: np.ndarray, picks: dict[str, int], corr: dict[str, float | None]
) -> dict[str, bool]:
    """The paper's qualitative findings, tested on our front (its standing members)."""
    pool = front[standing] if standing.any() else front
    checks = {}
    for case, most in (("Case 1", 0), ("Case 2", 2)):
        plaus, belief = picks[f"{case} (plausibility)"], picks[f"{case} (belief)"]
        checks[f"{case}: the plausibility pick is the front's extreme in f{most + 1}"] = bool(
            front[plaus, most] <= pool[:, most].min() + 1e-12
        )
        checks[f"{case}: the belief pick is at least as balanced as the plausibility pick"] = bool(
            imbalance(pool, int(np.argmin(np.abs(pool - front[belief]).sum(1))))
            <= imbalance(pool, int(np.argmin(np.abs(pool - front[plaus]).sum(1)))) + 1e-12
        )
    checks["f2 and f3 correlate positively"] = bool((corr["f2-f3"] or 0) > 0)
    checks["f1 correlates negatively with f2"] = bool((corr["f1-f2"] or 0) < 0)
    checks["f1 correlates negatively with f3"] = bool((corr["f1-f3"] or 0) < 0)
    return checks
