"""Each place where docs/specification.md's MQEA reads its sources, measured on its own.

    python benchmarks/mqea_deviations.py [--seeds 11] [--problems KP-2x500 ...] [--workers 2]

The paper variant (the specification, ``MQEA()``) against one change each, on a panel
of problems at equal evaluations (docs/mqea_sources.md says what each source says):

* ``subpopulation best``: each subpopulation follows the best of its own group of the
  sorted global population (``reference="sorted-groups"``), the nearest reading of QEA's
  local migration, instead of a random archive member;
* ``one rotation per individual``: a Q-bit individual rotates once per generation, by
  its best observation against the reference (QEA observes each individual once), instead
  of once per observation;
* ``H-epsilon gate``: Han & Kim's 2004 gate with epsilon 0.01 after every generation;
* ``personal bests``: every individual keeps its own best, QEA's ``b_j``. This column is
  the whole isolation variant (``variant="isolation"``), not one change: the personal
  bests come with their weights, the global population as their migration and the
  ``1/m`` H-epsilon floor (docs/mqea_sources.md).

Reported: the median hypervolume of each change over the specification's (above 1 the
change helps) and a Wilcoxon rank-sum p-value, and NSGA-II's ratio for scale. Indicators
are those of ``benchmarks/moo_quality.py``.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from pymoo.optimize import minimize
from scipy.stats import ranksums

from optimizers import MQEA
from optimizers.knapsack import KnapsackRepair
from optimizers.mqea import beats
from optimizers.qbits import rotate, rotation_angles
from posture_gym.cluster import dask_client, run_tasks
from posture_gym.experiments.moo_suite import KNAPSACKS, POSTURE, indicators, make_algorithm, make_problem

PANEL = (
    ("KP-2x500", 25000),
    ("KP-3x500", 5000),
    ("KP-4x750", 5000),
    ("ZDT1", 10000),
    ("DTLZ2", 10000),
    ("Posture", 550),
)
CHANGES = (
    "specification",
    "subpopulation best",
    "one rotation per individual",
    "H-epsilon gate",
    "personal bests",
)


def once_per_individual() -> Any:
    """MQEA whose individuals rotate once per generation, by their best observation."""

    class OncePerIndividual(MQEA):
        def _rotate_toward_references(self) -> None:
            ref_bits, ref_keys = self._references()
            keys = self._obs_keys  # (s, n, K, 3)
            first = np.lexsort((keys[..., 2], keys[..., 1], keys[..., 0]), axis=-1)[..., :1]
            bits = np.take_along_axis(self._obs_bits, first[..., None], axis=2)[:, :, 0]
            best = np.take_along_axis(keys, first[..., None], axis=2)[:, :, 0]
            worse = beats(ref_keys[:, None, :], best)
            theta = rotation_angles(bits, ref_bits[:, None, :], self.dtheta) * worse[..., None]
            self.qbits = rotate(self.qbits, theta)

    return OncePerIndividual


def make_variant(change: str, repair: Any) -> Any:
    if change == "specification":
        return MQEA(repair=repair)
    if change == "subpopulation best":
        return MQEA(reference="sorted-groups", repair=repair)
    if change == "one rotation per individual":
        return once_per_individual()(repair=repair)
    if change == "H-epsilon gate":
        return MQEA(use_h_epsilon=True, epsilon=0.01, repair=repair)
    if change == "personal bests":
        return MQEA(variant="isolation", repair=repair)
    raise ValueError(f"unknown change {change!r}")


def one_run(problem_name: str, change: str, budget: int, seed: int) -> np.ndarray:
    """The final feasible front of one run, as a task."""
    problem = make_problem(problem_name)
    binary = problem_name in KNAPSACKS
    if change == "NSGA-II":
        algorithm = make_algorithm("NSGA-II", binary)
    else:
        algorithm = make_variant(change, KnapsackRepair() if binary else None)
    opt = minimize(problem, algorithm, ("n_eval", budget), seed=seed).opt
    keep = opt.get("CV").reshape(-1) <= 0
    if problem_name == POSTURE:
        keep &= opt.get("fell").reshape(-1) == 0
    return opt.get("F")[keep]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=11)
    parser.add_argument("--problems", nargs="+", default=[p for p, _ in PANEL], choices=[p for p, _ in PANEL])
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    if args.seeds < 1 or (args.workers is not None and args.workers < 1):
        parser.error("--seeds and --workers must be integers >= 1")
    panel = [(p, b) for p, b in PANEL if p in args.problems]
    names = (*CHANGES, "NSGA-II")
    tasks = {(p, c, b, s): (one_run, p, c, b, s) for p, b in panel for c in names for s in range(args.seeds)}
    with dask_client(workers=args.workers) as client:
        fronts = dict(run_tasks(client, {"|".join(map(str, k)): v for k, v in tasks.items()}, "runs"))
    print(f"{args.seeds} seeds; median hypervolume over the specification's; p: Wilcoxon rank-sum against it")
    print()
    print("| problem | evals | " + " | ".join(names[1:]) + " |")
    print("|---|---|" + "---|" * (len(names) - 1))
    for p, b in panel:
        per = {c: [fronts[f"{p}|{c}|{b}|{s}"] for s in range(args.seeds)] for c in names}
        hv, _, _ = indicators(p, [f for fs in per.values() for f in fs])
        hvs = {c: [hv(F) for F in fs] for c, fs in per.items()}
        ref = np.median(hvs["specification"])
        cells = [
            f"{np.median(hvs[c]) / ref:.3f} (p {ranksums(hvs[c], hvs['specification']).pvalue:.3f})"
            for c in names[1:]
        ]
        print(f"| {p} | {b} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
