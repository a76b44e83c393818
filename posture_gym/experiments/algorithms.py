"""The optimisers the commands offer by name, built at one population size (MQEA and any pymoo algorithm)."""

from __future__ import annotations

import math
from typing import Any

from pymoo.algorithms.moo.moead import ParallelMOEAD
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.moo.nsga3 import NSGA3, comp_by_cv_then_random
from pymoo.core.algorithm import Algorithm
from pymoo.operators.selection.tournament import TournamentSelection
from pymoo.util.ref_dirs import get_reference_directions

from optimizers import MQEA, RandomSearch

ALGORITHMS = ("mqea", "mqea-isolation", "nsga2", "nsga3", "moead", "random")
"""The optimisers a reproduction, a sweep or a comparison can run, by name."""


def make_algorithm(name: str, pop_size: int) -> Algorithm:
    """The named optimiser with ``pop_size`` solutions per generation."""
    if name in ("mqea", "mqea-isolation"):
        if pop_size % 10:
            raise ValueError(
                "MQEA makes 5 x 2 x K solutions per generation: "
                f"the population size (--pop-size) must be a multiple of 10, got {pop_size}"
            )
        variant = "isolation" if name == "mqea-isolation" else "paper"
        return MQEA(pop_size=pop_size, n_observations=pop_size // 10, variant=variant)
    if name == "random":
        return RandomSearch(pop_size=pop_size)
    if name == "nsga2":
        return NSGA2(pop_size=pop_size)
    partitions = max(1, int((math.sqrt(8 * pop_size + 1) - 3) / 2))  # das-dennis: (p+1)(p+2)/2 <= pop_size
    ref_dirs = get_reference_directions("das-dennis", 3, n_partitions=partitions)
    if name == "nsga3":
        selection = TournamentSelection(func_comp=compare_by_cv_then_random)
        return NSGA3(ref_dirs=ref_dirs, pop_size=pop_size, selection=selection)
    if name == "moead":  # pymoo's MOEAD makes one offspring per iteration; this variant a batch
        return ParallelMOEAD(ref_dirs=ref_dirs, n_neighbors=min(15, len(ref_dirs)))
    raise ValueError(f"unknown algorithm {name!r}; choose from {', '.join(ALGORITHMS)}")


def compare_by_cv_then_random(pop: Any, P: Any, random_state: Any = None, **kwargs: Any) -> Any:
    """NSGA-III's own tournament (the less infeasible, else a random one of the pair).

    A module-level function so that checkpoints pickle: pymoo 0.6.2 wraps its
    ``comp_by_cv_then_random`` in a decorator's local function, which pickle cannot
    find, and every NSGA-III checkpoint failed.
    """
    return comp_by_cv_then_random(pop, P, random_state=random_state, **kwargs)
