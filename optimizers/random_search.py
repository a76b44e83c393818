"""Uniform random search as a pymoo Algorithm: the floor any optimiser must beat."""

from __future__ import annotations

from typing import Any

from pymoo.core.algorithm import Algorithm
from pymoo.core.population import Population
from pymoo.operators.survival.rank_and_crowding import RankAndCrowding
from pymoo.util.display.multi import MultiObjectiveOutput

from optimizers._checks import integer


class RandomSearch(Algorithm):
    """Samples ``pop_size`` points uniformly within the bounds per generation and keeps the
    best ``pop_size`` of everything seen by rank and crowding (``res.F`` is their front)."""

    def __init__(self, pop_size: int = 50, **kwargs: Any) -> None:
        super().__init__(output=MultiObjectiveOutput(), **kwargs)
        self.pop_size = integer("pop_size", pop_size)
        self.survival = RankAndCrowding()

    def _sample(self) -> Population:
        xl, xu = self.problem.bounds()
        return Population.new("X", self.random_state.uniform(xl, xu, (self.pop_size, self.problem.n_var)))

    def _initialize_infill(self) -> Population:
        return self._sample()

    def _initialize_advance(self, infills: Population | None = None, **kwargs: Any) -> None:
        self.pop = self.survival.do(
            self.problem, infills, n_survive=self.pop_size, random_state=self.random_state
        )

    def _infill(self) -> Population:
        return self._sample()

    def _advance(self, infills: Population | None = None, **kwargs: Any) -> None:
        merged = Population.merge(self.pop, infills)
        self.pop = self.survival.do(
            self.problem, merged, n_survive=self.pop_size, random_state=self.random_state
        )
