"""MQEA against pymoo's NSGA-II at equal evaluation budgets on ZDT1-3 and DTLZ2.

For every problem and budget (the paper's 550 evaluations and 10,000), each algorithm
runs from the same seeds. Hypervolume uses one reference point per problem and budget,
common to all algorithms: 1.1 x the worst value of each objective over the union of
all final fronts. Reported: median and interquartile range of the hypervolume, and the
wall time per generation spent outside the problem evaluation (the algorithm's own
overhead). MQEA variants exercise the spec's switches.

    python benchmarks/moo_quality.py [--seeds 11] [--budgets 550 10000] [--variants]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.indicators.hv import HV
from pymoo.optimize import minimize
from pymoo.problems import get_problem

from optimizers import MQEA

PROBLEMS = {
    "ZDT1": lambda: get_problem("zdt1"),
    "ZDT2": lambda: get_problem("zdt2"),
    "ZDT3": lambda: get_problem("zdt3"),
    "DTLZ2": lambda: get_problem("dtlz2", n_obj=3),
}

ALGORITHMS = {
    "MQEA": lambda: MQEA(),
    "NSGA-II": lambda: NSGA2(pop_size=50),
}

VARIANTS = {
    "MQEA sorted-groups": lambda: MQEA(reference="sorted-groups"),
    "MQEA H-epsilon": lambda: MQEA(use_h_epsilon=True),
    "MQEA dtheta=0.05pi": lambda: MQEA(dtheta=0.05 * np.pi),
    "MQEA dtheta=0.002pi": lambda: MQEA(dtheta=0.002 * np.pi),
    "MQEA Gray": lambda: MQEA(gray=True),
}


class Timed(Problem):
    """Wraps a problem and accumulates the wall time spent evaluating it."""

    def __init__(self, inner: Problem) -> None:
        super().__init__(n_var=inner.n_var, n_obj=inner.n_obj, xl=inner.xl, xu=inner.xu)
        self.inner, self.seconds = inner, 0.0

    def _evaluate(self, X, out, *args, **kwargs):
        start = time.perf_counter()
        out["F"] = self.inner.evaluate(X, return_values_of=["F"])
        self.seconds += time.perf_counter() - start


@dataclass
class Run:
    front: np.ndarray
    overhead_per_gen: float


def run(problem_name: str, make_algo, budget: int, seed: int) -> Run:
    problem = Timed(PROBLEMS[problem_name]())
    start = time.perf_counter()
    res = minimize(problem, make_algo(), ("n_eval", budget), seed=seed)
    total = time.perf_counter() - start
    return Run(res.F, (total - problem.seconds) / res.algorithm.n_gen)


def summarise(values: list[float]) -> tuple[float, float, float]:
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return med, q1, q3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=11)
    parser.add_argument("--budgets", type=int, nargs="+", default=[550, 10000])
    parser.add_argument("--variants", action="store_true", help="also run MQEA with other switch settings")
    args = parser.parse_args()
    algos = {**ALGORITHMS, **(VARIANTS if args.variants else {})}
    print(
        f"seeds 0..{args.seeds - 1}; hypervolume: median [IQR]; "
        "overhead: ms per generation outside evaluation"
    )
    print()
    header = (
        "| problem | evals | ref point | "
        + " | ".join(algos)
        + " | MQEA / NSGA-II HV | overhead MQEA / NSGA-II |"
    )
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for name in PROBLEMS:
        for budget in args.budgets:
            runs = {a: [run(name, make, budget, s) for s in range(args.seeds)] for a, make in algos.items()}
            union = np.vstack([r.front for rs in runs.values() for r in rs])
            ref = 1.1 * union.max(axis=0)
            hv = HV(ref_point=ref)
            stats = {a: summarise([hv(r.front) for r in rs]) for a, rs in runs.items()}
            overhead = {a: np.median([r.overhead_per_gen for r in rs]) * 1e3 for a, rs in runs.items()}
            cells = [f"{m:.4g} [{lo:.4g}, {hi:.4g}]" for m, lo, hi in stats.values()]
            ratio = stats["MQEA"][0] / stats["NSGA-II"][0] if stats["NSGA-II"][0] > 0 else float("nan")
            print(
                f"| {name} | {budget} | ({', '.join(f'{v:.3g}' for v in ref)}) | "
                + " | ".join(cells)
                + f" | {ratio:.3f} | {overhead['MQEA']:.2f} / {overhead['NSGA-II']:.2f} ms"
                f" = {overhead['MQEA'] / overhead['NSGA-II']:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
