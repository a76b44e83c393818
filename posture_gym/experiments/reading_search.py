"""Which reading of the paper gives its Table III: a two-stage search (``posture-gym readings``).

Stage 1 scores every reading of the search (the built-in ones and a sample of
:data:`~posture_gym.experiments.reading.SPACE`: a Latin hypercube, random draws or, for a
small space, the whole grid) on the same random weight vectors
(:func:`~posture_gym.experiments.readings.score_reading`: the share of controllers that
stand and the distance of their medians to Table III). Stage 2 runs the whole experiment
(MQEA at Table II's settings, PSSA's four picks) for the ``finalists`` nearest readings
among those where at least ``min_standing`` of the controllers stand, and measures the
picks' distance to Table III and the paper's qualitative pattern (the seven checks of
``reproduce``). Every reading is one task on a Dask cluster, checkpointed in
``out/tasks`` the moment it is gathered; ``--resume`` reuses them. A search file (TOML)
names any field of :class:`SearchSpec`, and its ``[space]`` table replaces the values of
the choices it names::

    # readings.toml
    readings = 128             # sampled readings (beside the built-in ones)
    method = "lhs"             # "lhs", "random" or "grid"
    rest = "sampled"           # the choices [space] leaves out: SPACE's values, or "fixed"
    [space]
    iterations = [1, 3]
    f2 = ["sum", "rms"]
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from posture_gym._checks import is_integer, is_number
from posture_gym.cluster.tasks import run_tasks
from posture_gym.experiments.algorithms import make_algorithm
from posture_gym.experiments.analysis import selections_of
from posture_gym.experiments.checkpoint import Checkpoint, load_kept, refuse_fresh_start, remove
from posture_gym.experiments.execution import Execution
from posture_gym.experiments.optimize import run_to_budget
from posture_gym.experiments.reading import BUILT_IN, SPACE, Reading
from posture_gym.experiments.readings import picks_distance, score_reading, weight_draws
from posture_gym.experiments.toml_files import from_table, read_toml

METHODS = ("lhs", "random", "grid")
RESTS = ("sampled", "fixed")
MAX_READINGS = 100_000
MAX_GRID = 100_000
GOAL_DISTANCE, GOAL_STANDING, GOAL_CHECKS = 0.3, 0.8, 6
"""The issue's goal: picks within a factor of two of Table III (distance <= 0.3), at least
80 % of random controllers standing, at least six of the seven qualitative checks."""


@dataclass(frozen=True)
class SearchSpec:
    """A validated search (the defaults: 64 sampled readings of the whole space).

    Args:
        readings: readings sampled from ``space`` (``method`` ``"grid"``: ignored, every
            combination is scored).
        method: ``"lhs"`` (a Latin hypercube over the choices), ``"random"`` or ``"grid"``.
        space: the values of each choice (default :data:`SPACE`; a choice left out keeps
            the text's value).
        samples: random weight vectors per reading in stage 1.
        finalists: readings run in whole in stage 2.
        min_standing: the share of random controllers a finalist must keep standing.
        seed: the seed of the sample, of the weight draws and of the optimizer.
        budget, pop_size: stage 2's evaluations and population (Table II: 550, 50).
        built_in: also score the built-in readings.
        rest: in a search file, the choices its ``[space]`` table leaves out: ``"sampled"``
            (they take :data:`SPACE`'s values) or ``"fixed"`` (the text's value).
    """

    readings: int = 64
    method: str = "lhs"
    space: Mapping[str, tuple[Any, ...]] = field(default_factory=lambda: dict(SPACE))
    samples: int = 40
    finalists: int = 3
    min_standing: float = GOAL_STANDING
    seed: int = 1
    budget: int = 550
    pop_size: int = 50
    built_in: bool = True
    rest: str = "sampled"

    def __post_init__(self) -> None:
        for key, low, high in (
            ("readings", 0, MAX_READINGS),
            ("samples", 1, 10_000),
            ("finalists", 0, 1000),
            ("seed", 0, 2**32 - 1),
            ("budget", 1, 10_000_000),
            ("pop_size", 1, 100_000),
        ):
            value = getattr(self, key)
            if not is_integer(value) or not low <= value <= high:
                raise ValueError(f"{key!r} must be an integer in [{low}, {high}], got {value!r}")
        if self.method not in METHODS:
            raise ValueError(f"'method' must be one of {', '.join(METHODS)}, got {self.method!r}")
        if not is_number(self.min_standing) or not 0 <= self.min_standing <= 1:
            raise ValueError(f"'min_standing' must be a share in [0, 1], got {self.min_standing!r}")
        if self.rest not in RESTS:
            raise ValueError(f"'rest' must be one of {', '.join(RESTS)}, got {self.rest!r}")
        if not isinstance(self.built_in, bool):
            raise ValueError(f"'built_in' must be true or false, got {self.built_in!r}")
        space = check_space(self.space)
        object.__setattr__(self, "space", {**SPACE, **space} if self.rest == "sampled" else space)
        if self.method == "grid" and grid_size(self.space) > MAX_GRID:
            raise ValueError(
                f"the grid has {grid_size(self.space)} readings, more than {MAX_GRID}: sample it"
            )
        if self.budget < self.pop_size:
            raise ValueError(f"'budget' {self.budget} is less than one population ({self.pop_size})")
        if self.finalists:
            try:
                make_algorithm("mqea", self.pop_size)  # MQEA's population rule, now and not after stage 1
            except ValueError as exc:
                raise ValueError(f"'pop_size' {self.pop_size} does not suit stage 2's MQEA: {exc}") from None
        if not self.built_in and (self.readings == 0 and self.method != "grid"):
            raise ValueError("no readings to score: ask for 'readings' > 0 or the built-in ones")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "search") -> SearchSpec:
        """A search from a TOML table or the flags (a ``ValueError`` names ``source``)."""
        if isinstance(data, Mapping) and "space" in data:
            if not isinstance(data["space"], Mapping):
                raise ValueError(f"{source}: 'space' must be a table of choice = [values]")
            data = {**data, "space": dict(data["space"])}
        return from_table(cls, data, KEYS, source, f"a search is a table of {', '.join(KEYS)}")

    def to_dict(self) -> dict[str, Any]:
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data["space"] = {
            k: [list(v) if isinstance(v, tuple) else v for v in vs] for k, vs in self.space.items()
        }
        return data

    def candidates(self) -> list[Reading]:
        """The readings of the search in a fixed order (the built-in ones first), each once."""
        found: dict[str, Reading] = {}
        for reading in (list(BUILT_IN.values()) if self.built_in else []) + self._sampled():
            found.setdefault(reading_key(reading), reading)
        return list(found.values())

    def _sampled(self) -> list[Reading]:
        names, values = list(self.space), list(self.space.values())
        if self.method == "grid":
            rows = list(itertools.product(*[range(len(v)) for v in values]))
        elif self.readings == 0:
            rows = []
        elif self.method == "lhs":
            from scipy.stats import qmc  # here: scipy.stats takes 0.4 s to import, on every command

            unit = qmc.LatinHypercube(d=len(names), seed=self.seed).random(self.readings)
            rows = [
                [min(int(u * len(v)), len(v) - 1) for u, v in zip(row, values, strict=True)] for row in unit
            ]
        else:
            rng = np.random.default_rng(self.seed)
            rows = [[int(rng.integers(len(v))) for v in values] for _ in range(self.readings)]
        readings = []
        for k, row in enumerate(rows):
            choice = {name: values[i][j] for i, (name, j) in enumerate(zip(names, row, strict=True))}
            try:
                readings.append(Reading(name=f"r{k:05d}", description="sampled", **choice))
            except ValueError:  # a combination no reading takes (an Euler replay of an actuated push)
                continue
        return readings


KEYS = tuple(f.name for f in fields(SearchSpec))


def check_space(space: Any) -> dict[str, tuple[Any, ...]]:
    """Each choice a known field of :class:`Reading` with a non-empty list of values it
    takes (each value checked by building a reading of it); one line names the first bad."""
    if not isinstance(space, Mapping):
        raise ValueError(f"'space' must be a table of choice = [values], got {space!r:.60}")
    names = [f.name for f in fields(Reading) if f.name not in ("name", "description")]
    out = {}
    for key, values in space.items():
        if key not in names:
            raise ValueError(f"unknown choice {key!r} in the space (the choices: {', '.join(names)})")
        if not isinstance(values, (list, tuple)) or not values:
            raise ValueError(f"choice {key!r} needs a non-empty list of values, got {values!r:.60}")
        values = tuple(tuple(v) if isinstance(v, list) else v for v in values)
        for value in values:
            try:
                Reading(**{key: value})
            except ValueError as exc:
                raise ValueError(f"choice {key!r} has value {value!r}: {exc}") from None
        out[key] = tuple(dict.fromkeys(values))
    return out


def grid_size(space: Mapping[str, tuple[Any, ...]]) -> int:
    return math.prod(len(v) for v in space.values())


def reading_key(reading: Reading) -> str:
    """A reading's identity: a hash of its choices (its name and description aside)."""
    text = json.dumps(
        {k: v for k, v in reading.to_dict().items() if k not in ("name", "description")}, sort_keys=True
    )
    return hashlib.sha1(text.encode()).hexdigest()[:12]


# ---------------------------------------------------------------------------- the stages
def stage1_task(reading: Reading, seed: int, samples: int) -> dict[str, Any]:
    """Stage 1 of one reading (on a worker): its score, or the error that stopped it."""
    try:
        row = score_reading(reading, weight_draws(seed, samples))
    except ValueError as exc:  # a combination the problem refuses (e.g. a push that topples it)
        row = {"name": reading.name, "error": str(exc), "standing": 0.0, "distance": None}
    return {**row, "choices": reading.choices(), "key": reading_key(reading)}


def stage2_task(reading: Reading, seed: int, budget: int, pop_size: int) -> dict[str, Any]:
    """Stage 2 of one reading (on a worker): MQEA, PSSA's picks, their distance and checks."""
    problem = reading.problem(record_history=False)
    algorithm = run_to_budget(problem, "mqea", pop_size, budget, seed)
    run = selections_of(problem, algorithm.opt)
    picks = {
        label: {k: sel[k] for k in ("f1", "f2", "f3", "fell", "weights")}
        for label, sel in run["selections"].items()
    }
    return {
        "name": reading.name,
        "key": reading_key(reading),
        "reading": reading.to_dict(),
        "evaluations": int(algorithm.evaluator.n_eval),
        "front": len(run["front"]),
        "front_standing": int(np.sum(run["standing"])),
        "selections": picks,
        "checks": run["checks"],
        **picks_distance(picks),
    }


def finalists(spec: SearchSpec, rows: list[dict[str, Any]], readings: list[Reading]) -> list[Reading]:
    """The ``spec.finalists`` readings of least distance among those where at least
    ``min_standing`` of the random controllers stand (the nearest of the rest if too few)."""
    scored = [
        (r, reading) for r, reading in zip(rows, readings, strict=True) if r.get("distance") is not None
    ]
    scored.sort(key=lambda pair: (pair[0]["standing"] < spec.min_standing, pair[0]["distance"]))
    return [reading for _, reading in scored[: spec.finalists]]


def _run_stage(
    name: str,
    tasks: dict[str, tuple[Any, ...]],
    kept: dict[str, Checkpoint],
    done: dict[str, Any],
    client: Any,
    quiet: bool,
) -> None:
    """The tasks not in ``done``, on ``client`` (serially here without one), each saved."""
    todo = {key: task for key, task in tasks.items() if key not in done}
    if not todo:
        return
    if client is None:
        bar = tqdm(todo.items(), desc=name, unit="reading", disable=quiet, file=sys.stderr)
        results: Any = ((key, fn(*args)) for key, (fn, *args) in bar)
    else:
        results = run_tasks(client, todo, name, quiet=quiet)
    for key, result in results:
        kept[key].save(result)
        done[key] = result


@dataclass
class SearchResult:
    """What a search scored: stage 1's rows (every reading) and stage 2's runs."""

    spec: SearchSpec
    readings: list[Reading]
    stage1: list[dict[str, Any]]
    stage2: list[dict[str, Any]]

    @property
    def closest(self) -> dict[str, Any] | None:
        """The stage-2 run of least picks' distance (None without one)."""
        return min(self.stage2, key=lambda r: r["distance"], default=None)

    def to_dict(self) -> dict[str, Any]:
        return {"spec": self.spec.to_dict(), "stage1": self.stage1, "stage2": self.stage2}


def _checkpoints(
    folder: Path, stage: str, spec: SearchSpec, readings: list[Reading]
) -> dict[str, Checkpoint]:
    shaping = {"seed": spec.seed}
    shaping.update(
        {"samples": spec.samples} if stage == "stage1" else {"budget": spec.budget, "pop_size": spec.pop_size}
    )
    return {
        reading_key(r): Checkpoint(
            folder / f"{stage}-{reading_key(r)}.pkl", {**shaping, "reading": reading_key(r)}
        )
        for r in readings
    }


def search(spec: SearchSpec, execution: Execution, client: Any = "cluster") -> SearchResult:
    """Both stages of ``spec``, the readings kept in ``execution.out/tasks`` reused with
    ``resume``; ``client`` a Dask client, ``None`` (serially, here) or, by default, the
    cluster ``execution`` asks for (started only when something is left to score)."""
    if not isinstance(spec, SearchSpec) or not isinstance(execution, Execution):
        raise ValueError("search takes a SearchSpec and an Execution (see their docstrings)")
    folder = execution.folder() / "tasks"
    folder.mkdir(parents=True, exist_ok=True)
    readings = spec.candidates()
    if not readings:
        raise ValueError("no readings to score: every combination of the space is one no reading takes")
    first = _checkpoints(folder, "stage1", spec, readings)
    by_key = {reading_key(r): r for r in readings}
    if execution.resume:
        if not any(folder.glob("stage*.pkl")):
            raise ValueError(f"--resume: no kept readings in {folder}; run without --resume")
        done1 = load_kept(first, kind=dict)
        done2 = load_kept(_checkpoints(folder, "stage2", spec, readings), kind=dict)
    else:
        stale = refuse_fresh_start(sorted(folder.glob("stage*.pkl")), execution.force)
        done1, done2 = {}, {}
    if client == "cluster":
        with execution.client() as live:
            if not execution.resume:
                remove(stale)
            return _stages(spec, execution, live, readings, by_key, first, done1, done2, folder)
    if not execution.resume:
        remove(stale)
    return _stages(spec, execution, client, readings, by_key, first, done1, done2, folder)


def _stages(
    spec: SearchSpec,
    execution: Execution,
    client: Any,
    readings: list[Reading],
    by_key: dict[str, Reading],
    first: dict[str, Checkpoint],
    done1: dict[str, Any],
    done2: dict[str, Any],
    folder: Path,
) -> SearchResult:
    tasks1 = {reading_key(r): (stage1_task, r, spec.seed, spec.samples) for r in readings}
    _run_stage("stage 1: readings", tasks1, first, done1, client, execution.quiet)
    rows = [done1[reading_key(r)] for r in readings]
    best = finalists(spec, rows, readings)
    second = _checkpoints(folder, "stage2", spec, best)
    tasks2 = {reading_key(r): (stage2_task, r, spec.seed, spec.budget, spec.pop_size) for r in best}
    _run_stage("stage 2: experiments", tasks2, second, done2, client, execution.quiet)
    runs = [done2[reading_key(r)] for r in best]
    return SearchResult(spec, readings, rows, runs)


def read_search_file(path: str | Path) -> dict[str, Any]:
    """The search of a TOML file (see the module docstring), not yet checked."""
    return read_toml(path, "search")


def with_name(reading: Reading, name: str, description: str) -> Reading:
    return replace(reading, name=name, description=description)
