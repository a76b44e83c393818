"""How many of the held-out pushes can any weights survive? Tune on the held-out set itself.

Not a held-out result (the set is the training set here): an upper bound on what tuning
on any other set could reach on it, with and without the contact constraints of a real
foot. NSGA-II on ``PostureProblem(scenarios="held-out")`` with the feasible experiment's
converged ILQR and weight bounds; prints the fewest pushes fallen by any individual of the
final population, and that individual's objectives (mean over the set).

    python benchmarks/held_out_bound.py [--generations 20] [--pop-size 50] [--seed 1]

Measured (docs/robustness.md): unconstrained, the final
population has weights standing on all ten; with the contact constraints none stands on
more than six.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.optimize import minimize

from posture_gym.control.feasibility import Feasibility
from posture_gym.tuning.problem import FEASIBLE_WEIGHT_UPPER, PostureProblem


def bound(constrained: bool, pop_size: int, generations: int, seed: int) -> dict:
    problem = PostureProblem(
        scenarios="held-out",
        feasibility=Feasibility() if constrained else None,
        weight_upper=FEASIBLE_WEIGHT_UPPER,
        max_iter=20,
        tol=1e-6,
        record_history=False,
    )
    started = time.perf_counter()
    res = minimize(problem, NSGA2(pop_size=pop_size), ("n_gen", generations), seed=seed)
    X = res.pop.get("X")
    out = problem.evaluate(X, return_as_dictionary=True)
    fell = np.rint(out["fell"] * len(problem.scenarios)).astype(int)
    best = int(np.lexsort((out["F"][:, 1], fell))[0])
    return {
        "constrained": constrained,
        "fewest_falls": int(fell[best]),
        "F": out["F"][best].round(3).tolist(),
        "seconds": round(time.perf_counter() - started, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pop-size", type=int, default=50)
    parser.add_argument("--generations", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    if args.pop_size < 4 or args.generations < 1 or args.seed < 0:
        parser.error("--pop-size must be >= 4, --generations >= 1 and --seed >= 0")
    print("| contact constraints | fewest held-out pushes fallen | its f1, f2, f3 (mean) | time (s) |")
    print("|---|---|---|---|")
    for constrained in (False, True):
        r = bound(constrained, args.pop_size, args.generations, args.seed)
        print(f"| {'yes' if constrained else 'no'} | {r['fewest_falls']}/10 | {r['F']} | {r['seconds']} |")


if __name__ == "__main__":
    main()
