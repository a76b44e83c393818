"""The contact penalty's compiled value against its numpy form, side by side in one process.

The feasible experiment's ILQR prices every line-search candidate with the contact
penalty. ``FeasibilityPenalty.value`` computes it in one compiled pass a trajectory
(``posture_gym/kernels/contact.py``: ``penalty_values_range``, summing in numpy's
order); ``FeasibilityPenalty.reference_value`` is the numpy form it replaced (the
constraint arrays, then ``np.maximum``, squares and sums). Both give the same bits. This
times, alternately on the same inputs:

1. the value alone, on candidate batches of a line search (50 and 500 trajectories of
   the reproduction's 500 steps, states near upright);
2. a whole generation of the reproduction's feasible experiment (50 controllers, a
   converged ILQR each), its penalty priced one way or the other.

Printed: the best and the median time of each, and the ratios compiled / numpy.

    python benchmarks/penalty_speed.py [--rounds 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from posture_gym.control.feasibility import FeasibilityPenalty
from posture_gym.experiments.reproduction import ReproduceConfig


def alternate(calls: dict[str, Callable[[], object]], rounds: int) -> dict[str, list[float]]:
    """Each call ``rounds`` times, in turn (the order flipped every round)."""
    times: dict[str, list[float]] = {name: [] for name in calls}
    names = list(calls)
    for r in range(rounds):
        for name in names if r % 2 == 0 else names[::-1]:
            start = time.perf_counter()
            calls[name]()
            times[name].append(time.perf_counter() - start)
    return times


def report(title: str, times: dict[str, list[float]]) -> None:
    (a, ta), (b, tb) = times.items()
    print(f"{title}:")
    for name, t in times.items():
        print(f"  {name:10s} best {min(t) * 1e3:8.2f} ms  median {statistics.median(t) * 1e3:8.2f} ms")
    best, median = min(ta) / min(tb), statistics.median(ta) / statistics.median(tb)
    print(f"  {a} / {b}: best {best:.3f}, median {median:.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    problem = ReproduceConfig().feasible_problem()
    term = next(t for t in problem.ilqr.cost_terms if isinstance(t, FeasibilityPenalty))
    model, rng = problem.model, np.random.default_rng(0)
    for batch in (50, 500):
        N = problem.horizon
        X = np.tile(model.upright_state, (batch, N + 1, 1)) + rng.normal(0, 0.05, (batch, N + 1, 8))
        U = rng.normal(0, 60, (batch, N, 4))
        rows = np.arange(batch)
        assert np.array_equal(term.value(X, U, rows), term.reference_value(X, U))
        calls = {
            "compiled": lambda X=X, U=U, rows=rows: term.value(X, U, rows),
            "numpy": lambda X=X, U=U: term.reference_value(X, U),
        }
        report(f"penalty of {batch} candidate trajectories of {N} steps", alternate(calls, args.rounds))

    weights = rng.uniform(problem.xl, problem.xu, (50, problem.n_var))
    problem.evaluate(weights[:2])  # loads the kernels

    def generation(priced: Callable[..., np.ndarray]) -> Callable[[], object]:
        def run() -> object:
            FeasibilityPenalty.value = priced
            try:
                return problem.evaluate(weights)
            finally:
                FeasibilityPenalty.value = compiled

        return run

    compiled = FeasibilityPenalty.value
    numpy_form = lambda self, X, U, rows: FeasibilityPenalty.reference_value(self, X, U)  # noqa: E731
    F = [generation(f)() for f in (compiled, numpy_form)]
    assert np.array_equal(F[0], F[1])  # the same objectives bit for bit
    times = alternate({"compiled": generation(compiled), "numpy": generation(numpy_form)}, args.rounds)
    report("a generation of the feasible experiment (50 controllers, converged ILQR)", times)


if __name__ == "__main__":
    main()
