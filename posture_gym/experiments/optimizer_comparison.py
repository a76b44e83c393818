"""MQEA against other pymoo algorithms on PostureProblem (``posture-gym compare-optimizers``).

Every algorithm runs from the same seeds to the largest budget (its archive at each
smaller budget is a prefix of the same run: none of them looks at its termination).
Quality is measured in objectives normalised by the ideal and nadir of the union
front (all final fronts, standing solutions only): hypervolume against the
reference point 1.1 in every objective, and IGD+ against the union front. The table
gives median, interquartile range and a Wilcoxon rank-sum p-value against the first
algorithm named (MQEA by default);
figures show hypervolume against evaluations and every final front in the three
planes. Every run is one Dask task (a local cluster, or ``--scheduler``); each finished
run is kept in ``runs/`` of the output folder (written atomically), and a resumed
comparison reuses them after an interruption.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymoo.indicators.hv import HV
from pymoo.indicators.igd_plus import IGDPlus
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from posture_gym._checks import choice, integer, is_integer
from posture_gym.cluster.tasks import run_tasks
from posture_gym.experiments.algorithms import ALGORITHMS, make_algorithm
from posture_gym.experiments.checkpoint import Checkpoint, load_kept, refuse_fresh_start, remove
from posture_gym.experiments.execution import Execution
from posture_gym.experiments.figures import COLORS, OBJECTIVE_LABELS, new_figure
from posture_gym.experiments.outputs import listed, output_set, save_figure, write_json, write_text
from posture_gym.tuning.problem import PostureProblem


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


def normalizer(fronts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ideal, nadir and the non-dominated union of the given fronts."""
    union = np.vstack([f for f in fronts if len(f)])
    union = union[NonDominatedSorting().do(union, only_non_dominated_front=True)]
    ideal, nadir = union.min(axis=0), union.max(axis=0)
    return ideal, np.where(nadir > ideal, nadir, ideal + 1.0), union


def summarize(values: list[float]) -> tuple[float, float, float]:
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return float(med), float(q1), float(q3)


@dataclass(frozen=True)
class ComparisonConfig:
    """A comparison: ``algorithms`` (names of
    :data:`~posture_gym.experiments.algorithms.ALGORITHMS`; the first is the reference of
    the p-values), ``seeds`` runs each, scored at every budget of ``budgets`` (evaluations),
    ``pop_size`` solutions per generation."""

    algorithms: tuple[str, ...] = ALGORITHMS
    budgets: tuple[int, ...] = (550, 2500)
    seeds: int = 5
    pop_size: int = 50

    def __post_init__(self) -> None:
        algorithms = tuple(
            dict.fromkeys(choice("algorithm", a, ALGORITHMS) for a in listed("algorithms", self.algorithms))
        )
        object.__setattr__(self, "algorithms", algorithms)
        if not self.algorithms:
            raise ValueError("a comparison needs at least one algorithm")
        given = (self.budgets,) if is_integer(self.budgets) else listed("budgets", self.budgets)
        budgets = tuple(sorted({integer("budget", b, minimum=1) for b in given}))
        if not budgets:
            raise ValueError("a comparison needs at least one budget")
        object.__setattr__(self, "budgets", budgets)
        integer("seeds", self.seeds, minimum=1)
        integer("pop_size", self.pop_size, minimum=1)
        if budgets[0] < self.pop_size:
            raise ValueError(
                f"a budget of {budgets[0]} evaluations is smaller than one population ({self.pop_size})"
            )
        for b in budgets:  # the archives are taken after whole generations: 25 would be 20's row
            if b % self.pop_size:
                low = b - b % self.pop_size
                raise ValueError(
                    f"a budget of {b} evaluations is not a whole number of generations of {self.pop_size}: "
                    f"use {low} or {low + self.pop_size}"
                )
        for name in self.algorithms:
            make_algorithm(name, self.pop_size)  # bad combinations fail now, not in a worker

    @property
    def jobs(self) -> list[tuple[str, int]]:
        return [(name, seed) for name in self.algorithms for seed in range(self.seeds)]


def unfinished_run(result: dict[str, Any]) -> str | None:
    """What a kept run lacks of one :func:`run_job` returns, or None."""
    history = result.get("history")
    if not isinstance(history, list) or not history:
        return "holds no finished run (its 'history' of archives is missing or empty)"
    return None


def kept_run(config: ComparisonConfig, out: Path, name: str, seed: int) -> Checkpoint:
    """Where the finished run of ``name`` from ``seed`` is kept."""
    budget = config.budgets[-1]
    signature = {"algorithm": name, "seed": seed, "pop_size": config.pop_size, "budget": budget}
    file = f"{name}-seed{seed}-pop{config.pop_size}-evals{budget}.pkl"
    return Checkpoint(out / "runs" / file, signature)


def gather_runs(config: ComparisonConfig, execution: Execution) -> list[dict[str, Any]]:
    """Every job's run: the kept ones (with ``resume``), the others computed on a cluster
    (each kept the moment it is gathered)."""
    out = execution.folder()
    (out / "runs").mkdir(exist_ok=True)
    runs: dict[tuple[str, int], dict[str, Any]] = {}
    stale: list[Path] = []
    if execution.resume:  # finished runs of an interrupted comparison are kept, not repeated
        kept = {job: kept_run(config, out, *job) for job in config.jobs}
        runs = load_kept(kept, kind=dict, check=unfinished_run)
    else:
        stale = refuse_fresh_start([kept_run(config, out, *job).path for job in config.jobs], execution.force)
    tasks = {
        f"{name}/seed{seed}": (run_job, name, seed, config.budgets[-1], config.pop_size)
        for name, seed in config.jobs
        if (name, seed) not in runs
    }
    if tasks:
        with execution.client() as client:
            remove(stale)  # only now: an unreachable cluster loses nothing
            for _, result in run_tasks(client, tasks, "runs", quiet=execution.quiet):
                job = (result["algorithm"], result["seed"])
                kept_run(config, out, *job).save(result)
                runs[job] = result
    return [runs[job] for job in config.jobs]


def indicator_table(
    config: ComparisonConfig, runs: list[dict[str, Any]], scale: Any, union: np.ndarray
) -> dict[int, dict[str, dict[str, list[float]]]]:
    """Hypervolume (against 1.1 per normalized objective) and IGD+ (against the union
    front) of every run's archive at every budget: ``{budget: {algorithm: {"hv", "igd+"}}}``."""
    hv, igd = HV(ref_point=np.full(3, 1.1)), IGDPlus(scale(union))
    table: dict[int, dict[str, dict[str, list[float]]]] = {}
    for budget in config.budgets:
        table[budget] = {}
        for r in runs:
            F = archive_at(r["history"], budget)
            cell = table[budget].setdefault(r["algorithm"], {"hv": [], "igd+": []})
            cell["hv"].append(float(hv(scale(F))) if len(F) else 0.0)
            cell["igd+"].append(float(igd(scale(F))) if len(F) else float("inf"))
    return table


def table_lines(
    config: ComparisonConfig, table: dict[int, dict[str, dict[str, list[float]]]], ideal: Any, nadir: Any
) -> list[str]:
    """``optimizers.md``: median [IQR] and the Wilcoxon p-value against the first algorithm."""
    reference = config.algorithms[0]
    lines = [
        "# Optimisers on PostureProblem",
        "",
        f"{config.seeds} seeds each; objectives normalised by the union front's "
        f"ideal {ideal.round(4).tolist()} "
        f"and nadir {nadir.round(4).tolist()}; hypervolume against 1.1 per objective (higher is better), "
        "IGD+ against the union front (lower is better); median [IQR]; "
        f"p: Wilcoxon rank-sum against {reference} (the first algorithm named).",
        "",
        "| evaluations | algorithm | hypervolume | p | IGD+ | p |",
        "|---|---|---|---|---|---|",
    ]
    from scipy.stats import ranksums  # here: scipy.stats takes 0.4 s to import, on every command

    for budget in config.budgets:
        ref = table[budget].get(reference)
        for name, cell in table[budget].items():
            row = [f"| {budget} | {name} "]
            for key in ("hv", "igd+"):
                med, lo, hi = summarize(cell[key])
                p = "-" if name == reference or ref is None else f"{ranksums(cell[key], ref[key]).pvalue:.3f}"
                row.append(f"| {med:.4f} [{lo:.4f}, {hi:.4f}] | {p} ")
            lines.append("".join(row) + "|")
    return lines


def compare_optimizers(config: ComparisonConfig, execution: Execution) -> list[Path]:
    """Run (or reuse) every job, score the archives and write ``optimizers.md``,
    ``hv_curves.png``, ``fronts.png`` and ``optimizers.json``; returns their paths."""
    runs = gather_runs(config, execution)
    out, last = execution.out, config.budgets[-1]
    ideal, nadir, union = normalizer([archive_at(r["history"], last) for r in runs])
    scale = lambda F: (F - ideal) / (nadir - ideal)  # noqa: E731
    table = indicator_table(config, runs, scale, union)
    record = {
        "budgets": list(config.budgets),
        "seeds": config.seeds,
        "pop_size": config.pop_size,
        "ideal": ideal.tolist(),
        "nadir": nadir.tolist(),
        "table": {str(b): t for b, t in table.items()},
        "fronts": {f"{r['algorithm']}/{r['seed']}": archive_at(r["history"], last).tolist() for r in runs},
    }
    with output_set():  # the table, figures and record replace the earlier ones together
        write_text(out / "optimizers.md", "\n".join(table_lines(config, table, ideal, nadir)) + "\n")
        _curves(out, runs, scale, HV(ref_point=np.full(3, 1.1)))
        _fronts(out, runs, last)
        write_json(out / "optimizers.json", record)
    return [out / n for n in ("optimizers.md", "hv_curves.png", "fronts.png", "optimizers.json")]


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
    save_figure(fig, out / "hv_curves.png")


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
    save_figure(fig, out / "fronts.png")
