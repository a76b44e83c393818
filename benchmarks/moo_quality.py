"""MQEA, its isolation variant, NSGA-II and SPEA2 at equal evaluation budgets, with honest indicators.

    python benchmarks/moo_quality.py [--seeds 11] [--problems ZDT1 KP-2x250 ...]
        [--real-budgets 550 10000] [--knapsack-budgets 5000 25000]
        [--posture-budgets 550 2500] [--workers 2]

Every (problem, algorithm, budget, seed) is one run, a Dask task on a local cluster. The
workers import parts of the package when they start and the rest at their first task, so
do not edit the tree while a long run goes on: run it from a fixed checkout instead
(``git worktree add /tmp/bench HEAD`` and ``PYTHONPATH=/tmp/bench``).
Indicators, stated per row:

* ZDT1-3 and 3-objective DTLZ2 (true front known): hypervolume at the customary
  reference point, 1.1 in every objective (the true fronts lie in [0, 1]), and IGD+
  against pymoo's true front (lower is better);
* multi-objective 0/1 knapsack (Zitzler & Thiele's distribution, greedy repair, instance
  seed 0): objectives ``1 - profit / total profit`` per knapsack, hypervolume against
  the reference point 1 (no profit): the fraction of the profit box a front dominates.
  No true front is known, so no IGD+;
* ``PostureProblem`` (the paper's): no true front either; objectives normalised by the
  ideal and nadir of the union of every final front of that budget (said in the row),
  hypervolume at 1.1.

Reported: median [IQR] over seeds, and a Wilcoxon rank-sum p-value of each MQEA variant
against NSGA-II on the hypervolume. NSGA-II and SPEA2 use pymoo's defaults on real
variables, and binary random sampling, two-point crossover and bit-flip mutation with the
same repair on the knapsacks; MQEA observes one Q-bit per item there.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.stats import ranksums

from posture_gym.cluster import dask_client, run_tasks
from posture_gym.experiments.moo_suite import (
    ALGORITHM_NAMES,
    KNAPSACKS,
    POSTURE,
    REAL,
    indicators,
    one_run,
)


def count(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=count, default=11)
    parser.add_argument("--problems", nargs="+", default=[*REAL, *KNAPSACKS, POSTURE])
    parser.add_argument("--algorithms", nargs="+", default=list(ALGORITHM_NAMES), choices=ALGORITHM_NAMES)
    parser.add_argument("--real-budgets", type=count, nargs="+", default=[550, 10000])
    parser.add_argument("--knapsack-budgets", type=count, nargs="+", default=[5000, 25000])
    parser.add_argument("--posture-budgets", type=count, nargs="+", default=[550, 2500])
    parser.add_argument("--workers", type=count, default=None)
    args = parser.parse_args()
    known = [*REAL, *KNAPSACKS, POSTURE]
    unknown = set(args.problems) - set(known)
    if unknown:
        parser.error(f"unknown problems {sorted(unknown)}; choose from {', '.join(known)}")
    if "NSGA-II" not in args.algorithms:
        parser.error("--algorithms must include NSGA-II, the reference of every ratio and p-value")

    def budgets(name: str) -> list[int]:
        if name in KNAPSACKS:
            return args.knapsack_budgets
        return args.posture_budgets if name == POSTURE else args.real_budgets

    tasks = {
        f"{p}|{a}|{b}|{s}": (one_run, p, a, b, s)
        for p in args.problems
        for b in budgets(p)
        for a in args.algorithms
        for s in range(args.seeds)
    }
    with dask_client(workers=args.workers) as client:
        results = dict(run_tasks(client, tasks, "runs"))
    others = [a for a in args.algorithms if a.startswith("MQEA")]
    spent = {key: r["evaluations"] for key, r in results.items()}
    print(f"{args.seeds} seeds; median [IQR]; p: Wilcoxon rank-sum of the hypervolume against NSGA-II")
    print()
    head = "| problem | evals | indicators | " + " | ".join(f"{a} HV" for a in args.algorithms)
    head += (
        " | "
        + " | ".join(f"{a} / NSGA-II, p" for a in others)
        + " | IGD+ "
        + " / ".join(args.algorithms)
        + " |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for p in args.problems:
        for b in budgets(p):
            fronts = {
                a: [results[f"{p}|{a}|{b}|{s}"]["F"] for s in range(args.seeds)] for a in args.algorithms
            }
            hv, igd, stated = indicators(p, [f for fs in fronts.values() for f in fs])
            used = sorted({spent[f"{p}|{a}|{b}|{s}"] for a in args.algorithms for s in range(args.seeds)})
            spent_text = str(used[0]) if len(used) == 1 else f"{used[0]}-{used[-1]}"
            evals = str(b) if used == [b] else f"{b} (spent {spent_text})"
            hvs = {a: [hv(F) for F in fs] for a, fs in fronts.items()}
            med = {a: np.percentile(v, [50, 25, 75]) for a, v in hvs.items()}
            cells = [f"{m:.4f} [{lo:.4f}, {hi:.4f}]" for m, lo, hi in med.values()]
            ratios = []
            for a in others:
                if "NSGA-II" in hvs and med["NSGA-II"][0] > 0:
                    ratios.append(
                        f"{med[a][0] / med['NSGA-II'][0]:.3f}, {ranksums(hvs[a], hvs['NSGA-II']).pvalue:.3f}"
                    )
                else:
                    ratios.append("-")
            igd_cell = "-"
            if igd is not None:
                igd_cell = " / ".join(
                    f"{np.median([igd(F) if len(F) else np.inf for F in fs]):.4f}" for fs in fronts.values()
                )
            print(
                f"| {p} | {evals} | {stated} | "
                + " | ".join(cells)
                + " | "
                + " | ".join(ratios)
                + f" | {igd_cell} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
