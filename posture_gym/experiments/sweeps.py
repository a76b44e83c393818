"""A grid of whole optimization runs, one Dask task each (``posture-gym sweep``).

The grid is seeds x algorithms x pushes x readings, from a TOML file, flags, or both
(flags win)::

    # sweep.toml
    seeds = [1, 2, 3, 4]
    algorithms = ["mqea", "nsga2"]
    readings = ["paper", "feasible"]      # names of posture_gym.experiments.reading.BUILT_IN
    budget = 550                          # evaluations per run
    pop_size = 50
    [[pushes]]                            # each a push of FourLinkImpulse-v0
    force = 20.0
    duration = 0.5
    [[pushes]]
    impulse = 8.0

A push of the grid replaces the reading's own. Every run optimises the 12 ILQR weights,
then PSSA picks its four preferred solutions. Each finished run is written atomically
to ``--out/tasks`` the moment it is gathered; ``--resume`` reuses them, and a fresh
start refuses to overwrite them without ``--force``. ``sweep.md`` has one row per run
and the median over seeds per cell; ``sweep.json`` holds every front and pick.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.indicators.hv import HV

from posture_gym._checks import is_integer, is_number
from posture_gym.cluster.tasks import run_tasks
from posture_gym.experiments.algorithms import ALGORITHMS, make_algorithm
from posture_gym.experiments.analysis import selections_of
from posture_gym.experiments.checkpoint import Checkpoint, load_kept, refuse_fresh_start, remove
from posture_gym.experiments.execution import Execution
from posture_gym.experiments.html_report import write_index
from posture_gym.experiments.optimize import reference_point, run_to_budget
from posture_gym.experiments.outputs import output_set, write_json, write_text
from posture_gym.experiments.paper import CASES
from posture_gym.experiments.reading import BUILT_IN
from posture_gym.experiments.toml_files import from_table, read_toml
from posture_gym.push import PAPER_PUSH, PushSpec
from posture_gym.tuning.problem import PostureProblem

READING_KWARGS = {name: reading.problem_kwargs() for name, reading in BUILT_IN.items()}
MAX_SEED = 2**32 - 1
"""The largest seed of a sweep (as numpy's legacy seeding and train-rl take; a seed names a
run's file, and a 401-digit one made a file name the OS refuses)."""
KEYS = ("seeds", "algorithms", "readings", "pushes", "budget", "pop_size")
MAX_TASKS = 10_000
MAX_BUDGET = 10_000_000


@dataclass(frozen=True)
class SweepSpec:
    """A validated grid; :meth:`SweepSpec.tasks` lists its runs in a fixed order."""

    seeds: tuple[int, ...] = (1, 2, 3, 4)
    algorithms: tuple[str, ...] = ("mqea",)
    readings: tuple[str, ...] = ("paper",)
    pushes: tuple[PushSpec, ...] = (PAPER_PUSH,)
    budget: int = 550
    pop_size: int = 50

    def __post_init__(self) -> None:
        """Every value checked (``ValueError`` naming the first bad one); lists become tuples,
        repeated seeds, algorithms, readings and pushes are dropped (the first kept), pushes
        become :class:`PushSpec`."""

        def items(key: str) -> tuple[Any, ...]:
            value = getattr(self, key)
            if not isinstance(value, (list, tuple)):
                raise ValueError(f"{key!r} must be a list, got {value!r}")
            if not value:
                raise ValueError(f"{key!r} is empty; the grid needs at least one")
            return tuple(value)

        def whole(key: str, value: Any, low: int) -> int:
            if not is_integer(value) or value < low:
                raise ValueError(f"{key!r} must be an integer >= {low}, got {value!r}")
            return int(value)

        seeds = tuple(dict.fromkeys(whole("seeds", s, 0) for s in items("seeds")))
        if max(seeds) > MAX_SEED:
            raise ValueError(
                f"'seeds' must be at most {MAX_SEED} (2**32 - 1), got one of {len(str(max(seeds)))} digits"
            )
        for key, choices in (("algorithms", ALGORITHMS), ("readings", tuple(READING_KWARGS))):
            for name in items(key):
                if name not in choices:
                    raise ValueError(f"{key!r} has {name!r}; choose from {', '.join(choices)}")
        pushes = tuple(
            dict.fromkeys(
                canonical_push(push, f"'pushes' entry {k}") for k, push in enumerate(items("pushes"))
            )
        )
        pop_size = whole("pop_size", self.pop_size, 1)
        budget = whole("budget", self.budget, pop_size)
        if budget > MAX_BUDGET:
            raise ValueError(f"'budget' must be at most {MAX_BUDGET}, got {budget}")
        constrained = [r for r in items("readings") if READING_KWARGS[r].get("feasibility")]
        if "moead" in items("algorithms") and constrained:
            raise ValueError(f"pymoo's MOEA/D handles no constraints, and readings {constrained} have them")
        for name in items("algorithms"):
            try:
                make_algorithm(name, pop_size)  # MQEA's population rule, now and not in a worker
            except ValueError as exc:
                raise ValueError(f"'pop_size' {pop_size} does not suit {name}: {exc}") from None
        for key, value in (
            ("seeds", seeds),
            ("algorithms", tuple(dict.fromkeys(items("algorithms")))),
            ("readings", tuple(dict.fromkeys(items("readings")))),
        ):
            object.__setattr__(self, key, value)
        object.__setattr__(self, "pushes", pushes)
        object.__setattr__(self, "budget", budget)
        object.__setattr__(self, "pop_size", pop_size)
        runs = len(self.seeds) * len(self.algorithms) * len(self.readings) * len(self.pushes)
        if runs > MAX_TASKS:
            raise ValueError(f"the grid has {runs} runs, more than {MAX_TASKS}")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "sweep") -> SweepSpec:
        """The grid of a TOML table or the flags (the defaults where a key is missing); a
        ``ValueError`` names the source and the first bad key or value."""
        return from_table(cls, data, KEYS, source, f"a sweep is a table of {', '.join(KEYS)}")

    def to_dict(self) -> dict[str, Any]:
        """The grid as the TOML file spells it (JSON-ready)."""
        return {
            "seeds": list(self.seeds),
            "algorithms": list(self.algorithms),
            "readings": list(self.readings),
            "pushes": [push.to_options() for push in self.pushes],
            "budget": self.budget,
            "pop_size": self.pop_size,
        }

    def tasks(self) -> dict[str, dict[str, Any]]:
        """``{key: task}`` for every cell and seed; a task is plain data (it pickles)."""
        out = {}
        for reading in self.readings:
            for push in self.pushes:
                for algorithm in self.algorithms:
                    for seed in self.seeds:
                        task = {
                            "reading": reading,
                            "push": push,
                            "algorithm": algorithm,
                            "seed": seed,
                            "budget": self.budget,
                            "pop_size": self.pop_size,
                        }
                        out[task_key(task)] = task
        return out


def canonical_push(push: Any, where: str) -> PushSpec:
    """One fixed push of a grid (a :class:`~posture_gym.push.PushSpec`, or a table such as
    ``{force = 20.0, duration = 0.5}``); a range, a zero push, a bool or a recorded ``kind``
    form is refused (``where`` names it)."""
    if isinstance(push, PushSpec):
        spec = push
    else:
        if not isinstance(push, Mapping):
            raise ValueError(f"{where} must be a table like {{force = 20.0, duration = 0.5}}, got {push!r}")
        unknown = sorted(set(push) - {"force", "duration", "impulse"})
        if unknown:
            raise ValueError(
                f"{where}: unknown push option {unknown[0]!r} (expected force, duration or impulse)"
            )
        for key, value in push.items():
            if not is_number(value):
                raise ValueError(f"{where}: {key!r} must be one number, got {value!r}")
            try:
                float(value)
            except OverflowError:
                raise ValueError(f"{where}: {key!r} is too large, got {value}") from None
        try:
            spec = PushSpec.parse(push)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    if not spec.is_fixed:
        raise ValueError(f"{where} is a range; a grid's pushes are fixed numbers")
    if not spec.is_push:
        raise ValueError(f"{where} is no push; give a non-zero force and duration, or impulse")
    return spec


def push_labels(pushes: list[PushSpec]) -> dict[PushSpec, str]:
    """Each push's label in a report: the short one, or every digit where two pushes would
    otherwise read alike."""
    short: dict[str, set[PushSpec]] = {}
    for push in pushes:
        short.setdefault(push.label(), set()).add(push)
    return {p: p.label(exact=len(short[p.label()]) > 1) for p in pushes}


def task_key(task: Mapping[str, Any]) -> str:
    push = task["push"].label(exact=True)
    return f"{task['reading']} | {push} | {task['algorithm']} | seed {task['seed']}"


def task_file(task: Mapping[str, Any]) -> str:
    """A file name for the task: its key made safe, and a hash of the key so that keys
    that read alike once made safe (``1e16`` and ``1e-16``) stay two files."""
    digest = hashlib.sha1(task_key(task).encode()).hexdigest()[:8]
    safe = re.sub(r"[^A-Za-z0-9.]+", "-", task_key(task).replace("e+", "e")).strip("-")
    return f"{safe}-{digest}.pkl"


def run_sweep_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """One run of the grid: optimise, then PSSA's picks re-simulated (on a worker)."""
    kwargs = {**READING_KWARGS[task["reading"]], "push": task["push"], "record_history": False}
    problem = PostureProblem(**kwargs)
    algorithm = run_to_budget(problem, task["algorithm"], task["pop_size"], task["budget"], task["seed"])
    opt = algorithm.opt
    F, stood = opt.get("F"), opt.get("fell") == 0
    good = stood.copy()
    if problem.n_ieq_constr:
        good &= np.all(opt.get("G") <= 0, axis=1)
    ref = reference_point(problem)
    hv = float(HV(ref_point=ref)(F[good])) / float(np.prod(ref)) if good.any() else 0.0
    picks = selections_of(problem, opt)["selections"]
    return {
        "task": {**task, "push": task["push"].to_options()},
        "evaluations": int(algorithm.evaluator.n_eval),
        "front": {"X": opt.get("X").tolist(), "F": F.tolist(), "standing": good.tolist()},
        "hypervolume": hv,
        "reference_point": ref.tolist(),
        "selections": {
            label: {k: sel[k] for k in ("f1", "f2", "f3", "fell", "weights")} for label, sel in picks.items()
        },
    }


def kept_runs(
    spec: SweepSpec, out: Path, resume: bool = False, force: bool = False
) -> tuple[dict[str, Checkpoint], dict[str, dict[str, Any]]]:
    """Every run's checkpoint in ``out/tasks``, and the finished runs among them (with
    ``resume``; files that do not load or fit are refused by name, saying that deleting
    them and resuming keeps the others). A fresh start refuses to overwrite them without
    ``force``, and with it starts with none kept (the files are removed by :func:`sweep`
    once its cluster is up). Nothing here needs a cluster."""
    folder = out / "tasks"
    folder.mkdir(parents=True, exist_ok=True)
    kept = {key: Checkpoint(folder / task_file(task), task) for key, task in spec.tasks().items()}
    if resume:
        return kept, load_kept(kept, kind=dict, check=unfinished)
    refuse_fresh_start([c.path for c in kept.values()], force)
    return kept, {}


RESULT_KEYS = ("task", "evaluations", "front", "hypervolume", "reference_point", "selections")
"""What :func:`run_sweep_task` returns, and so what a kept run must hold."""


def unfinished(result: dict[str, Any]) -> str | None:
    """What a kept run lacks of a finished one (see :data:`RESULT_KEYS`), or None."""
    missing = [k for k in RESULT_KEYS if k not in result]
    return f"holds no finished run (it lacks {', '.join(map(repr, missing))})" if missing else None


def stale_runs(kept: dict[str, Checkpoint], results: dict[str, Any]) -> list[Path]:
    """The kept files a fresh start leaves behind: runs of an earlier sweep, not resumed."""
    return [c.path for key, c in kept.items() if key not in results and c.path.exists()]


def run_sweep(
    spec: SweepSpec,
    client: Any,
    out: Path,
    quiet: bool = False,
    kept: tuple[dict[str, Checkpoint], dict[str, dict[str, Any]]] | None = None,
) -> list[dict[str, Any]]:
    """Every run of ``spec`` in :meth:`SweepSpec.tasks` order, the missing ones computed on
    ``client`` (each saved the moment it is gathered); ``kept`` from :func:`kept_runs` (by
    default a fresh start in ``out``)."""
    files, results = kept if kept is not None else kept_runs(spec, out)
    tasks = spec.tasks()
    todo = {key: (run_sweep_task, task) for key, task in tasks.items() if key not in results}
    if todo:
        for key, result in run_tasks(client, todo, "runs", quiet=quiet):
            files[key].save(result)
            results[key] = result
    return [results[key] for key in tasks]


@output_set()
def write_report(out: Path, spec: SweepSpec, results: list[dict[str, Any]]) -> list[Path]:
    """``sweep.md`` (a row per run, the median over seeds per cell) and ``sweep.json``."""
    label = CASES[0][0]
    lines = [
        "# Sweep",
        "",
        f"{len(results)} runs of {spec.budget} evaluations (population {spec.pop_size}). HV: hypervolume "
        "of the standing (and feasible) front against the fall penalties (180 deg, the summed torque "
        "limits, twice the horizon), as a fraction of the reference box (higher is better). "
        f"{label}: PSSA's pick.",
        "",
        "| reading | push | algorithm | seed | front | standing | HV "
        f"| {label} f1 (deg) | f2 (N m) | f3 (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    shown = push_labels([PushSpec.parse(r["task"]["push"]) for r in results])
    for r in results:
        t, sel = r["task"], r["selections"][label]
        lines.append(
            f"| {t['reading']} | {shown[PushSpec.parse(t['push'])]} | {t['algorithm']} | {t['seed']} "
            f"| {len(r['front']['F'])} | {sum(r['front']['standing'])} | {r['hypervolume']:.4f} "
            f"| {sel['f1']:.3f} | {sel['f2']:.2f} | {sel['f3']:.2f} |"
        )
    lines += [
        "",
        "Median [min, max] over seeds:",
        "",
        "| reading | push | algorithm | HV |",
        "|---|---|---|---|",
    ]
    cells: dict[tuple[str, PushSpec, str], list[float]] = {}
    for r in results:
        t = r["task"]
        cells.setdefault((t["reading"], PushSpec.parse(t["push"]), t["algorithm"]), []).append(
            r["hypervolume"]
        )
    for (reading, push, algorithm), hv in cells.items():
        lines.append(
            f"| {reading} | {shown[push]} | {algorithm} "
            f"| {np.median(hv):.4f} [{min(hv):.4f}, {max(hv):.4f}] |"
        )
    write_text(out / "sweep.md", "\n".join(lines) + "\n")
    write_json(out / "sweep.json", {"spec": spec.to_dict(), "runs": results})
    write_index(out, "posture-gym sweep", spec.to_dict())
    return [out / "sweep.md", out / "sweep.json", out / "index.html"]


def read_sweep_file(path: str | Path) -> dict[str, Any]:
    """The grid of a TOML file (see the module docstring), not yet checked."""
    return read_toml(path, "sweep")


def sweep(spec: SweepSpec, execution: Execution) -> tuple[list[dict[str, Any]], list[Path]]:
    """Run every task of ``spec`` not yet kept in ``execution.out/tasks`` on a cluster (none
    is started when all are kept) and write the report; returns the runs and the files."""
    if not isinstance(spec, SweepSpec):
        raise ValueError(f"spec must be a SweepSpec (SweepSpec.from_mapping reads a dict), got {spec!r:.60}")
    out = execution.folder()
    kept = kept_runs(spec, out, execution.resume, execution.force)  # refusals before a cluster starts
    if len(kept[1]) < len(spec.tasks()):
        with execution.client() as client:
            remove(stale_runs(*kept))  # only now: an unreachable cluster loses nothing
            results = run_sweep(spec, client, out, quiet=execution.quiet, kept=kept)
    else:
        results = run_sweep(spec, None, out, kept=kept)
    return results, write_report(out, spec, results)
