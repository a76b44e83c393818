"""``posture-gym reproduce``: the paper's experiment, end to end, with its tables and figures.

The robot is pushed (20 N at the shoulder for 0.5 s), MQEA (Table II: 50 solutions
per generation, 10 generations after the first, so 550 evaluations) tunes the 12 ILQR
weights for f1-f3, and PSSA picks a solution for Case 1 (10:2:1) and Case 2 (1:2:10)
under the belief (xi = 0.25) and plausibility (xi = 0.75) measures. Written to
``--out``: Table III and IV beside the paper's numbers, Fig. 2 (the front in the three
planes and in 3-D, selections marked), Fig. 3 (snapshots every 0.2 s), the joint
angle, torque and ZMP trajectories, a GIF per selection, a table of how other
readings of the paper's open details compare with Table III, Table III-IV again under
the reading with 1 ILQR iteration (where f1 is a live objective), and ``run.json``
(the settings, seed, versions, every evaluated point, the front and the selections).
``--robust SET`` adds a third experiment, the feasible one tuned on a scenario set
(``--robust-unconstrained``: without the contact constraints).
The paper's and the side experiments are optimised side by side, each generation's
population evaluated in chunks on a Dask cluster (a local one, or ``--scheduler``), with
the readings and the 1-iteration rerun as tasks beside them; the results equal a serial
run's bit for bit. Every generation of either experiment is checkpointed here
(atomically); ``--resume`` continues both, and a fresh start refuses to overwrite the
checkpoints without ``--force``. Same seed, same output.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.core.algorithm import Algorithm
from pymoo.indicators.hv import HV
from pymoo.termination import get_termination

from posture_gym.cli.algorithms import ALGORITHMS, make_algorithm
from posture_gym.cli.analysis import selections_of
from posture_gym.cli.checkpoint import Checkpoint, refuse_fresh_start
from posture_gym.cli.common import (
    CliError,
    add_cluster_arguments,
    cluster_from_args,
    finite,
    output_dir,
    positive,
)
from posture_gym.cli.paper import PAPER_TABLE_III, READINGS
from posture_gym.cli.report import clean, versions, write_figures, write_readings, write_tables
from posture_gym.cli.validate import (
    add_output_arguments,
    validate_experiment,
    write_validation_figures,
    write_validation_table,
)
from posture_gym.feasibility import Feasibility
from posture_gym.problem import FEASIBLE_WEIGHT_UPPER, PostureProblem
from posture_gym.push import PAPER_PUSH
from posture_gym.scenarios import ScenarioSet


def problem_from_args(args: argparse.Namespace, **overrides: Any) -> PostureProblem:
    kwargs: dict[str, Any] = {
        "push": {"force": args.push_force, "duration": args.push_duration},
        "max_iter": args.max_iter,
        "loop": args.loop,
        "tolerance_deg": args.tolerance,
        "model_kwargs": {"com_fractions": args.com_fraction},
    }
    kwargs.update(overrides)
    return PostureProblem(**kwargs)


def reference_point(problem: PostureProblem) -> np.ndarray:
    """The fall penalties bound every objective: a common hypervolume reference."""
    horizon = problem.horizon * problem.dt
    return np.array([180.0, float(problem.model.torque_limits.sum()), 2.0 * horizon])


NOT_IN_SIGNATURE = (
    "out", "resume", "quiet", "dpi", "readings", "no_animations", "run", "feasible", "validate",
    "envelope_iterations", "force", "scheduler", "workers", "dashboard", "robust", "robust_unconstrained",
)  # fmt: skip
"""Flags that do not change an optimisation (a checkpoint made with others still fits)."""


def checkpoint_of(args: argparse.Namespace, out: Path, experiment: str = "paper") -> Checkpoint:
    """``checkpoint.pkl`` (the paper's experiment) or ``checkpoint_<experiment>.pkl``."""
    signature = {k: v for k, v in vars(args).items() if k not in NOT_IN_SIGNATURE}
    signature["experiment"] = experiment
    if experiment == "robust":  # the set itself: a named set that changes invalidates the checkpoint
        signature["scenarios"] = ScenarioSet.parse(args.robust).to_dict()
        signature["unconstrained"] = bool(args.robust_unconstrained)
    if experiment == "paper":
        del signature["experiment"]  # checkpoints of earlier versions stay valid
    name = "checkpoint.pkl" if experiment == "paper" else f"checkpoint_{experiment}.pkl"
    return Checkpoint(out / name, signature)


def optimise(
    problem: PostureProblem,
    args: argparse.Namespace,
    out: Path,
    experiment: str = "paper",
    executor: Any = None,
    position: int = 0,
) -> Algorithm:
    """Run the optimiser generation by generation with a progress bar and a checkpoint
    (:func:`checkpoint_of`, written here wherever the evaluations run). With a Dask
    client as ``executor``, each generation is evaluated in chunks on its workers. With
    ``--resume`` the paper's checkpoint must exist; a later experiment's starts afresh
    when the interrupted run had not reached it."""
    from tqdm import tqdm

    budget = args.pop_size * (args.generations + 1)
    checkpoint = checkpoint_of(args, out, experiment)
    algorithm = None
    if args.resume and (experiment == "paper" or checkpoint.path.exists()):
        if not checkpoint.path.exists():
            raise CliError(
                f"--resume: no checkpoint at {checkpoint.path}; run without --resume to start afresh"
            )
        algorithm = checkpoint.load(ignore=("generations",), kind=Algorithm)
        if algorithm.evaluator.n_eval > budget:
            raise CliError(
                f"--resume: {checkpoint.path} holds {algorithm.evaluator.n_eval} evaluations, more than "
                f"--generations {args.generations} allows ({budget}); resume with at least as many "
                "generations, or start afresh in another --out"
            )
        algorithm.termination = get_termination("n_eval", budget)
        # a fresh criterion starts at 0 % progress: read the restored run's, or a finished
        # run would evaluate one more generation
        algorithm.termination.update(algorithm)
    if algorithm is None:
        algorithm = make_algorithm(args.algorithm, args.pop_size)
        algorithm.setup(problem, termination=("n_eval", budget), seed=args.seed, verbose=False)
    algorithm.problem.executor = executor  # a checkpoint holds none
    hv = HV(ref_point=reference_point(algorithm.problem))
    with tqdm(
        total=budget,
        initial=algorithm.evaluator.n_eval,
        unit="eval",
        disable=args.quiet,
        desc=args.algorithm.upper() + ("" if experiment == "paper" else f" {experiment}"),
        file=sys.stderr,
        position=position,
    ) as bar:
        while algorithm.has_next():
            algorithm.next()
            bar.update(algorithm.evaluator.n_eval - bar.n)
            front = algorithm.opt.get("F")
            bar.set_postfix(
                gen=algorithm.n_gen - 1, front=len(front), hv=f"{hv(front) / np.prod(hv.ref_point):.4f}"
            )
            checkpoint.save(algorithm)
    algorithm.problem.executor = None
    return algorithm


FEASIBLE_SOLVER = {"max_iter": 20, "tol": 1e-6}
"""The feasible experiment's ILQR: converged (to a relative cost decrease of 1e-6, at most 20
iterations; 3 iterations leave the contact penalty unsatisfied)."""


def feasible_problem(args: argparse.Namespace) -> PostureProblem:
    """The feasible experiment: the paper's, plus the contact and joint-range constraints
    (ILQR penalty and pymoo ``G``), torque weights up to 1e-2 and a converged ILQR."""
    return problem_from_args(
        args, feasibility=Feasibility(), weight_upper=FEASIBLE_WEIGHT_UPPER, **FEASIBLE_SOLVER
    )


def robust_problem(args: argparse.Namespace) -> PostureProblem:
    """The robust experiment: the feasible one, scored on the scenario set ``--robust``
    (aggregated by its own rule) instead of the one push; with ``--robust-unconstrained``
    without the contact and joint-range constraints (the paper's problem on the set)."""
    return problem_from_args(
        args,
        feasibility=None if args.robust_unconstrained else Feasibility(),
        weight_upper=FEASIBLE_WEIGHT_UPPER,
        scenarios=args.robust,
        push=PAPER_PUSH,
        **FEASIBLE_SOLVER,
    )


def one_iteration_reading(args: argparse.Namespace) -> dict[str, Any]:
    """The same experiment with 1 ILQR iteration, a reading in which f1 is a live objective."""
    from pymoo.optimize import minimize

    problem = problem_from_args(args, max_iter=1, record_history=False)
    res = minimize(
        problem,
        make_algorithm(args.algorithm, args.pop_size),
        ("n_eval", args.pop_size * (args.generations + 1)),
        seed=args.seed,
    )
    result = selections_of(problem, res.opt)
    return {k: result[k] for k in ("selections", "correlations", "checks")}


def table_iii_distance(f: Any) -> float:
    """Median over Table III's twelve numbers of ``|log10(ours / paper)|``, with ``ours`` the
    reading's median ``(f1, f2, f3)`` for every case (f1 floored at 0.01 degrees)."""
    ours = np.maximum(np.asarray(f, dtype=np.float64), [0.01, 1e-9, 1e-9])
    paper = np.array(list(PAPER_TABLE_III.values()))
    return float(np.median(np.abs(np.log10(ours / paper))))


def readings_sweep(args: argparse.Namespace, samples: int = 40) -> list[dict[str, Any]]:
    """Percentiles of f1-f3 over random weights under other readings of the paper (the same
    uniform draws scaled to each reading's weight bounds); a reading with constraints
    counts only its feasible controllers as standing."""
    rng = np.random.default_rng(args.seed)
    draws = rng.random((samples, 12))
    rows = []
    for _, name, kwargs in READINGS:
        problem = PostureProblem(record_history=False, **kwargs)
        weights = problem.xl + draws[:, : problem.n_var] * (problem.xu - problem.xl)
        obj, _, traj = problem.simulate(weights)
        ok = ~obj.fell
        if problem.feasibility is not None:
            ok &= np.all(problem.constraints(traj) <= 0, axis=1)
        row: dict[str, Any] = {"reading": name, "falls": int((~ok).sum()), "samples": samples}
        for key, values in (("f1", obj.f1), ("f2", obj.f2), ("f3", obj.f3)):
            row[key] = np.percentile(values[ok], [10, 50, 90]).tolist() if ok.any() else None
        medians = [row[k][1] if row[k] is not None else None for k in ("f1", "f2", "f3")]
        row["distance"] = table_iii_distance(medians) if None not in medians else None
        rows.append(row)
    return rows


def side_experiment(
    algorithm: Algorithm | None, experiments: dict[str, Any], name: str
) -> dict[str, Any] | None:
    """The picks of a finished side experiment (feasible, robust), entered in ``experiments``."""
    if algorithm is None:
        return None
    run = selections_of(algorithm.problem, algorithm.opt)
    experiments[name] = {
        "settings": algorithm.problem.settings,
        "selections": run["selections"],
        "evaluations": int(algorithm.evaluator.n_eval),
        "front": {"X": run["X"], "F": run["front"], "fell": ~run["standing"]},
    }
    return run


def cmd_reproduce(args: argparse.Namespace) -> int:
    # everything that can be refused is checked before a cluster or a run starts
    if args.resume and not (Path(args.out) / "checkpoint.pkl").is_file():
        raise CliError(
            f"--resume: no checkpoint at {Path(args.out) / 'checkpoint.pkl'}; run without --resume"
        )
    make_algorithm(args.algorithm, args.pop_size)  # MQEA's population rule
    problem = problem_from_args(args)
    problem_f = feasible_problem(args) if args.feasible else None
    if args.robust is not None and not args.robust.strip():
        raise CliError("--robust needs a scenario set name, e.g. --robust robust")
    if args.robust_unconstrained and not args.robust:
        raise CliError("--robust-unconstrained tunes the robust experiment: pass --robust SET as well")
    robust_checkpoint = Path(args.out) / "checkpoint_robust.pkl"
    if args.resume and not args.robust and robust_checkpoint.is_file():
        raise CliError(
            f"--resume: {robust_checkpoint} holds a robust experiment; pass the --robust SET it was "
            "started with (and --robust-unconstrained if it was), or remove the file to drop it"
        )
    try:
        problem_r = robust_problem(args) if args.robust else None
    except ValueError as exc:
        raise CliError(f"--robust: {exc}") from None
    out = output_dir(args.out)
    if not args.resume:
        experiments_run = [
            "paper",
            *(["feasible"] if args.feasible else []),
            *(["robust"] if args.robust else []),
        ]
        refuse_fresh_start([checkpoint_of(args, out, e).path for e in experiments_run], args.force)
    if problem.fell_during_push:
        print(
            "warning: the push topples the robot before control starts; every controller will fall",
            file=sys.stderr,
        )
    started = time.perf_counter()
    fan_out = args.readings or args.feasible or args.robust or args.scheduler is not None
    with cluster_from_args(args) if fan_out else contextlib.nullcontext() as client:
        readings = alternative = None
        if args.readings:  # independent of the optimisation: tasks beside it
            readings = client.submit(readings_sweep, argparse.Namespace(seed=args.seed), pure=False)
            plain = argparse.Namespace(**{k: v for k, v in vars(args).items() if k != "run"})
            alternative = client.submit(one_iteration_reading, plain, pure=False)
        side = {"feasible": problem_f, "robust": problem_r}
        pool = ThreadPoolExecutor(max_workers=2)  # their generations are cluster tasks
        background = {
            name: pool.submit(optimise, prob, args, out, name, client, bar)
            for bar, (name, prob) in enumerate(side.items(), start=1)
            if prob is not None
        }
        pool.shutdown(wait=False)
        algorithm = optimise(problem, args, out, executor=client)
        side_runs = {name: future.result() for name, future in background.items()}
        algorithm_f, algorithm_r = side_runs.get("feasible"), side_runs.get("robust")
        rows = readings.result() if readings is not None else []
        one_iteration = alternative.result() if alternative is not None else None
    problem = algorithm.problem
    opt_seconds = time.perf_counter() - started
    main_run = selections_of(problem, algorithm.opt)
    front, X, standing = main_run["front"], main_run["X"], main_run["standing"]
    picks, traj, selections = main_run["picks"], main_run["traj"], main_run["selections"]
    corr, checks = main_run["correlations"], main_run["checks"]
    evaluated = (
        {
            k: np.vstack([h[k] if np.ndim(h[k]) > 1 else np.asarray(h[k])[:, None] for h in problem.history])
            for k in problem.history[0]
        }
        if problem.history
        else {}
    )
    all_F = evaluated.get("F", front)
    if "fell" in evaluated:
        all_F = all_F[evaluated["fell"][:, 0] < 0.5]  # fallen points sit at the penalties
    experiments: dict[str, Any] = {
        "paper": {"settings": problem.settings, "selections": selections},
    }
    stage = time.perf_counter()
    seconds: dict[str, float] = {}
    feasible = side_experiment(algorithm_f, experiments, "feasible")
    robust = side_experiment(algorithm_r, experiments, "robust")
    validation: dict[str, Any] = {}
    trials: dict[str, Any] = {}
    if args.validate:
        runs = {"paper": (problem, selections)}
        if feasible is not None:
            runs["feasible"] = (algorithm_f.problem, feasible["selections"])
        if robust is not None:
            runs["robust"] = (algorithm_r.problem, robust["selections"])
        for exp, (prob, sels) in runs.items():
            weights = {label: np.asarray(sel["weights"]) for label, sel in sels.items()}
            result = validate_experiment(prob, weights, args.envelope_iterations)
            validation[exp] = {"rows": result["rows"], "capture_impulse": result["capture_impulse"]}
            trials[exp] = (result["trial"], list(weights))
            validation[exp]["_result"] = result
        write_validation_table(out, {k: v["_result"] for k, v in validation.items()})
        for v in validation.values():
            del v["_result"]
        seconds["MuJoCo validation and envelopes"] = time.perf_counter() - stage

    def outcomes(exp: str) -> dict[str, str] | None:
        if exp not in validation:
            return None
        return {label: row["twin"]["outcome"] for label, row in validation[exp]["rows"].items()}

    write_tables(out, selections, outcomes=outcomes("paper"))
    if feasible is not None:
        write_tables(
            out, feasible["selections"], "_feasible", " - feasible experiment", outcomes=outcomes("feasible")
        )
    if robust is not None:
        write_tables(
            out,
            robust["selections"],
            "_robust",
            f" - robust experiment (tuned on scenario set {args.robust!r}"
            f"{', without the contact constraints' if args.robust_unconstrained else ''}; shown on "
            f"its first scenario, {problem_r.scenarios.scenarios[0].name})",
            outcomes=outcomes("robust"),
        )
    if rows:
        write_readings(out, rows)
    if one_iteration:
        write_tables(out, one_iteration["selections"], "_one_iteration", " - reading: 1 ILQR iteration")
        experiments["one_iteration"] = {
            "settings": {**problem.settings, "max_iter": 1},
            "selections": one_iteration["selections"],
        }
    record = {
        "command": ["posture-gym", "reproduce", *sys.argv[2:]] if sys.argv[1:2] == ["reproduce"] else None,
        "seed": args.seed,
        "algorithm": args.algorithm,
        "evaluations": int(algorithm.evaluator.n_eval),
        "settings": problem.settings,
        "versions": versions(),
        "evaluated": {k: v for k, v in evaluated.items()},
        "front": {"X": X, "F": front, "fell": ~standing},
        "selections": selections,
        "rank_correlations": corr,
        "qualitative_checks": checks,
        "readings": rows,
        "one_iteration_reading": one_iteration,
        "experiments": experiments,
        "validation": validation,
    }
    (out / "run.json").write_text(json.dumps(clean(record), indent=1, sort_keys=True) + "\n")
    # the record first: a figure that cannot be drawn loses no computation
    written = write_figures(
        out, problem, front, all_F, picks, traj, args.dpi, animations=not args.no_animations
    )
    if validation:
        written += write_validation_figures(out, problem, trials, args.dpi, not args.no_animations)
    total = time.perf_counter() - started
    print((out / "table3.md").read_text())
    print(
        "rank correlations over the front (Spearman):",
        ", ".join(f"{k} {'-' if v is None else f'{v:+.2f}'}" for k, v in corr.items()),
    )
    for name, ok in checks.items():
        print(f"  [{'x' if ok else ' '}] {name}")
    stages = "".join(f"; {name} {t:.1f} s" for name, t in seconds.items())
    print(
        f"\n{algorithm.evaluator.n_eval} evaluations in {opt_seconds:.1f} s{stages}; "
        f"all outputs in {total:.1f} s:"
    )
    tables = [out / "table3.md", out / "table4.md"]
    if feasible is not None:
        tables += [out / "table3_feasible.md", out / "table4_feasible.md"]
    if robust is not None:
        tables += [out / "table3_robust.md", out / "table4_robust.md"]
    if validation:
        tables.append(out / "validation.md")
    if one_iteration:
        tables += [out / "table3_one_iteration.md", out / "table4_one_iteration.md"]
    if rows:
        tables.append(out / "readings.md")
    for path in [*tables, *written, out / "run.json"]:
        print(f"  {path}")
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "reproduce", help="the paper's experiment: MQEA over the ILQR weights, PSSA, tables, figures"
    )
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--seed", type=positive(int, "--seed", allow_zero=True), default=1)
    p.add_argument(
        "--algorithm",
        choices=ALGORITHMS,
        default="mqea",
        help="optimiser; all run at the same evaluation budget (default: mqea)",
    )
    p.add_argument(
        "--generations",
        type=positive(int, "--generations", allow_zero=True),
        default=10,
        help="generations after the first (Table II: 10, so 550 evaluations)",
    )
    p.add_argument(
        "--pop-size",
        type=positive(int, "--pop-size"),
        default=50,
        help="solutions per generation (Table II: 50)",
    )
    p.add_argument("--max-iter", type=positive(int, "--max-iter"), default=3)
    p.add_argument("--loop", choices=("closed", "open"), default="closed")
    p.add_argument(
        "--tolerance",
        type=positive(float, "--tolerance"),
        default=5.0,
        help="recovery-time tolerance of f3, degrees",
    )
    p.add_argument("--push-force", type=finite("--push-force"), default=20.0, help="N at the shoulder")
    p.add_argument("--push-duration", type=positive(float, "--push-duration", allow_zero=True), default=0.5)
    p.add_argument(
        "--com-fraction",
        type=positive(float, "--com-fraction"),
        default=1.0,
        help="where the point masses sit along the links (1 = distal ends)",
    )
    p.add_argument("--resume", action="store_true", help="continue from --out/checkpoint.pkl")
    p.add_argument("--force", action="store_true", help="start afresh over the checkpoints in --out")
    p.add_argument(
        "--no-readings",
        dest="readings",
        action="store_false",
        help="skip the table of other readings of the paper",
    )
    p.add_argument(
        "--no-feasible",
        dest="feasible",
        action="store_false",
        help="skip the feasible experiment (contact constraints, same seed and budget)",
    )
    p.add_argument(
        "--robust",
        metavar="SET",
        default=None,
        help="also run the robust experiment: the feasible one scored on this scenario set "
        "(e.g. robust; see posture_gym.scenarios); off by default",
    )
    p.add_argument(
        "--robust-unconstrained",
        action="store_true",
        help="tune the robust experiment without the contact and joint-range constraints (the "
        "paper's problem on the scenario set: picks a pinned foot can execute, a real foot may not)",
    )
    p.add_argument(
        "--no-validate",
        dest="validate",
        action="store_false",
        help="skip replaying the picks in the MuJoCo twin",
    )
    add_output_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_cluster_arguments(p)
    p.set_defaults(run=cmd_reproduce)
