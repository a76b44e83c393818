"""``posture-gym sweep``: a grid of whole optimisation runs, one Dask task each.

The grid is seeds x algorithms x pushes x readings, from a TOML file, flags, or both
(flags win)::

    # sweep.toml
    seeds = [1, 2, 3, 4]
    algorithms = ["mqea", "nsga2"]
    readings = ["paper", "feasible"]      # keys of posture_gym.cli.paper.READINGS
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

import argparse
import json
import math
import re
import sys
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym.cli.algorithms import ALGORITHMS, make_algorithm
from posture_gym.cli.checkpoint import Checkpoint, refuse_fresh_start
from posture_gym.cli.common import CliError, add_cluster_arguments, cluster_from_args, output_dir, positive
from posture_gym.cli.paper import CASES, READINGS
from posture_gym.cluster import run_tasks
from posture_gym.push import PAPER_PUSH, PushSpec

READING_KWARGS = {key: kwargs for key, _, kwargs in READINGS}
KEYS = ("seeds", "algorithms", "readings", "pushes", "budget", "pop_size")
MAX_TASKS = 10_000
MAX_BUDGET = 10_000_000


@dataclass(frozen=True)
class SweepSpec:
    """A validated grid; :meth:`tasks` lists its runs in a fixed order."""

    seeds: tuple[int, ...] = (1, 2, 3, 4)
    algorithms: tuple[str, ...] = ("mqea",)
    readings: tuple[str, ...] = ("paper",)
    pushes: tuple[tuple[tuple[str, float], ...], ...] = (tuple(PAPER_PUSH.items()),)
    budget: int = 550
    pop_size: int = 50

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "sweep") -> SweepSpec:
        """Check every key and value; a :class:`CliError` names the first bad one."""
        unknown = sorted(set(data) - set(KEYS))
        if unknown:
            raise CliError(f"{source}: unknown key {unknown[0]!r} (expected {', '.join(KEYS)})")

        def items(key: str, default: tuple[Any, ...]) -> list[Any]:
            value = data.get(key, list(default))
            if not isinstance(value, (list, tuple)):
                raise CliError(f"{source}: {key!r} must be a list, got {value!r}")
            if not value:
                raise CliError(f"{source}: {key!r} is empty; the grid needs at least one")
            return list(value)

        def integer(key: str, value: Any, low: int) -> int:
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise CliError(f"{source}: {key!r} must be an integer >= {low}, got {value!r}")
            return value

        base = cls()
        seeds = tuple(dict.fromkeys(integer("seeds", s, 0) for s in items("seeds", base.seeds)))
        algorithms = tuple(items("algorithms", base.algorithms))
        for name in algorithms:
            if name not in ALGORITHMS:
                raise CliError(f"{source}: 'algorithms' has {name!r}; choose from {', '.join(ALGORITHMS)}")
        readings = tuple(items("readings", base.readings))
        for name in readings:
            if name not in READING_KWARGS:
                raise CliError(f"{source}: 'readings' has {name!r}; choose from {', '.join(READING_KWARGS)}")
        pushes = [
            canonical_push(push, f"{source}: 'pushes' entry {k}")
            for k, push in enumerate(items("pushes", ({"force": 20.0, "duration": 0.5},)))
        ]
        pop_size = integer("pop_size", data.get("pop_size", base.pop_size), 1)
        budget = integer("budget", data.get("budget", base.budget), pop_size)
        if budget > MAX_BUDGET:
            raise CliError(f"{source}: 'budget' must be at most {MAX_BUDGET}, got {budget}")
        for name in algorithms:
            try:
                make_algorithm(name, pop_size)  # MQEA's population rule, now and not in a worker
            except CliError as exc:
                raise CliError(f"{source}: 'pop_size' {pop_size} does not suit {name}: {exc}") from None
        spec = cls(seeds, algorithms, readings, tuple(dict.fromkeys(pushes)), budget, pop_size)
        runs = len(seeds) * len(algorithms) * len(readings) * len(spec.pushes)
        if runs > MAX_TASKS:
            raise CliError(f"{source}: the grid has {runs} runs, more than {MAX_TASKS}")
        return spec

    def tasks(self) -> dict[str, dict[str, Any]]:
        """``{key: task}`` for every cell and seed; a task is plain data (it pickles)."""
        out = {}
        for reading in self.readings:
            for push in self.pushes:
                for algorithm in self.algorithms:
                    for seed in self.seeds:
                        task = {
                            "reading": reading,
                            "push": dict(push),
                            "algorithm": algorithm,
                            "seed": seed,
                            "budget": self.budget,
                            "pop_size": self.pop_size,
                        }
                        out[task_key(task)] = task
        return out


def canonical_push(push: Any, where: str) -> tuple[tuple[str, float], ...]:
    """One fixed push, ``(("duration", d), ("force", f))`` or ``(("impulse", p),)``: the
    same push however it is spelt (a default duration filled in); a range, a zero
    magnitude, a bool or a recorded ``kind`` form is refused (``where`` names it)."""
    if not isinstance(push, Mapping):
        raise CliError(f"{where} must be a table like {{force = 20.0, duration = 0.5}}, got {push!r}")
    unknown = sorted(set(push) - {"force", "duration", "impulse"})
    if unknown:
        raise CliError(f"{where}: unknown push option {unknown[0]!r} (expected force, duration or impulse)")
    for key, value in push.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CliError(f"{where}: {key!r} must be one number, got {value!r}")
        try:
            float(value)
        except OverflowError:
            raise CliError(f"{where}: {key!r} is too large, got {value}") from None
    try:
        spec = PushSpec.parse(push)
    except ValueError as exc:
        raise CliError(f"{where}: {exc}") from None
    if spec.kind == "none" or spec.magnitude == 0 or (spec.kind == "force" and spec.duration == 0):
        raise CliError(f"{where} is no push; give a non-zero force and duration, or impulse")
    if spec.kind == "impulse":
        return (("impulse", float(spec.magnitude)),)
    return (("duration", float(spec.duration)), ("force", float(spec.magnitude)))


def push_label(push: Mapping[str, float], exact: bool = False) -> str:
    """``20 N x 0.5 s`` or ``impulse 8 N s``; ``exact``: every digit (keys and file names,
    so that two pushes that differ in the 7th digit stay two runs)."""
    f = repr if exact else (lambda v: f"{v:g}")
    if "impulse" in push:
        return f"impulse {f(push['impulse'])} N s"
    return f"{f(push['force'])} N x {f(push.get('duration', PAPER_PUSH['duration']))} s"


def task_key(task: Mapping[str, Any]) -> str:
    push = push_label(task["push"], exact=True)
    return f"{task['reading']} | {push} | {task['algorithm']} | seed {task['seed']}"


def task_file(task: Mapping[str, Any]) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "-", task_key(task)).strip("-") + ".pkl"


def run_sweep_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """One run of the grid: optimise, then PSSA's picks re-simulated (on a worker)."""
    from pymoo.indicators.hv import HV

    from posture_gym.cli.analysis import selections_of
    from posture_gym.cli.reproduce import reference_point
    from posture_gym.problem import PostureProblem

    kwargs = {**READING_KWARGS[task["reading"]], "push": dict(task["push"]), "record_history": False}
    problem = PostureProblem(**kwargs)
    algorithm = make_algorithm(task["algorithm"], task["pop_size"])
    algorithm.setup(problem, termination=("n_eval", task["budget"]), seed=task["seed"], verbose=False)
    while algorithm.has_next():
        algorithm.next()
    opt = algorithm.opt
    F, stood = opt.get("F"), opt.get("fell") == 0
    good = stood.copy()
    if problem.n_ieq_constr:
        good &= np.all(opt.get("G") <= 0, axis=1)
    ref = reference_point(problem)
    hv = float(HV(ref_point=ref)(F[good])) / float(np.prod(ref)) if good.any() else 0.0
    picks = selections_of(problem, opt)["selections"]
    return {
        "task": dict(task),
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
    ``resume``; a file that does not load is refused by name). A fresh start refuses to
    overwrite them without ``force``. Nothing here needs a cluster."""
    folder = out / "tasks"
    folder.mkdir(parents=True, exist_ok=True)
    kept = {key: Checkpoint(folder / task_file(task), task) for key, task in spec.tasks().items()}
    if resume:
        return kept, {key: c.load(kind=dict) for key, c in kept.items() if c.path.exists()}
    refuse_fresh_start([c.path for c in kept.values()], force)
    return kept, {}


def run_sweep(
    spec: SweepSpec,
    client: Any,
    out: Path,
    resume: bool = False,
    force: bool = False,
    quiet: bool = False,
    kept: tuple[dict[str, Checkpoint], dict[str, dict[str, Any]]] | None = None,
) -> list[dict[str, Any]]:
    """Every run of ``spec`` in :meth:`SweepSpec.tasks` order, the missing ones computed on
    ``client`` (each saved the moment it is gathered); ``kept`` from :func:`kept_runs`."""
    files, results = kept if kept is not None else kept_runs(spec, out, resume, force)
    tasks = spec.tasks()
    todo = {key: (run_sweep_task, task) for key, task in tasks.items() if key not in results}
    if todo:
        for key, result in run_tasks(client, todo, "runs", quiet=quiet):
            files[key].save(result)
            results[key] = result
    return [results[key] for key in tasks]


def write_report(out: Path, spec: SweepSpec, results: list[dict[str, Any]]) -> list[Path]:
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
    for r in results:
        t, sel = r["task"], r["selections"][label]
        lines.append(
            f"| {t['reading']} | {push_label(t['push'])} | {t['algorithm']} | {t['seed']} "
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
    cells: dict[tuple[str, str, str], list[float]] = {}
    for r in results:
        t = r["task"]
        cells.setdefault((t["reading"], push_label(t["push"]), t["algorithm"]), []).append(r["hypervolume"])
    for (reading, push, algorithm), hv in cells.items():
        lines.append(
            f"| {reading} | {push} | {algorithm} | {np.median(hv):.4f} [{min(hv):.4f}, {max(hv):.4f}] |"
        )
    (out / "sweep.md").write_text("\n".join(lines) + "\n")
    record = {"spec": asdict(spec), "runs": results}
    (out / "sweep.json").write_text(json.dumps(record, indent=1, sort_keys=True, default=float) + "\n")
    return [out / "sweep.md", out / "sweep.json"]


def read_sweep_file(path: str) -> dict[str, Any]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    file = Path(path)
    if not file.is_file():
        raise CliError(f"no sweep file at {path}")
    try:
        return tomllib.loads(file.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CliError(f"{path} is not valid TOML: {exc}") from None


def parse_push(text: str) -> dict[str, float]:
    """``--push force=20,duration=0.5`` or ``--push impulse=8``."""
    push = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not math.isfinite(number) or key.strip() in push:
            raise argparse.ArgumentTypeError(
                f"--push must be key=value pairs like force=20,duration=0.5 or impulse=8, each key "
                f"once, got {text!r}"
            )
        push[key.strip()] = number
    return push


def cmd_sweep(args: argparse.Namespace) -> int:
    data = read_sweep_file(args.file) if args.file else {}
    for key in KEYS:
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    spec = SweepSpec.from_mapping(data, f"sweep file {args.file}" if args.file else "sweep")
    out = output_dir(args.out)
    kept = kept_runs(spec, out, args.resume, args.force)  # refusals before a cluster starts
    if len(kept[1]) < len(spec.tasks()):
        with cluster_from_args(args) as client:
            results = run_sweep(spec, client, out, quiet=args.quiet, kept=kept)
    else:
        results = run_sweep(spec, None, out, kept=kept)
    written = write_report(out, spec, results)
    print((out / "sweep.md").read_text())
    print("wrote " + ", ".join(map(str, written)), file=sys.stderr)
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "sweep", help="a grid of seeds x algorithms x pushes x readings, one Dask task per run"
    )
    p.add_argument("file", nargs="?", default=None, help="a TOML file of the grid (flags override it)")
    p.add_argument("--out", default="out/sweep")
    p.add_argument("--seeds", nargs="+", type=positive(int, "--seeds", allow_zero=True), default=None)
    p.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=None)
    p.add_argument("--readings", nargs="+", choices=list(READING_KWARGS), default=None)
    p.add_argument(
        "--push",
        dest="pushes",
        action="append",
        type=parse_push,
        default=None,
        help="a push of the grid, force=F,duration=D or impulse=P (repeat for more)",
    )
    p.add_argument("--budget", type=positive(int, "--budget"), default=None, help="evaluations per run")
    p.add_argument("--pop-size", dest="pop_size", type=positive(int, "--pop-size"), default=None)
    p.add_argument("--resume", action="store_true", help="reuse the finished runs kept in --out/tasks")
    p.add_argument("--force", action="store_true", help="start afresh over the runs kept in --out/tasks")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_cluster_arguments(p)
    p.set_defaults(run=cmd_sweep)
