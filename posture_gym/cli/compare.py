"""``posture-gym compare-optimizers``: MQEA against other pymoo algorithms on PostureProblem.

Every algorithm runs from the same seeds to the largest budget (its archive at each
smaller budget is a prefix of the same run: none of them looks at its termination).
Quality is measured in objectives normalised by the ideal and nadir of the union
front (all final fronts, standing solutions only): hypervolume against the
reference point 1.1 in every objective, and IGD+ against the union front. The table
gives median, interquartile range and a Wilcoxon rank-sum p-value against the first
algorithm named (MQEA by default);
figures show hypervolume against evaluations and every final front in the three
planes. Every run is one Dask task (a local cluster, or ``--scheduler``); each finished
run is kept in ``--out/runs`` (written atomically), and ``--resume`` reuses them after an
interruption.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.indicators.hv import HV
from pymoo.indicators.igd_plus import IGDPlus
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from posture_gym.cli.algorithms import ALGORITHMS, make_algorithm
from posture_gym.cli.checkpoint import Checkpoint, refuse_fresh_start
from posture_gym.cli.common import CliError, add_cluster_arguments, cluster_from_args, output_dir, positive
from posture_gym.cluster import run_tasks
from posture_gym.figures import COLORS, OBJECTIVE_LABELS, new_figure
from posture_gym.problem import PostureProblem


def run_job(name: str, seed: int, budget: int, pop_size: int) -> dict[str, Any]:
    """One optimiser run; the archive (F, standing) after every generation."""
    problem = PostureProblem(record_history=False)
    algorithm = make_algorithm(name, pop_size)
    algorithm.setup(problem, termination=("n_eval", budget), seed=seed, verbose=False)
    history = []
    while algorithm.has_next():
        algorithm.next()
        opt = algorithm.opt
        history.append((int(algorithm.evaluator.n_eval), opt.get("F").copy(), opt.get("fell") == 0))
    return {"algorithm": name, "seed": seed, "history": history}


def archive_at(history: list[tuple[int, np.ndarray, np.ndarray]], budget: int) -> np.ndarray:
    """The standing members of the archive once ``budget`` evaluations were spent."""
    _, F, standing = [h for h in history if h[0] <= budget][-1]
    return F[standing]


def normaliser(fronts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ideal, nadir and the non-dominated union of the given fronts."""
    union = np.vstack([f for f in fronts if len(f)])
    union = union[NonDominatedSorting().do(union, only_non_dominated_front=True)]
    ideal, nadir = union.min(axis=0), union.max(axis=0)
    return ideal, np.where(nadir > ideal, nadir, ideal + 1.0), union


def summarise(values: list[float]) -> tuple[float, float, float]:
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return float(med), float(q1), float(q3)


def cmd_compare_optimizers(args: argparse.Namespace) -> int:
    out = output_dir(args.out)
    budgets = sorted(set(args.budgets))
    if budgets[0] < args.pop_size:
        raise CliError(
            f"a budget of {budgets[0]} evaluations is smaller than one population ({args.pop_size})"
        )
    for name in args.algorithms:
        make_algorithm(name, args.pop_size)  # bad combinations fail now, not in a worker
    jobs = [(name, seed) for name in args.algorithms for seed in range(args.seeds)]
    done_dir = out / "runs"
    done_dir.mkdir(exist_ok=True)

    def kept(name: str, seed: int) -> Checkpoint:
        signature = {"algorithm": name, "seed": seed, "pop_size": args.pop_size, "budget": budgets[-1]}
        file = f"{name}-seed{seed}-pop{args.pop_size}-evals{budgets[-1]}.pkl"
        return Checkpoint(done_dir / file, signature)

    runs_by_job: dict[tuple[str, int], dict[str, Any]] = {}
    if args.resume:  # finished runs of an interrupted comparison are kept, not repeated
        for job in jobs:
            if kept(*job).path.exists():
                runs_by_job[job] = kept(*job).load(kind=dict)
    else:
        refuse_fresh_start([kept(*job).path for job in jobs], args.force)
    tasks = {
        f"{name}/seed{seed}": (run_job, name, seed, budgets[-1], args.pop_size)
        for name, seed in jobs
        if (name, seed) not in runs_by_job
    }
    if tasks:
        with cluster_from_args(args) as client:
            for _, result in run_tasks(client, tasks, "runs", quiet=args.quiet):
                job = (result["algorithm"], result["seed"])
                kept(*job).save(result)
                runs_by_job[job] = result
    runs = [runs_by_job[job] for job in jobs]
    finals = [archive_at(r["history"], budgets[-1]) for r in runs]
    ideal, nadir, union = normaliser(finals)
    scale = lambda F: (F - ideal) / (nadir - ideal)  # noqa: E731
    hv = HV(ref_point=np.full(3, 1.1))
    igd = IGDPlus(scale(union))
    table: dict[int, dict[str, dict[str, list[float]]]] = {}
    for budget in budgets:
        table[budget] = {}
        for r in runs:
            F = archive_at(r["history"], budget)
            cell = table[budget].setdefault(r["algorithm"], {"hv": [], "igd+": []})
            cell["hv"].append(float(hv(scale(F))) if len(F) else 0.0)
            cell["igd+"].append(float(igd(scale(F))) if len(F) else float("inf"))
    lines = [
        "# Optimisers on PostureProblem",
        "",
        f"{args.seeds} seeds each; objectives normalised by the union front's "
        f"ideal {ideal.round(4).tolist()} "
        f"and nadir {nadir.round(4).tolist()}; hypervolume against 1.1 per objective (higher is better), "
        "IGD+ against the union front (lower is better); median [IQR]; "
        f"p: Wilcoxon rank-sum against {args.algorithms[0]} (the first algorithm named).",
        "",
        "| evaluations | algorithm | hypervolume | p | IGD+ | p |",
        "|---|---|---|---|---|---|",
    ]
    from scipy.stats import ranksums  # here: scipy.stats takes half a second to import

    for budget in budgets:
        reference = args.algorithms[0]
        ref = table[budget].get(reference)
        for name, cell in table[budget].items():
            row = [f"| {budget} | {name} "]
            for key in ("hv", "igd+"):
                med, lo, hi = summarise(cell[key])
                p = "-" if name == reference or ref is None else f"{ranksums(cell[key], ref[key]).pvalue:.3f}"
                row.append(f"| {med:.4f} [{lo:.4f}, {hi:.4f}] | {p} ")
            lines.append("".join(row) + "|")
    (out / "optimizers.md").write_text("\n".join(lines) + "\n")
    _curves(out, runs, scale, hv)
    _fronts(out, runs, budgets[-1])
    record = {
        "budgets": budgets,
        "seeds": args.seeds,
        "pop_size": args.pop_size,
        "ideal": ideal.tolist(),
        "nadir": nadir.tolist(),
        "table": {str(b): t for b, t in table.items()},
        "fronts": {
            f"{r['algorithm']}/{r['seed']}": archive_at(r["history"], budgets[-1]).tolist() for r in runs
        },
    }
    (out / "optimizers.json").write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    print((out / "optimizers.md").read_text())
    written = [out / n for n in ("optimizers.md", "hv_curves.png", "fronts.png", "optimizers.json")]
    print("wrote " + ", ".join(map(str, written)))
    return 0


def _curves(out: Path, runs: list[dict[str, Any]], scale: Any, hv: HV) -> None:
    fig = new_figure(6, 4)
    ax = fig.add_subplot()
    names = list(dict.fromkeys(r["algorithm"] for r in runs))
    for k, name in enumerate(names):
        series = [r["history"] for r in runs if r["algorithm"] == name]
        evals = np.array([h[0] for h in series[0]])
        values = np.array([[hv(scale(F[s])) if s.any() else 0.0 for _, F, s in hist] for hist in series])
        ax.plot(evals, np.median(values, axis=0), color=COLORS[k % 6], label=name)
        ax.fill_between(evals, values.min(axis=0), values.max(axis=0), color=COLORS[k % 6], alpha=0.15)
    ax.set_xlabel("evaluations")
    ax.set_ylabel("normalised hypervolume (median, min-max)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "hv_curves.png")


def _fronts(out: Path, runs: list[dict[str, Any]], budget: int) -> None:
    fig = new_figure(12, 3.6)
    names = list(dict.fromkeys(r["algorithm"] for r in runs))
    for j, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
        ax = fig.add_subplot(1, 3, j + 1)
        for k, name in enumerate(names):
            F = np.vstack([archive_at(r["history"], budget) for r in runs if r["algorithm"] == name])
            ax.scatter(F[:, a], F[:, b], s=8, color=COLORS[k % 6], alpha=0.6, label=name)
        ax.set_xlabel(OBJECTIVE_LABELS[a], fontsize=8)
        ax.set_ylabel(OBJECTIVE_LABELS[b], fontsize=8)
        ax.tick_params(labelsize=7)
    fig.axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fronts.png")


def add_parser(sub: Any) -> None:
    p = sub.add_parser("compare-optimizers", help="MQEA against NSGA-II, NSGA-III, MOEA/D and random search")
    p.add_argument("--out", default="out/compare-optimizers")
    p.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=list(ALGORITHMS))
    p.add_argument(
        "--budgets",
        nargs="+",
        type=positive(int, "--budgets"),
        default=[550, 2500],
        help="evaluation budgets (default: the paper's 550 and 2500)",
    )
    p.add_argument("--seeds", type=positive(int, "--seeds"), default=5)
    p.add_argument("--pop-size", type=positive(int, "--pop-size"), default=50)
    p.add_argument("--resume", action="store_true", help="reuse the finished runs kept in --out/runs")
    p.add_argument("--force", action="store_true", help="start afresh over the runs kept in --out/runs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_cluster_arguments(p)
    p.set_defaults(run=cmd_compare_optimizers)
