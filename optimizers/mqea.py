"""MQEA: the multi-objective quantum-inspired evolutionary algorithm, as a pymoo Algorithm.

Kim, Kim & Han (CEC 2006) combine QEA's Q-bit individuals (Han & Kim 2002) with
NSGA-II's non-dominated sorting and crowding. ``s`` subpopulations of ``n`` Q-bit
individuals are each observed ``K`` times per generation; the ``s * n * K`` new
solutions join the global population, which keeps the best ``N_g`` by rank and
crowding; the rank-1 members form the archive; every Q-bit individual is rotated
toward a reference solution from the archive whenever that reference beats one of
its observations in the crowded comparison. docs/specification.md section 2 is the
specification; defaults are the paper's Table II.

    >>> from pymoo.optimize import minimize
    >>> from pymoo.problems import get_problem
    >>> res = minimize(get_problem("zdt1", n_var=5), MQEA(), ("n_eval", 550), seed=1)
    >>> res.F.shape[1]
    2
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymoo.core.algorithm import Algorithm
from pymoo.core.population import Population
from pymoo.core.survival import Survival
from pymoo.operators.survival.rank_and_crowding import RankAndCrowding
from pymoo.util.display.multi import MultiObjectiveOutput
from pymoo.util.optimum import filter_optimum

from optimizers._checks import check_budget, flag, integer, keywords, real, refuse_unknown
from optimizers.isolation import isolation_weights, personal_bests
from optimizers.qbits import (
    decode,
    h_epsilon,
    init_qbits,
    observe,
    rotate,
    rotation_angles,
    table_angles,
)

REFERENCE_RULES = ("random-archive", "sorted-groups")
VARIANTS = ("paper", "isolation")
_ELIMINATED = (2.0, 0.0, 0.0)  # crowded-comparison key of an observation that did not survive


def _operator(name: str, value: Any) -> Any:
    if value is not None and not callable(getattr(value, "do", None)):
        raise ValueError(f"{name} must be a pymoo {name.capitalize()} (with a do() method), got {value!r}")
    return value


def crowded_keys(pop: Population) -> NDArray[np.float64]:
    """Lexicographic crowded-comparison keys, smaller is better, ``(len(pop), 3)``.

    Feasible: ``(0, rank, -crowding)``; infeasible: ``(1, CV, 0)`` (pymoo's constraint
    domination). Uses the ``rank`` and ``crowding`` set by RankAndCrowding.
    """
    n = len(pop)
    keys = np.zeros((n, 3))
    feasible = pop.get("feas").astype(bool).reshape(n)
    rank = np.array([np.inf if r is None else r for r in pop.get("rank")], dtype=float).reshape(n)
    crowd = np.array([0.0 if c is None else c for c in pop.get("crowding")], dtype=float).reshape(n)
    cv = pop.get("CV").astype(float).reshape(n)
    keys[:, 0] = np.where(feasible, 0.0, 1.0)
    keys[:, 1] = np.where(feasible, rank, cv)
    keys[:, 2] = np.where(feasible, -crowd, 0.0)
    return keys


def beats(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.bool_]:
    """``a`` strictly better than ``b`` lexicographically; keys broadcast over ``(..., 3)``."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return (a0 < b0) | ((a0 == b0) & ((a1 < b1) | ((a1 == b1) & (a2 < b2))))


class MQEA(Algorithm):
    """Multi-objective quantum-inspired evolutionary algorithm.

    Args:
        pop_size: size ``N_g`` of the global population (Table II: 50): the solutions that
            survive each generation, as ``pop_size`` is in pymoo's ``NSGA2``. It is not
            the number evaluated per generation: that is ``n_offsprings`` (``s * n * K``,
            50 at Table II's settings whatever ``pop_size`` is), again as in pymoo, where
            ``NSGA2(pop_size=100, n_offsprings=10)`` evaluates 10 per generation.
        n_subpops: number ``s`` of subpopulations (Table II: 5).
        subpop_size: Q-bit individuals ``n`` per subpopulation (Table II: 2).
        n_observations: observations ``K`` of each Q-bit individual per generation
            (Table II: 5; default 5). Each generation evaluates ``s * n * K`` solutions.
        n_offsprings: instead of ``n_observations``, the solutions evaluated per
            generation (pymoo's name); a multiple of ``s * n``, which sets ``K``.
        dtheta: rotation angle (rad); default ``0.01 * pi``.
        n_bits: bits per real variable (default 16).
        gray: decode variables as Gray code.
        use_h_epsilon: apply the H-epsilon gate after each generation's rotations.
        epsilon: the H-epsilon gate's bound.
        reference: ``"random-archive"`` (each subpopulation rotates toward a random
            archive member, drawn without replacement while the archive has at least
            ``s`` members) or ``"sorted-groups"`` (the global population sorted by rank
            and crowding, split into ``s`` groups; subpopulation ``k`` follows the best of
            group ``k``).
        survival: pymoo survival for the global population (default RankAndCrowding).
        variant: ``"paper"`` (the specification above, the default) or ``"isolation"``,
            after the idea of Moriyama, Iimura & Nakayama's MQEA/I (2022: each individual
            evolves toward its own personal best; their text was not available, so this is
            a documented variant, docs/mqea_sources.md). Each of the ``s * n`` Q-bit
            individuals owns a weight vector and keeps the best solution met under its own
            augmented Tchebycheff scalarisation (:mod:`optimizers.isolation`: its old best,
            its observations and the global population); every observation worse than that
            personal best rotates toward it by Han & Kim's table
            (:data:`optimizers.qbits.ISOLATION_TABLE`); an H-epsilon floor of ``1 / m``, at
            most 1/4 (``m`` Q-bits per individual, about one flip per observation), keeps a
            converged individual searching around its best. Its only parameter is ``dtheta``:
            ``reference``, ``use_h_epsilon`` and ``epsilon`` do not apply. Not the
            reproduction's default.
        repair: a pymoo ``Repair`` applied to every observation before it is evaluated
            (e.g. :class:`optimizers.knapsack.KnapsackRepair`); on a binary problem the
            repaired bits are what the rotation compares with the reference.
        output: pymoo's progress display (default ``MultiObjectiveOutput``).
        **kwargs: passed to pymoo's ``Algorithm`` (``termination``, ``save_history``, ...).

    Raises:
        ValueError: a setting out of its range or inconsistent with the others (say,
            ``n_offsprings`` not a multiple of ``n_subpops * subpop_size``), or an
            unknown keyword.

    On a binary problem (``problem.vtype`` is ``bool``, as pymoo's binary problems and
    :class:`optimizers.knapsack.Knapsack`) every variable is one Q-bit and an
    observation is the solution itself (``n_bits`` and ``gray`` do not apply); otherwise
    each real variable is ``n_bits`` Q-bits, decoded.

    ``res.X`` / ``res.F`` are the archive: the non-dominated (rank-1, feasible) members of
    the final global population. All randomness comes from ``self.random_state``.
    """

    def __init__(
        self,
        pop_size: int = 50,
        n_subpops: int = 5,
        subpop_size: int = 2,
        n_observations: int | None = None,
        n_offsprings: int | None = None,
        dtheta: float = 0.01 * math.pi,
        n_bits: int = 16,
        gray: bool = False,
        use_h_epsilon: bool = False,
        epsilon: float = 0.01,
        reference: str = "random-archive",
        survival: Survival | None = None,
        variant: str = "paper",
        repair: Any = None,
        output: Any = None,
        **kwargs: Any,
    ) -> None:
        pymoo_keywords = keywords(Algorithm.__init__)
        own = keywords(type(self).__init__, MQEA.__init__)
        refuse_unknown(type(self).__name__, kwargs, pymoo_keywords, own + pymoo_keywords)
        super().__init__(output=output if output is not None else MultiObjectiveOutput(), **kwargs)
        self.pop_size = integer("pop_size", pop_size)
        self.n_subpops = integer("n_subpops", n_subpops)
        self.subpop_size = integer("subpop_size", subpop_size)
        if n_offsprings is not None:
            if n_observations is not None:
                raise ValueError("give n_observations or n_offsprings (= s * n * n_observations), not both")
            per = self.n_subpops * self.subpop_size
            if integer("n_offsprings", n_offsprings) % per:
                raise ValueError(
                    f"n_offsprings must be a multiple of n_subpops * subpop_size = {per} "
                    f"(each of the {per} Q-bit individuals is observed equally often), got {n_offsprings}"
                )
            n_observations = n_offsprings // per
        self.n_observations = integer("n_observations", 5 if n_observations is None else n_observations)
        self.n_bits = integer("n_bits", n_bits)
        if self.n_bits > 52:
            raise ValueError(f"n_bits must be at most 52 (float64 precision), got {n_bits}")
        dtheta = real("dtheta", dtheta)
        if not (math.isfinite(dtheta) and 0.0 < dtheta < math.pi / 2):
            raise ValueError(f"dtheta must lie in (0, pi/2), got {dtheta}")
        gray, use_h_epsilon = flag("gray", gray), flag("use_h_epsilon", use_h_epsilon)
        epsilon = real("epsilon", epsilon)
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        self.variant = variant
        if reference not in REFERENCE_RULES:
            raise ValueError(f"reference must be one of {REFERENCE_RULES}, got {reference!r}")
        if use_h_epsilon and not 0.0 < epsilon < 0.5:
            raise ValueError(f"epsilon must lie in (0, 0.5), got {epsilon}")
        self.dtheta, self.gray, self.use_h_epsilon, self.epsilon = (
            float(dtheta),
            bool(gray),
            use_h_epsilon,
            epsilon,
        )
        self.reference = reference
        self.survival = _operator("survival", survival) or RankAndCrowding()
        self.repair = _operator("repair", repair)
        self.binary = False
        self.qbits: NDArray[np.float64] | None = None
        self._obs_bits: NDArray[np.bool_] | None = None  # last observations, (s, n, K, m)
        self._obs_keys: NDArray[np.float64] | None = None  # their keys after survival
        self._pop_keys: NDArray[np.float64] | None = None  # keys of the global population
        self._weights: NDArray[np.float64] | None = None  # isolation: one weight per individual
        self._best: Population | None = None  # ... its personal best
        self._not_worse: NDArray[np.bool_] | None = None  # ... observations not worse, (s, n, K)

    @property
    def n_offsprings(self) -> int:
        """Solutions evaluated per generation: ``s * n * K``."""
        return self.n_subpops * self.subpop_size * self.n_observations

    # -------------------------------------------------------------- pymoo hooks
    def _setup(self, problem: Any, **kwargs: Any) -> None:
        check_budget(self.termination)
        vtype = getattr(problem, "vtype", None)
        if getattr(problem, "vars", None) is not None:
            raise ValueError("MQEA handles real or binary variables, not a mixed-variable problem (vars=)")
        if vtype is not None and vtype not in (bool, np.bool_, float, np.float64):
            raise ValueError(f"MQEA handles real (float) or binary (bool) variables, got vtype {vtype!r}")
        self.binary = vtype in (bool, np.bool_)
        if self.binary:
            self.qbits = init_qbits((self.n_subpops, self.subpop_size, problem.n_var))
            return
        xl, xu = problem.bounds()
        if xl is None or xu is None or not (np.all(np.isfinite(xl)) and np.all(np.isfinite(xu))):
            raise ValueError("MQEA needs finite lower and upper bounds on every variable")
        self.qbits = init_qbits((self.n_subpops, self.subpop_size, problem.n_var * self.n_bits))

    def _observe(self) -> Population:
        bits = observe(self.qbits, self.n_observations, self.random_state)  # (s, n, K, m)
        flat = bits.reshape(-1, bits.shape[-1])
        if self.binary:
            pop = Population.new("X", flat.copy())
            if self.repair is not None:
                pop = self.repair.do(self.problem, pop)
                flat = np.asarray(pop.get("X"), dtype=bool)
                bits = flat.reshape(bits.shape)
            pop.set("bits", flat)
        else:
            xl, xu = self.problem.bounds()
            pop = Population.new("X", decode(flat, xl, xu, self.n_bits, self.gray), "bits", flat)
            if self.repair is not None:
                pop = self.repair.do(self.problem, pop)
        self._obs_bits = bits
        return pop

    def _initialize_infill(self) -> Population:
        return self._observe()

    def _initialize_advance(self, infills: Population | None = None, **kwargs: Any) -> None:
        self._survive(Population(), infills)
        if self.variant == "isolation":
            self._weights = isolation_weights(self.problem.n_obj, self.n_subpops * self.subpop_size)
            self._update_personal_bests(infills)

    def _infill(self) -> Population:
        self._rotate_toward_references()
        return self._observe()

    def _advance(self, infills: Population | None = None, **kwargs: Any) -> None:
        if infills is None:
            raise ValueError("MQEA._advance needs the evaluated observations (infills)")
        self._survive(self.pop, infills)
        if self.variant == "isolation":
            self._update_personal_bests(infills)

    def _update_personal_bests(self, obs: Population) -> None:
        s, n, k, _ = self._obs_bits.shape
        self._best, not_worse = personal_bests(self._weights, self._best, obs, self.pop, k)
        self._not_worse = not_worse.reshape(s, n, k)

    def _set_optimum(self) -> None:
        """The archive (rank 1, feasible), one copy of each distinct solution; a single
        objective's ties of equal X are one solution too."""
        keys = self._pop_keys
        archive = (keys[:, 0] == 0) & (keys[:, 1] == 0)
        opt = self.pop[archive] if archive.any() else filter_optimum(self.pop, least_infeasible=True)
        if opt is not None and len(opt) > 1:
            X = np.asarray(opt.get("X"), dtype=float).reshape(len(opt), -1)
            _, first = np.unique(X, axis=0, return_index=True)
            opt = opt[np.sort(first)]
        self.opt = opt

    # ---------------------------------------------------------------- the steps
    def _survive(self, parents: Population, observations: Population) -> None:
        """G(t) = best N_g of G(t-1) U P(t); remember how each observation fared."""
        merged = Population.merge(parents, observations) if len(parents) else observations
        idx = np.asarray(
            self.survival.do(
                self.problem,
                merged,
                n_survive=self.pop_size,
                random_state=self.random_state,
                return_indices=True,
            ),
            dtype=int,
        )
        self.pop = merged[idx]
        self._pop_keys = crowded_keys(self.pop)
        obs_keys = np.tile(_ELIMINATED, (len(observations), 1))
        from_obs = idx >= len(parents)
        obs_keys[idx[from_obs] - len(parents)] = self._pop_keys[from_obs]
        self._obs_keys = obs_keys.reshape(*self._obs_bits.shape[:3], 3)

    def _references(self) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """One reference solution per subpopulation: its bits ``(s, m)`` and key ``(s, 3)``."""
        keys, s = self._pop_keys, self.n_subpops
        if self.reference == "sorted-groups":
            order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
            chosen = np.array([group[0] for group in np.array_split(order, s) if len(group)])
            chosen = np.resize(chosen, s)  # fewer members than groups: reuse the best
        else:
            archive = np.flatnonzero((keys[:, 0] == 0) & (keys[:, 1] == 0))
            if archive.size == 0:  # nothing feasible yet: follow the least infeasible
                archive = np.array([int(np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))[0])])
            chosen = self.random_state.choice(archive, size=s, replace=archive.size < s)
        bits = np.stack([np.asarray(b, dtype=bool) for b in self.pop.get("bits")[chosen]])
        return bits, keys[chosen]

    def _rotate_toward_references(self) -> None:
        if self.variant == "isolation":
            s, n, k, m = self._obs_bits.shape
            best = np.stack([np.asarray(b, dtype=bool) for b in self._best.get("bits")])
            theta = table_angles(self._obs_bits, best.reshape(s, n, 1, m), self._not_worse, self.dtheta)
            for j in range(k):  # sequential, as the paper variant
                self.qbits = rotate(self.qbits, theta[:, :, j, :])
            self.qbits = h_epsilon(self.qbits, min(0.25, 1.0 / m))
            return
        ref_bits, ref_keys = self._references()
        worse = beats(ref_keys[:, None, None, :], self._obs_keys)  # (s, n, K)
        theta = rotation_angles(self._obs_bits, ref_bits[:, None, None, :], self.dtheta)
        theta *= worse[..., None]
        for k in range(self.n_observations):  # sequential: each rotation sees the last one's sign
            self.qbits = rotate(self.qbits, theta[:, :, k, :])
        if self.use_h_epsilon:
            self.qbits = h_epsilon(self.qbits, self.epsilon)
