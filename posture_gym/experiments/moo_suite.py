"""A multi-objective benchmark suite: test problems, algorithms by name and honest indicators.

The problems: ZDT1-3 and 3-objective DTLZ2 (true fronts known), multi-objective 0/1
knapsacks (Zitzler & Thiele's distribution, greedy repair, instance seed 0) and the
paper's ``PostureProblem``. :func:`one_run` is one (problem, algorithm, budget, seed) run;
:func:`indicators` the hypervolume (at the customary reference point of each kind) and
IGD+ (where a true front is known) of a row. Used by ``benchmarks/moo_quality.py`` and
``benchmarks/mqea_deviations.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.moo.spea2 import SPEA2
from pymoo.indicators.hv import HV
from pymoo.indicators.igd_plus import IGDPlus
from pymoo.operators.crossover.pntx import TwoPointCrossover
from pymoo.operators.mutation.bitflip import BitflipMutation
from pymoo.operators.sampling.rnd import BinaryRandomSampling
from pymoo.optimize import minimize
from pymoo.problems import get_problem
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from optimizers import MQEA
from optimizers.knapsack import Knapsack, KnapsackRepair
from posture_gym.tuning.problem import PostureProblem

REAL = ("ZDT1", "ZDT2", "ZDT3", "DTLZ2")
KNAPSACKS = {f"KP-{m}x{n}": (m, n) for m in (2, 3, 4) for n in (250, 500, 750)}
POSTURE = "Posture"
ALGORITHM_NAMES = ("MQEA", "MQEA/isolation", "NSGA-II", "SPEA2")
"""The algorithms the quality benchmark compares."""


def make_problem(name: str) -> Any:
    """The named problem of the suite (``ZDT1``, ``KP-2x250``, ``Posture``, ...)."""
    if name in KNAPSACKS:
        m, n = KNAPSACKS[name]
        return Knapsack.generate(n_items=n, n_knapsacks=m, seed=0)
    if name == POSTURE:
        return PostureProblem(record_history=False)
    return get_problem(name.lower(), n_obj=3) if name == "DTLZ2" else get_problem(name.lower())


def make_algorithm(name: str, binary: bool) -> Any:
    """The named algorithm of :data:`ALGORITHM_NAMES`, set up for binary (knapsack) or real
    variables."""
    repair = KnapsackRepair() if binary else None
    if name == "MQEA":
        return MQEA(repair=repair)
    if name == "MQEA/isolation":
        return MQEA(variant="isolation", repair=repair)
    cls = {"NSGA-II": NSGA2, "SPEA2": SPEA2}[name]
    if not binary:
        return cls(pop_size=50)
    return cls(
        pop_size=50,
        sampling=BinaryRandomSampling(),
        crossover=TwoPointCrossover(),
        mutation=BitflipMutation(),
        repair=repair,
        eliminate_duplicates=True,
    )


def one_run(problem_name: str, algorithm: str, budget: int, seed: int) -> dict[str, Any]:
    """A final front (feasible members only), as a task."""
    problem = make_problem(problem_name)
    res = minimize(
        problem, make_algorithm(algorithm, problem_name in KNAPSACKS), ("n_eval", budget), seed=seed
    )
    opt = res.opt
    F = opt.get("F")
    keep = opt.get("CV").reshape(-1) <= 0
    if problem_name == POSTURE:
        keep &= opt.get("fell").reshape(-1) == 0
    return {"F": F[keep], "evaluations": int(res.algorithm.evaluator.n_eval)}


def indicators(problem_name: str, fronts: list[np.ndarray]) -> tuple[Callable, Callable | None, str]:
    """Hypervolume and IGD+ (or None) on the row's normalisation, and its statement."""
    if problem_name in REAL:
        problem = make_problem(problem_name)
        hv = HV(ref_point=np.full(problem.n_obj, 1.1))
        return (
            (lambda F: hv(F) if len(F) else 0.0),
            IGDPlus(problem.pareto_front()),
            "ref 1.1; IGD+ vs true front",
        )
    if problem_name in KNAPSACKS:
        problem = make_problem(problem_name)
        hv = HV(ref_point=np.ones(problem.n_obj))
        return (lambda F: hv(problem.normalised(F)) if len(F) else 0.0), None, "1 - profit/total, ref 1"
    union = np.vstack([f for f in fronts if len(f)])
    union = union[NonDominatedSorting().do(union, only_non_dominated_front=True)]
    ideal, nadir = union.min(axis=0), union.max(axis=0)
    nadir = np.where(nadir > ideal, nadir, ideal + 1.0)
    hv = HV(ref_point=np.full(len(ideal), 1.1))
    return (
        (lambda F: hv((F - ideal) / (nadir - ideal)) if len(F) else 0.0),
        None,
        "union-front normalised, ref 1.1",
    )
