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
The run checkpoints every generation and ``--resume`` continues it. Same seed, same
output.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.core.algorithm import Algorithm
from pymoo.indicators.hv import HV
from pymoo.termination import get_termination

from optimizers import MQEA, PSSA, RandomSearch
from posture_gym.cli.common import CliError, output_dir, positive
from posture_gym.figures import front_planes, snapshot_strips, trajectories
from posture_gym.problem import PostureProblem
from posture_gym.render import StickFigure, save_gif

CASES = (
    ("Case 1 (belief)", (10, 2, 1), 0.25),
    ("Case 1 (plausibility)", (10, 2, 1), 0.75),
    ("Case 2 (belief)", (1, 2, 10), 0.25),
    ("Case 2 (plausibility)", (1, 2, 10), 0.75),
)
PAPER_TABLE_III = {
    "Case 1 (belief)": (3.32, 231.03, 1.69),
    "Case 1 (plausibility)": (2.76, 398.03, 2.59),
    "Case 2 (belief)": (4.26, 188.59, 1.11),
    "Case 2 (plausibility)": (4.30, 208.72, 1.06),
}
# Table IV. R's third column is pieced together from fragments of the OCR copy.
PAPER_TABLE_IV = {
    "Case 1 (belief)": (
        (2335.58, 2217.02, 1462.69, 1591.24, 0.06, 1.53, 4.15, 4.24),
        (2.37, 8.52, 7.58, 2.77),
    ),
    "Case 1 (plausibility)": (
        (2071.99, 1252.48, 1474.14, 994.66, 3.36, 0.29, 4.87, 2.61),
        (2.65, 1.99, 2.65, 6.27),
    ),
    "Case 2 (belief)": (
        (2562.27, 2655.66, 1958.65, 1737.63, 1.81, 1.98, 1.66, 0.44),
        (3.88, 7.96, 1.22, 9.34),
    ),
    "Case 2 (plausibility)": (
        (2687.34, 2544.51, 374.37, 920.32, 2.05, 1.76, 1.70, 0.43),
        (4.51, 9.44, 8.52, 2.87),
    ),
}
ALGORITHMS = ("mqea", "nsga2", "nsga3", "moead", "random")
READINGS = (
    ("the text: distal masses, 20 N x 0.5 s, 3 ILQR iterations, closed loop (default)", {}),
    ("1 ILQR iteration", {"max_iter": 1}),
    ("converged ILQR", {"max_iter": 30, "tol": 1e-6}),
    ("open-loop replay of the planned torques", {"loop": "open"}),
    (
        "mid-link masses, 20 N x 0.1 s",
        {"model_kwargs": {"com_fractions": 0.5}, "push": {"force": 20.0, "duration": 0.1}},
    ),
    ("mid-link masses, 20 N x 0.5 s", {"model_kwargs": {"com_fractions": 0.5}}),
)


def make_algorithm(name: str, pop_size: int) -> Algorithm:
    """The named optimiser with ``pop_size`` solutions per generation."""
    if name == "mqea":
        if pop_size % 10:
            raise CliError(
                "MQEA makes 5 x 2 x K solutions per generation: "
                f"--pop-size must be a multiple of 10, got {pop_size}"
            )
        return MQEA(pop_size=pop_size, n_observations=pop_size // 10)
    if name == "random":
        return RandomSearch(pop_size=pop_size)
    if name == "nsga2":
        from pymoo.algorithms.moo.nsga2 import NSGA2

        return NSGA2(pop_size=pop_size)
    from pymoo.util.ref_dirs import get_reference_directions

    partitions = max(1, int((math.sqrt(8 * pop_size + 1) - 3) / 2))  # das-dennis: (p+1)(p+2)/2 <= pop_size
    ref_dirs = get_reference_directions("das-dennis", 3, n_partitions=partitions)
    if name == "nsga3":
        from pymoo.algorithms.moo.nsga3 import NSGA3

        return NSGA3(ref_dirs=ref_dirs, pop_size=pop_size)
    if name == "moead":  # pymoo's MOEAD makes one offspring per iteration; this variant a batch
        from pymoo.algorithms.moo.moead import ParallelMOEAD

        return ParallelMOEAD(ref_dirs=ref_dirs, n_neighbors=min(15, len(ref_dirs)))
    raise CliError(f"unknown algorithm {name!r}; choose from {', '.join(ALGORITHMS)}")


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


def optimise(problem: PostureProblem, args: argparse.Namespace, out: Path) -> Algorithm:
    """Run the optimiser generation by generation with a progress bar and a checkpoint."""
    from tqdm import tqdm

    budget = args.pop_size * (args.generations + 1)
    checkpoint = out / "checkpoint.pkl"
    signature = {
        k: v for k, v in vars(args).items() if k not in ("out", "resume", "quiet", "dpi", "readings", "run")
    }
    algorithm = None
    if args.resume and checkpoint.exists():
        saved = pickle.loads(checkpoint.read_bytes())
        if saved["signature"] != {**signature, "generations": saved["signature"]["generations"]}:
            raise CliError(f"{checkpoint} was made with other settings; remove it or drop --resume")
        algorithm = saved["algorithm"]
        algorithm.termination = get_termination("n_eval", budget)
    if algorithm is None:
        algorithm = make_algorithm(args.algorithm, args.pop_size)
        algorithm.setup(problem, termination=("n_eval", budget), seed=args.seed, verbose=False)
    hv = HV(ref_point=reference_point(algorithm.problem))
    with tqdm(
        total=budget,
        initial=algorithm.evaluator.n_eval,
        unit="eval",
        disable=args.quiet,
        desc=args.algorithm.upper(),
        file=sys.stderr,
    ) as bar:
        while algorithm.has_next():
            algorithm.next()
            bar.update(algorithm.evaluator.n_eval - bar.n)
            front = algorithm.opt.get("F")
            bar.set_postfix(
                gen=algorithm.n_gen - 1, front=len(front), hv=f"{hv(front) / np.prod(hv.ref_point):.4f}"
            )
            tmp = checkpoint.with_suffix(".tmp")
            tmp.write_bytes(pickle.dumps({"signature": signature, "algorithm": algorithm}))
            os.replace(tmp, checkpoint)
    return algorithm


def select(front: np.ndarray, standing: np.ndarray) -> dict[str, int]:
    """PSSA's pick for each case, among the front's standing members (all if none stand)."""
    pool = np.flatnonzero(standing) if standing.any() else np.arange(len(front))
    return {label: int(pool[PSSA(preferences=prefs, xi=xi).do(front[pool])]) for label, prefs, xi in CASES}


def selections_of(problem: PostureProblem, front_pop: Any) -> dict[str, Any]:
    """PSSA's four picks on an archive, re-simulated: their objectives, weights and trajectories."""
    front, X = front_pop.get("F"), front_pop.get("X")
    standing = front_pop.get("fell") < 0.5
    picks = select(front, standing)
    labels = list(picks)
    obj, _, traj = problem.simulate(X[[picks[label] for label in labels]])
    selections = {
        label: {
            "index": picks[label],
            "weights": X[picks[label]].tolist(),
            **obj.row(k),
            "paper": dict(zip(("f1", "f2", "f3"), PAPER_TABLE_III[label], strict=True)),
        }
        for k, label in enumerate(labels)
    }
    corr = rank_correlations(front[standing] if standing.sum() >= 3 else front)
    return {
        "front": front,
        "X": X,
        "standing": standing,
        "picks": picks,
        "traj": traj,
        "selections": selections,
        "correlations": corr,
        "checks": qualitative_checks(front, standing, picks, corr),
    }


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


def rank_correlations(front: np.ndarray) -> dict[str, float | None]:
    from scipy.stats import spearmanr

    out: dict[str, float | None] = {}
    for a, b in ((0, 1), (0, 2), (1, 2)):
        if len(front) < 3 or np.ptp(front[:, a]) == 0 or np.ptp(front[:, b]) == 0:
            out[f"f{a + 1}-f{b + 1}"] = None
        else:
            out[f"f{a + 1}-f{b + 1}"] = float(spearmanr(front[:, a], front[:, b]).statistic)
    return out


def imbalance(front: np.ndarray, i: int) -> float:
    """The worst of a solution's objectives, each scaled to [0, 1] over the front."""
    span = np.where(np.ptp(front, axis=0) > 0, np.ptp(front, axis=0), 1.0)
    return float(((front[i] - front.min(axis=0)) / span).max())


def qualitative_checks(
    front: np.ndarray, standing: np.ndarray, picks: dict[str, int], corr: dict[str, float | None]
) -> dict[str, bool]:
    """The paper's qualitative findings, tested on our front (its standing members)."""
    pool = front[standing] if standing.any() else front
    checks = {}
    for case, most in (("Case 1", 0), ("Case 2", 2)):
        plaus, belief = picks[f"{case} (plausibility)"], picks[f"{case} (belief)"]
        checks[f"{case}: the plausibility pick is the front's extreme in f{most + 1}"] = bool(
            front[plaus, most] <= pool[:, most].min() + 1e-12
        )
        checks[f"{case}: the belief pick is at least as balanced as the plausibility pick"] = bool(
            imbalance(pool, int(np.argmin(np.abs(pool - front[belief]).sum(1))))
            <= imbalance(pool, int(np.argmin(np.abs(pool - front[plaus]).sum(1)))) + 1e-12
        )
    checks["f2 and f3 correlate positively"] = bool((corr["f2-f3"] or 0) > 0)
    checks["f1 correlates negatively with f2"] = bool((corr["f1-f2"] or 0) < 0)
    checks["f1 correlates negatively with f3"] = bool((corr["f1-f3"] or 0) < 0)
    return checks


def readings_sweep(args: argparse.Namespace, samples: int = 40) -> list[dict[str, Any]]:
    """Percentiles of f1-f3 over random weights under other readings of the paper."""
    rng = np.random.default_rng(args.seed)
    base = PostureProblem()
    weights = rng.uniform(base.xl, base.xu, (samples, base.n_var))
    rows = []
    for name, kwargs in READINGS:
        problem = PostureProblem(record_history=False, **kwargs)
        obj, _, _ = problem.simulate(weights)
        ok = ~obj.fell
        row: dict[str, Any] = {"reading": name, "falls": int(obj.fell.sum()), "samples": samples}
        for key, values in (("f1", obj.f1), ("f2", obj.f2), ("f3", obj.f3)):
            row[key] = np.percentile(values[ok], [10, 50, 90]).tolist() if ok.any() else None
        rows.append(row)
    return rows


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("posture-gym", "numpy", "scipy", "pymoo", "gymnasium", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _clean(value: Any) -> Any:
    """JSON-ready: arrays to lists, NaN and inf to None."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _fmt(values: Any, digits: int = 2) -> str:
    return ", ".join(f"{v:.{digits}f}" if abs(v) >= 0.01 or v == 0 else f"{v:.2e}" for v in values)


def write_tables(out: Path, selections: dict[str, dict[str, Any]], suffix: str = "", note: str = "") -> None:
    lines = [
        f"# Table III: objectives of the selected solutions (ours beside the paper's){note}",
        "",
        "| case | f1 (deg) | f2 (N m) | f3 (s) | paper f1 | paper f2 | paper f3 | peak torque (N m) "
        "| ZMP outside foot (m) | joint past range (deg) | fell |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, s in selections.items():
        p = PAPER_TABLE_III[label]
        ours = f"{s['f1']:.2f} | {s['f2']:.2f} | {s['f3']:.2f}"
        paper = f"{p[0]:.2f} | {p[1]:.2f} | {p[2]:.2f}"
        extra = f"{s['peak_torque']:.1f} | {s['zmp_excursion']:.3f} | {s['range_excursion_deg']:.1f}"
        extra += f" | {s['fell']}"
        lines.append(f"| {label} | {ours} | {paper} | {extra} |")
    (out / f"table3{suffix}.md").write_text("\n".join(lines) + "\n")
    lines = [
        "# Table IV: weights of the selected solutions",
        "",
        "| case | Q = Qf diagonal (ours) | R diagonal (ours, x1e-6) | Q diagonal (paper) "
        "| R diagonal (paper, x1e-6) |",
        "|---|---|---|---|---|",
    ]
    for label, s in selections.items():
        w = np.asarray(s["weights"])
        pq, pr = PAPER_TABLE_IV[label]
        lines.append(f"| {label} | {_fmt(w[:8])} | {_fmt(w[8:] * 1e6)} | {_fmt(pq)} | {_fmt(pr)} |")
    (out / f"table4{suffix}.md").write_text("\n".join(lines) + "\n")


def write_readings(out: Path, rows: list[dict[str, Any]]) -> None:
    lines = [
        "# Readings of the paper's open details against Table III",
        "",
        "Random weight vectors within the paper's bounds; 10th / 50th / 90th percentiles of the "
        "controllers that stand. Table III spans f1 2.76-4.30 deg, f2 189-398 N m, f3 1.06-2.59 s.",
        "",
        "| reading | falls | f1 (deg) | f2 (N m) | f3 (s) |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        cells = ["-" if r[k] is None else " / ".join(f"{v:.2f}" for v in r[k]) for k in ("f1", "f2", "f3")]
        lines.append(f"| {r['reading']} | {r['falls']}/{r['samples']} | " + " | ".join(cells) + " |")
    (out / "readings.md").write_text("\n".join(lines) + "\n")


def write_figures(
    out: Path,
    problem: PostureProblem,
    front: np.ndarray,
    others: np.ndarray,
    picks: dict[str, int],
    traj: Any,
    dpi: int,
    animations: bool,
) -> list[Path]:
    labels = list(picks)
    states = {label: traj.x[k] for k, label in enumerate(labels)}
    torques = {label: traj.u[k] for k, label in enumerate(labels)}
    zmp = traj.zmp(problem.model)
    written = []
    fig = front_planes(front, picks, others=others, dpi=dpi)
    fig.savefig(out / "fig2_front.png")
    fig = snapshot_strips(problem.model, states, problem.dt, every=0.2, until=3.0, dpi=dpi)
    fig.savefig(out / "fig3_snapshots.png")
    fig = trajectories(
        states,
        torques,
        problem.dt,
        zmp={label: zmp[k] for k, label in enumerate(labels)},
        foot=(problem.model.foot_heel, problem.model.foot_toe),
        dpi=dpi,
        target_q=problem.model.upright_q,
    )
    fig.savefig(out / "trajectories.png")
    written += [out / "fig2_front.png", out / "fig3_snapshots.png", out / "trajectories.png"]
    if animations:
        size = max(64, 3 * dpi)
        renderer = StickFigure(problem.model, size, size)
        stride = 4  # 25 frames per second at dt = 0.01
        for k, label in enumerate(labels):
            name = label.lower().replace(" ", "_").replace("(", "").replace(")", "")
            frames = [
                renderer.rgb(
                    traj.x[k, i, : problem.model.n],
                    i * problem.dt,
                    0.0,
                    float(zmp[k, min(i, zmp.shape[1] - 1)]),
                )
                for i in range(0, min(traj.x.shape[1], round(3.0 / problem.dt) + 1), stride)
            ]
            written.append(save_gif(frames, out / f"anim_{name}.gif", fps=1.0 / (stride * problem.dt)))
    return written


def cmd_reproduce(args: argparse.Namespace) -> int:
    out = output_dir(args.out)
    started = time.perf_counter()
    readings = alternative = None
    if args.readings:  # independent of the optimisation: run them on the other core meanwhile
        pool = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"))
        readings = pool.submit(readings_sweep, argparse.Namespace(seed=args.seed))
        alternative = pool.submit(
            one_iteration_reading, argparse.Namespace(**{k: v for k, v in vars(args).items() if k != "run"})
        )
        pool.shutdown(wait=False)
    problem = problem_from_args(args)
    if problem.fell_during_push:
        print(
            "warning: the push topples the robot before control starts; every controller will fall",
            file=sys.stderr,
        )
    algorithm = optimise(problem, args, out)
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
    write_tables(out, selections)
    written = write_figures(
        out, problem, front, all_F, picks, traj, args.dpi, animations=not args.no_animations
    )
    rows = readings.result() if readings is not None else []
    if rows:
        write_readings(out, rows)
    one_iteration = alternative.result() if alternative is not None else None
    if one_iteration:
        write_tables(out, one_iteration["selections"], "_one_iteration", " - reading: 1 ILQR iteration")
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
    }
    (out / "run.json").write_text(json.dumps(_clean(record), indent=1, sort_keys=True) + "\n")
    total = time.perf_counter() - started
    print((out / "table3.md").read_text())
    print(
        "rank correlations over the front (Spearman):",
        ", ".join(f"{k} {'-' if v is None else f'{v:+.2f}'}" for k, v in corr.items()),
    )
    for name, ok in checks.items():
        print(f"  [{'x' if ok else ' '}] {name}")
    print(f"\n{algorithm.evaluator.n_eval} evaluations in {opt_seconds:.1f} s; all outputs in {total:.1f} s:")
    tables = [out / "table3.md", out / "table4.md"]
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
    p.add_argument("--push-force", type=float, default=20.0, help="N at the shoulder")
    p.add_argument("--push-duration", type=positive(float, "--push-duration", allow_zero=True), default=0.5)
    p.add_argument(
        "--com-fraction",
        type=positive(float, "--com-fraction"),
        default=1.0,
        help="where the point masses sit along the links (1 = distal ends)",
    )
    p.add_argument("--resume", action="store_true", help="continue from --out/checkpoint.pkl")
    p.add_argument(
        "--no-readings",
        dest="readings",
        action="store_false",
        help="skip the table of other readings of the paper",
    )
    p.add_argument("--no-animations", action="store_true")
    p.add_argument("--dpi", type=positive(int, "--dpi"), default=110)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=cmd_reproduce)
