"""The paper's experiment, end to end, with its tables and figures (``posture-gym reproduce``).

The robot is pushed (20 N at the shoulder for 0.5 s), MQEA (Table II: 50 solutions
per generation, 10 generations after the first, so 550 evaluations) tunes the 12 ILQR
weights for f1-f3, and PSSA picks a solution for Case 1 (10:2:1) and Case 2 (1:2:10)
under the belief (xi = 0.25) and plausibility (xi = 0.75) measures. Written to the
output folder: Table III and IV beside the paper's numbers, Fig. 2 (the front in the three
planes and in 3-D, selections marked), Fig. 3 (snapshots every 0.2 s), the joint
angle, torque and ZMP trajectories, a GIF per selection, a table of how other
readings of the paper's open details compare with Table III, Table III-IV again under
the reading with 1 ILQR iteration (where f1 is a live objective), and ``run.json``
(the settings, seed, versions, every evaluated point, the front and the selections).
``robust=SET`` adds a third experiment, the feasible one tuned on a scenario set
(``robust_unconstrained``: without the contact constraints).

The paper's and the side experiments are optimized in this process, one after the other,
each generation's population one batched ILQR solve over every core; with a cluster asked
for (``Execution(workers=...)``, ``scheduler=...`` or ``dashboard=True``) they run side by
side, each generation evaluated in chunks on the Dask workers, with the readings and the
1-iteration rerun as tasks beside them. The results are the same bit for bit.
Every generation of every experiment is checkpointed (atomically);
``resume`` continues both, and a fresh start refuses to overwrite the checkpoints without
``force``. Same seed, same output::

    >>> from posture_gym.experiments import Execution, ReproduceConfig, reproduce
    >>> result = reproduce(ReproduceConfig(generations=2), Execution(out="out"))  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import functools
import sys
import time
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.core.algorithm import Algorithm

from posture_gym._checks import choice, finite, flag, integer, positive
from posture_gym.control.feasibility import Feasibility
from posture_gym.control.ilqr import ITERATION_LIMIT
from posture_gym.control.policy import LOOPS
from posture_gym.experiments.algorithms import ALGORITHMS, make_algorithm
from posture_gym.experiments.analysis import selections_of
from posture_gym.experiments.beside import beside
from posture_gym.experiments.checkpoint import Checkpoint, mark_finished, refuse_fresh_start, remove
from posture_gym.experiments.execution import Execution
from posture_gym.experiments.figures import check_dpi
from posture_gym.experiments.helper_process import HelperProcess, helper_process
from posture_gym.experiments.html_report import write_index
from posture_gym.experiments.optimize import optimize, run_to_budget
from posture_gym.experiments.outputs import output_set, versions, write_json
from posture_gym.experiments.reading import BUILT_IN, Reading
from posture_gym.experiments.readings import reading_scores, readings_sweep
from posture_gym.experiments.report import write_figures, write_readings, write_tables
from posture_gym.experiments.validate import (
    DEFAULT_ENVELOPE_ITERATIONS,
    ENVELOPE_MODULES,
    MAX_ENVELOPE_ITERATIONS,
    trials_of,
    validate_experiments,
    write_validation_figures,
    write_validation_table,
)
from posture_gym.push import PAPER_PUSH, PushSpec
from posture_gym.tuning.problem import FEASIBLE_WEIGHT_UPPER, PostureProblem
from posture_gym.tuning.scenarios import ScenarioSet

FEASIBLE_SOLVER = {"max_iter": 20, "tol": 1e-6}
"""The feasible experiment's ILQR: converged (to a relative cost decrease of 1e-6, at most 20
iterations; 3 iterations leave the contact penalty unsatisfied)."""

MAX_GENERATIONS = MAX_POP_SIZE = 100_000
"""Caps on a reproduction's size: 10^5 generations of 10^5 solutions is far past any run
this machine finishes (a typo such as ``--generations 99999999999`` is refused)."""

SHAPING = (
    "seed", "algorithm", "generations", "pop_size", "max_iter", "loop", "tolerance", "push_force",
    "push_duration", "com_fraction",
)  # fmt: skip
"""The settings that shape an optimization: a checkpoint made with others does not resume."""
READING_SETS = ("max_iter", "loop", "tolerance", "push_force", "push_duration", "com_fraction")
"""The settings a :class:`Reading` sets in their place (left at their defaults beside one)."""


@dataclass(frozen=True)
class ReproduceConfig:
    """The settings of a reproduction; the defaults are the paper's (Table II, the text).

    Args:
        seed: the optimizers' seed (same seed, same output).
        algorithm: the optimizer, a name of :data:`~posture_gym.experiments.algorithms.ALGORITHMS`.
        generations: generations after the first (Table II: 10, so 550 evaluations).
        pop_size: solutions per generation (Table II: 50).
        max_iter: ILQR iterations per solve (the paper: 3).
        loop: ``"closed"`` (feedback gains) or ``"open"`` replay.
        tolerance: recovery-time tolerance of f3 (degrees).
        push_force, push_duration: the push at the shoulder (N, s).
        com_fraction: where the point masses sit along the links (1 = distal ends).
        reading: another reading of the paper's open choices for the paper experiment (a
            :class:`~posture_gym.experiments.reading.Reading`, a built-in reading's name or
            a TOML file; ``None``: the text's, as the fields above set it). It sets the
            ILQR, the push, the masses, the replay and f1-f3, so those fields stay at their
            defaults beside it; the side experiments add their own settings to it.
        readings: also score other readings of the paper and rerun with 1 ILQR iteration.
        feasible: also run the feasible experiment (contact constraints, same seed and budget).
        robust: also run the robust experiment on this scenario set (a name or ``None``).
        robust_unconstrained: tune the robust experiment without the contact constraints.
        mpc: also run the MPC experiment: the feasible one with every individual a
            receding-horizon ILQR replanning each control step (``controller="mpc"``).
        validate: replay the picks in the MuJoCo twin, with push envelopes of
            ``envelope_iterations`` bisection steps.
        animations: write a GIF per pick.
        dpi: the figures' resolution.
    """

    seed: int = 1
    algorithm: str = "mqea"
    generations: int = 10
    pop_size: int = 50
    max_iter: int = 3
    loop: str = "closed"
    tolerance: float = 5.0
    push_force: float = 20.0
    push_duration: float = 0.5
    com_fraction: float = 1.0
    reading: Reading | str | None = None
    readings: bool = True
    feasible: bool = True
    robust: str | None = None
    robust_unconstrained: bool = False
    mpc: bool = False
    validate: bool = True
    envelope_iterations: int = DEFAULT_ENVELOPE_ITERATIONS
    animations: bool = True
    dpi: int = 110

    def __post_init__(self) -> None:
        integer("seed", self.seed, minimum=0)
        choice("algorithm", self.algorithm, ALGORITHMS)
        integer("generations", self.generations, minimum=0, maximum=MAX_GENERATIONS)
        integer("pop_size", self.pop_size, minimum=1, maximum=MAX_POP_SIZE)
        integer("envelope_iterations", self.envelope_iterations, minimum=0, maximum=MAX_ENVELOPE_ITERATIONS)
        integer("max_iter", self.max_iter, minimum=1, maximum=ITERATION_LIMIT)
        choice("loop", self.loop, LOOPS)
        positive("tolerance", self.tolerance)
        finite("push_force", self.push_force)
        positive("push_duration", self.push_duration, allow_zero=True)
        positive("com_fraction", self.com_fraction, maximum=1.0)
        for name in ("readings", "feasible", "robust_unconstrained", "mpc", "validate", "animations"):
            flag(name, getattr(self, name))
        check_dpi(self.dpi)
        self._check_reading()
        if self.robust is not None and not (isinstance(self.robust, str) and self.robust.strip()):
            raise ValueError(
                f"robust (--robust) needs a scenario set name such as 'robust', got {self.robust!r}"
            )
        if self.robust_unconstrained and not self.robust:
            raise ValueError(
                "robust_unconstrained tunes the robust experiment: name its scenario set (--robust SET)"
            )
        make_algorithm(self.algorithm, self.pop_size)  # MQEA's population rule
        PushSpec.force(self.push_force, self.push_duration)
        if self.robust is not None:
            try:
                ScenarioSet.parse(self.robust)
            except ValueError as exc:
                raise ValueError(f"robust (--robust): {exc}") from None
        constrained = self.feasible or self.mpc or (self.robust is not None and not self.robust_unconstrained)
        if self.algorithm == "moead" and constrained:
            raise ValueError(
                "pymoo's MOEA/D handles no constraints, and the feasible and robust experiments have "
                "them: run moead with --no-feasible (and --robust-unconstrained)"
            )

    def _check_reading(self) -> None:
        """A reading loaded (by name or file) and alone in setting what it sets."""
        if self.reading is None:
            return
        if isinstance(self.reading, (str, Path)):
            object.__setattr__(self, "reading", Reading.load(self.reading))
        if not isinstance(self.reading, Reading):
            raise ValueError(
                f"reading must be a Reading, a built-in name or a TOML file, got {self.reading!r:.60}"
            )
        clashing = [k for k in READING_SETS if getattr(self, k) != getattr(DEFAULT_CONFIG_VALUES, k)]
        if clashing:
            flags = ", ".join("--" + k.replace("_", "-") for k in clashing)
            raise ValueError(
                f"--reading {self.reading.name!r} sets what {flags} "
                f"set{'s' * (len(clashing) == 1)}: drop {'it' if len(clashing) == 1 else 'them'}"
            )
        self.reading.problem_kwargs()  # a horizon that is no whole number of steps, now

    @property
    def budget(self) -> int:
        """Evaluations of each experiment: a population per generation, the first included."""
        return self.pop_size * (self.generations + 1)

    def problem(self, **overrides: Any) -> PostureProblem:
        """The paper experiment's problem (``overrides`` change its keyword arguments)."""
        if isinstance(self.reading, Reading):
            return self.reading.problem(**overrides)
        kwargs: dict[str, Any] = {
            "push": {"force": self.push_force, "duration": self.push_duration},
            "max_iter": self.max_iter,
            "loop": self.loop,
            "tolerance_deg": self.tolerance,
            "model_kwargs": {"com_fractions": self.com_fraction},
        }
        kwargs.update(overrides)
        return PostureProblem(**kwargs)

    def feasible_problem(self) -> PostureProblem:
        """The feasible experiment: the paper's, plus the contact and joint-range constraints
        (ILQR penalty and pymoo ``G``), torque weights up to 1e-2 and a converged ILQR."""
        return self.problem(feasibility=Feasibility(), weight_upper=FEASIBLE_WEIGHT_UPPER, **FEASIBLE_SOLVER)

    def robust_problem(self) -> PostureProblem:
        """The robust experiment: the feasible one, scored on the scenario set ``robust``
        (aggregated by its own rule) instead of the one push; with ``robust_unconstrained``
        without the contact and joint-range constraints (the paper's problem on the set)."""
        return self.problem(
            feasibility=None if self.robust_unconstrained else Feasibility(),
            weight_upper=FEASIBLE_WEIGHT_UPPER,
            scenarios=self.robust,
            push=PAPER_PUSH,
            **FEASIBLE_SOLVER,
        )

    def mpc_problem(self) -> PostureProblem:
        """The MPC experiment: the feasible one (contact constraints, its weight bounds and
        converged first plans), each individual replanning every control step over
        :class:`~posture_gym.control.mpc.MPCPolicy`'s default horizon and iterations."""
        return self.problem(
            feasibility=Feasibility(), weight_upper=FEASIBLE_WEIGHT_UPPER, controller="mpc", **FEASIBLE_SOLVER
        )

    def signature(self, experiment: str = "paper") -> dict[str, Any]:
        """What a checkpoint of ``experiment`` must have been made with to resume."""
        signature: dict[str, Any] = {k: getattr(self, k) for k in SHAPING}
        if isinstance(self.reading, Reading):
            signature["reading"] = {k: v for k, v in self.reading.to_dict().items() if k != "description"}
        if experiment != "paper":
            signature["experiment"] = experiment
        if experiment == "robust":  # the set itself: a named set that changes invalidates it
            signature["scenarios"] = ScenarioSet.parse(self.robust).to_dict()
            signature["unconstrained"] = self.robust_unconstrained
        if experiment == "mpc":  # the receding horizon's settings shape it too
            signature["mpc"] = self.mpc_problem().mpc
        return signature


def checkpoint_of(config: ReproduceConfig, out: Path, experiment: str = "paper") -> Checkpoint:
    """``checkpoint.pkl`` (the paper's experiment) or ``checkpoint_<experiment>.pkl``."""
    name = "checkpoint.pkl" if experiment == "paper" else f"checkpoint_{experiment}.pkl"
    return Checkpoint(out / name, config.signature(experiment))


@dataclass
class Experiments:
    """The problems of a reproduction: the paper's, and the side experiments asked for."""

    paper: PostureProblem
    side: dict[str, PostureProblem] = field(default_factory=dict)
    stale: list[Path] = field(default_factory=list)
    """An earlier run's checkpoints that a forced fresh start removes once the cluster is up."""

    @property
    def names(self) -> list[str]:
        return ["paper", *self.side]


def prepare(config: ReproduceConfig, execution: Execution) -> Experiments:
    """Every refusal before a cluster or a run starts: the problems, the checkpoints a
    resume needs or a fresh start would overwrite (removed with ``force``)."""
    out = execution.out
    if execution.resume and not (out / "checkpoint.pkl").is_file():
        raise ValueError(f"--resume: no checkpoint at {out / 'checkpoint.pkl'}; run without --resume")
    experiments = Experiments(config.problem())
    if config.feasible:
        experiments.side["feasible"] = config.feasible_problem()
    robust_hint = "the --robust SET it was started with (and --robust-unconstrained if it was)"
    _refuse_dropping(execution, "robust", bool(config.robust), robust_hint)
    _refuse_dropping(execution, "mpc", config.mpc, "--mpc")
    if config.robust:
        try:
            experiments.side["robust"] = config.robust_problem()
        except ValueError as exc:
            raise ValueError(f"--robust: {exc}") from None
    if config.mpc:
        experiments.side["mpc"] = config.mpc_problem()
    folder = execution.folder()
    if not execution.resume:  # every experiment's checkpoint, also one this run does not ask for
        mine = [checkpoint_of(config, folder, e) for e in experiments.names]
        paths = [c.path for c in mine]
        others = [p for p in sorted(folder.glob("checkpoint_*.pkl")) if p not in paths]
        # a finished run's own checkpoints, of these settings, are replaced (checkpoint.FINISHED)
        experiments.stale = refuse_fresh_start([*paths, *others], execution.force, replaceable=mine)
    return experiments


def _refuse_dropping(execution: Execution, experiment: str, asked: bool, flag_hint: str) -> None:
    """A resume without a side experiment whose checkpoint is there would drop it: refused."""
    checkpoint = execution.out / f"checkpoint_{experiment}.pkl"
    if execution.resume and not asked and checkpoint.is_file():
        what = "an MPC experiment" if experiment == "mpc" else f"a {experiment} experiment"
        raise ValueError(
            f"--resume: {checkpoint} holds {what}; pass {flag_hint} to resume it, or remove the "
            "file to drop it"
        )


def one_iteration_reading(config: ReproduceConfig) -> dict[str, Any]:
    """The same experiment with 1 ILQR iteration, a reading in which f1 is a live objective
    (a task beside the optimization)."""
    problem = config.problem(max_iter=1, record_history=False)
    optimizer = run_to_budget(problem, config.algorithm, config.pop_size, config.budget, config.seed)
    result = selections_of(problem, optimizer.opt)
    return {k: result[k] for k in ("selections", "correlations", "checks")}


@dataclass
class Optimized:
    """The finished optimizers of a reproduction and the tasks run beside them."""

    paper: Algorithm
    side: dict[str, Algorithm]
    readings: list[dict[str, Any]]
    one_iteration: dict[str, Any] | None
    seconds: float


def optimize_all(
    config: ReproduceConfig,
    execution: Execution,
    experiments: Experiments,
    then: Callable[[], Any] | None = None,
) -> Optimized:
    """Optimize the paper's and the side experiments and run the readings and the
    1-iteration rerun: in this process one after the other (the compiled kernels spread
    each batched solve over every core), or, on a cluster the execution asks for, side by
    side (their generations chunked over the workers, the readings and the rerun as tasks
    beside them). Both give the same results bit for bit. ``then`` runs beside the
    optimizations once the work beside them is done (on a cluster: as they start)."""
    started = time.perf_counter()
    out = execution.out

    def run(name: str, problem: PostureProblem, client: Any, position: int) -> Algorithm:
        desc = config.algorithm.upper() + ("" if name == "paper" else f" {name}")
        return optimize(
            problem, config.algorithm, config.pop_size, config.budget, config.seed,
            checkpoint_of(config, out, name), execution.resume, client, execution.quiet, desc, position,
        )  # fmt: skip

    if not execution.uses_cluster:
        remove(experiments.stale)
        steps = [*reading_scores(config.seed), functools.partial(one_iteration_reading, config)]
        steps = steps if config.readings else []
        with beside([*steps, *([then] if then else [])]) as work:  # on the core the solves leave
            paper = run("paper", experiments.paper, None, 0)
            side = {name: run(name, problem, None, 0) for name, problem in experiments.side.items()}
            rows = work.result()[: len(steps)]
        one_iteration = rows.pop() if rows else None
        return Optimized(paper, side, rows, one_iteration, time.perf_counter() - started)
    with execution.client() as client:
        remove(experiments.stale)  # only now: an unreachable cluster loses nothing
        if then is not None:
            then()
        readings = alternative = None
        if config.readings:  # independent of the optimization: tasks beside it
            readings = client.submit(readings_sweep, config.seed, pure=False)
            alternative = client.submit(one_iteration_reading, config, pure=False)
        pool = ThreadPoolExecutor(max_workers=2)
        background = {
            name: pool.submit(run, name, problem, client, bar)
            for bar, (name, problem) in enumerate(experiments.side.items(), start=1)
        }
        pool.shutdown(wait=False)
        paper = run("paper", experiments.paper, client, 0)
        side = {name: future.result() for name, future in background.items()}
        rows = readings.result() if readings is not None else []
        one_iteration = alternative.result() if alternative is not None else None
    return Optimized(paper, side, rows, one_iteration, time.perf_counter() - started)


def evaluated_points(problem: PostureProblem) -> dict[str, np.ndarray]:
    """Every evaluation of a run, stacked (``X``, ``F``, ``G`` and the extras)."""
    if not problem.history:
        return {}
    return {
        k: np.vstack([h[k] if np.ndim(h[k]) > 1 else np.asarray(h[k])[:, None] for h in problem.history])
        for k in problem.history[0]
    }


def side_record(optimizer: Algorithm) -> tuple[dict[str, Any], dict[str, Any]]:
    """The picks of a finished side experiment (feasible, robust) and its record entry."""
    run = selections_of(optimizer.problem, optimizer.opt)
    entry = {
        "settings": optimizer.problem.settings,
        "selections": run["selections"],
        "evaluations": int(optimizer.evaluator.n_eval),
        "front": {"X": run["X"], "F": run["front"], "fell": ~run["standing"]},
    }
    return run, entry


def pick_weights(selections: dict[str, Any]) -> dict[str, np.ndarray]:
    """``label: weights`` of an experiment's picks (its record's ``selections``)."""
    return {label: np.asarray(sel["weights"]) for label, sel in selections.items()}


def validate_picks(
    out: Path,
    runs: dict[str, tuple[PostureProblem, dict[str, Any]]],
    config: ReproduceConfig,
    helper: HelperProcess | None = None,
) -> tuple[dict[str, Any], list[Path]]:
    """Every experiment's picks replayed in the twin, the envelopes in ``helper`` beside the
    rest (:func:`~posture_gym.experiments.validate.validate_experiments`): the record's
    ``validation`` entries and the validation figures (drawn while the helper computes
    the envelopes); ``validation.md`` written."""
    picks = {exp: (problem, pick_weights(selections)) for exp, (problem, selections) in runs.items()}
    figures: list[Path] = []

    def draw(results: dict[str, dict[str, Any]]) -> None:
        trials = trials_of(picks, results)
        figures.extend(write_validation_figures(out, runs["paper"][0], trials, config.dpi, config.animations))

    results = validate_experiments(picks, config.envelope_iterations, helper, draw)
    validation = {
        exp: {"rows": r["rows"], "capture_impulse": r["capture_impulse"]} for exp, r in results.items()
    }
    write_validation_table(out, results)
    return validation, figures


@dataclass
class Reproduction:
    """What :func:`reproduce` computed and wrote."""

    out: Path
    evaluations: int
    correlations: dict[str, float | None]
    checks: dict[str, bool]
    tables: list[Path]
    figures: list[Path]
    seconds: dict[str, float]

    @property
    def record(self) -> Path:
        return self.out / "run.json"

    @property
    def written(self) -> list[Path]:
        return [*self.tables, *self.figures, self.record]


REPRODUCTION_OUTPUTS = (
    *(
        "run.json",
        "index.html",
        "table3*.md",
        "table4*.md",
        "readings.md",
        "validation.md",
        "validation.json",
    ),
    *("fig2_front.png", "fig3_snapshots.png", "fig4_twin_snapshots.png", "trajectories.png"),
    *("twin_*.png", "anim_*.gif", "twin_*.gif"),
)
"""The files a reproduction writes into its folder (glob patterns): those of an earlier run
that this one does not write are removed when its outputs are in place."""


def run_summary(record: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """A run record's verdicts for its report: the paper's qualitative checks and the rank
    correlations of the objectives on the front."""
    return {
        "The paper's qualitative checks": dict(record.get("qualitative_checks") or {}),
        "Spearman rank correlations on the front": dict(record.get("rank_correlations") or {}),
    }


class LateHelper:
    """The envelopes' helper process (:mod:`~posture_gym.experiments.helper_process`), started
    by ``start()`` once the work beside the optimizations is done (with none, as they
    start): its imports (2-4 s of a core) then take the core the side experiments' solves
    leave (started with the run beside the readings, they slowed the optimization by
    1.5-2 s; started with the validation, they delayed it by as much). A context manager
    that ends the helper, however the block ends."""

    def __init__(self, use: bool) -> None:
        self.use, self.helper, self.started = use, None, False
        self._stack = contextlib.ExitStack()

    def start(self) -> HelperProcess | None:
        """Start the helper if it is not (called again: the same one); None without one."""
        if not self.started:
            self.started = True
            self.helper = self._stack.enter_context(helper_process(self.use, ENVELOPE_MODULES))
        return self.helper

    def __enter__(self) -> LateHelper:
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()


def reproduce(
    config: ReproduceConfig, execution: Execution, command: list[str] | None = None
) -> Reproduction:
    """Run the reproduction ``config`` describes, as ``execution`` says, and write its
    outputs; ``command`` (the command line, if any) is recorded in ``run.json``."""
    if not isinstance(config, ReproduceConfig) or not isinstance(execution, Execution):
        raise ValueError("reproduce takes a ReproduceConfig and an Execution (see their docstrings)")
    started = time.perf_counter()
    experiments = prepare(config, execution)
    if experiments.paper.fell_during_push:
        print(
            "warning: the push topples the robot before control starts; every controller will fall",
            file=sys.stderr,
        )
    with LateHelper(config.validate and config.envelope_iterations > 0) as helper:
        optimized = optimize_all(config, execution, experiments, then=helper.start)
        reproduction = _outputs(config, execution, experiments, optimized, helper.start(), command)
    mark_finished([checkpoint_of(config, execution.out, name) for name in experiments.names])
    reproduction.seconds["all outputs"] = time.perf_counter() - started
    return reproduction


def _outputs(
    config: ReproduceConfig,
    execution: Execution,
    experiments: Experiments,
    optimized: Optimized,
    helper: HelperProcess | None,
    command: list[str] | None,
) -> Reproduction:
    """Everything :func:`reproduce` writes after the optimization: the picks, their
    validation in the twin, the tables, figures and ``run.json``."""
    seconds = {"optimization": optimized.seconds}
    out, problem = execution.out, optimized.paper.problem
    main_run = selections_of(problem, optimized.paper.opt)
    record_experiments: dict[str, Any] = {
        "paper": {"settings": problem.settings, "selections": main_run["selections"]}
    }
    side_runs = {}
    for name, optimizer in optimized.side.items():
        side_runs[name], record_experiments[name] = side_record(optimizer)
    evaluated = evaluated_points(problem)
    all_F = evaluated.get("F", main_run["front"])
    if "fell" in evaluated:
        all_F = all_F[evaluated["fell"][:, 0] < 0.5]  # fallen points sit at the penalties
    model_figures = functools.partial(
        write_figures, out, problem, main_run["front"], all_F, main_run["picks"], main_run["traj"],
        config.dpi, animations=config.animations,
    )  # fmt: skip
    # they replace the earlier run's together, or none does; the model's figures are drawn
    # beside the MuJoCo validation (on the core its solves and MuJoCo's steps leave)
    with output_set(out, REPRODUCTION_OUTPUTS), beside([model_figures]) as drawing:
        validation, twin_figures = {}, []
        if config.validate:
            stage = time.perf_counter()
            runs = {"paper": (problem, main_run["selections"])}
            runs.update(
                {name: (optimized.side[name].problem, run["selections"]) for name, run in side_runs.items()}
            )
            validation, twin_figures = validate_picks(out, runs, config, helper)
            seconds["MuJoCo validation and envelopes"] = time.perf_counter() - stage
        tables = _write_tables(out, config, experiments, main_run, side_runs, validation, optimized)
        if optimized.one_iteration:
            record_experiments["one_iteration"] = {
                "settings": {**problem.settings, "max_iter": 1},
                "selections": optimized.one_iteration["selections"],
            }
        record = run_record(config, optimized, main_run, record_experiments, validation, evaluated, command)
        write_json(out / "run.json", record)
        figures = [*drawing.result()[0], *twin_figures]
        figures.append(
            write_index(
                out, "posture-gym reproduce", record["settings"], command, summary=run_summary(record)
            )
        )
    return Reproduction(
        out, int(optimized.paper.evaluator.n_eval), main_run["correlations"], main_run["checks"],
        tables, figures, seconds,
    )  # fmt: skip


def run_record(
    config: ReproduceConfig,
    optimized: Optimized,
    main_run: dict[str, Any],
    experiments: dict[str, Any],
    validation: dict[str, Any],
    evaluated: dict[str, np.ndarray],
    command: list[str] | None,
) -> dict[str, Any]:
    """``run.json``: the settings, seed, versions, every evaluated point, the front, the
    picks of every experiment, the readings and the twin's validation."""
    return {
        "command": command,
        "seed": config.seed,
        "algorithm": config.algorithm,
        "evaluations": int(optimized.paper.evaluator.n_eval),
        "settings": optimized.paper.problem.settings,
        "versions": versions(),
        "evaluated": evaluated,
        "front": {"X": main_run["X"], "F": main_run["front"], "fell": ~main_run["standing"]},
        "selections": main_run["selections"],
        "rank_correlations": main_run["correlations"],
        "qualitative_checks": main_run["checks"],
        "reading": (config.reading if isinstance(config.reading, Reading) else BUILT_IN["paper"]).to_dict(),
        "readings": optimized.readings,
        "one_iteration_reading": optimized.one_iteration,
        "experiments": experiments,
        "validation": validation,
    }


def _write_tables(
    out: Path,
    config: ReproduceConfig,
    experiments: Experiments,
    main_run: dict[str, Any],
    side_runs: dict[str, dict[str, Any]],
    validation: dict[str, Any],
    optimized: Optimized,
) -> list[Path]:
    """Tables III and IV of every experiment (with the twin's outcomes), the readings'
    table and the 1-iteration reading's tables."""

    def outcomes(exp: str) -> dict[str, str] | None:
        if exp not in validation:
            return None
        return {label: row["twin"]["outcome"] for label, row in validation[exp]["rows"].items()}

    tables = write_tables(out, main_run["selections"], outcomes=outcomes("paper"))
    if "feasible" in side_runs:
        tables += write_tables(
            out, side_runs["feasible"]["selections"], "_feasible", " - feasible experiment",
            outcomes=outcomes("feasible"),
        )  # fmt: skip
    if "robust" in side_runs:
        first = experiments.side["robust"].scenarios.scenarios[0].name
        unconstrained = ", without the contact constraints" if config.robust_unconstrained else ""
        note = (
            f" - robust experiment (tuned on scenario set {config.robust!r}{unconstrained}; shown on "
            f"its first scenario, {first})"
        )
        tables += write_tables(out, side_runs["robust"]["selections"], "_robust", note, outcomes("robust"))
    if "mpc" in side_runs:
        note = " - MPC experiment (the feasible one, every controller replanning each step)"
        tables += write_tables(out, side_runs["mpc"]["selections"], "_mpc", note, outcomes("mpc"))
    if validation:
        tables.append(out / "validation.md")
    if optimized.one_iteration:
        tables += write_tables(
            out, optimized.one_iteration["selections"], "_one_iteration", " - reading: 1 ILQR iteration"
        )
    if optimized.readings:
        tables.append(write_readings(out, optimized.readings))
    return tables


DEFAULT_CONFIG_VALUES = ReproduceConfig()
