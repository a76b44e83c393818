"""``posture-gym robustness RUN.json``: the selected controllers of a run on a scenario set.

Every PSSA-selected ILQR controller of every experiment of a run record (paper-faithful,
feasible, robust: whatever the run has), and any trained agents (``--models``), is
replayed on every scenario of a set (:mod:`posture_gym.scenarios`; default the ten
held-out pushes), closed loop and open loop (agents: closed), in the chain model and,
where asked, in the MuJoCo twin. Noisy scenarios are repeated over ``--trials`` seeds.
Reported per controller, loop and simulator: the success rate (scenarios stood), and the
median and range of f1, f2 and f3 over the scenarios it stood. Writes
``robustness.md``, ``robustness.json`` and ``robustness.png``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym.cli.checkpoint import atomic_write
from posture_gym.cli.common import CliError, dpi_type, output_dir, positive
from posture_gym.cli.rl import load_agents
from posture_gym.figures import new_figure
from posture_gym.runs import RunRecord
from posture_gym.scenarios import SCENARIO_SETS, ScenarioSet

SKIPPED_EXPERIMENTS = ("one_iteration",)
"""Readings of the paper, not controllers anyone would deploy."""


def trials_of(scenarios: ScenarioSet, trials: int) -> ScenarioSet:
    """Each noisy scenario repeated with seeds ``seed .. seed + trials - 1``."""
    out = []
    for sc in scenarios.scenarios:
        if sc.noisy and trials > 1:
            out += [
                replace(sc, seed=sc.seed + t, name=f"{sc.name} (seed {sc.seed + t})") for t in range(trials)
            ]
        else:
            out.append(sc)
    return ScenarioSet(tuple(out), scenarios.aggregate)


def score_run(
    run: RunRecord, scenarios: ScenarioSet, loops: list[str], simulators: list[str]
) -> list[dict[str, Any]]:
    """One row per (experiment, controller, loop, simulator): success and objective spread."""
    rows = []
    for exp in run.experiments():
        if exp in SKIPPED_EXPERIMENTS:
            continue
        weights = run.weights(exp)
        names, W = list(weights), np.stack(list(weights.values()))
        for simulator in simulators:
            for loop in loops:
                problem = run.problem(exp, scenarios=scenarios, loop=loop, simulator=simulator)
                objectives, _, _ = problem.simulate_scenarios(W)
                fell = np.stack([o.fell for o in objectives], axis=1)  # (P, S)
                F = np.stack([o.F for o in objectives], axis=1)  # (P, S, 3)
                rows += [
                    _row(exp, name, loop, simulator, scenarios, F[i], ~fell[i])
                    for i, name in enumerate(names)
                ]
    return rows


def _row(
    experiment: str,
    controller: str,
    loop: str,
    simulator: str,
    scenarios: ScenarioSet,
    F: np.ndarray,
    stood: np.ndarray,
) -> dict[str, Any]:
    """One report row: scenarios stood and fallen on, and the median, min and max of each
    objective (``F`` (S, 3)) over the scenarios stood (None if none)."""
    row: dict[str, Any] = {
        "experiment": experiment,
        "controller": controller,
        "loop": loop,
        "simulator": simulator,
        "stood": int(stood.sum()),
        "scenarios": int(stood.size),
        "fell_on": [scenarios.scenarios[s].name for s in np.flatnonzero(~stood)],
    }
    for j, key in enumerate(("f1", "f2", "f3")):
        v = F[stood, j]
        row[key] = [float(np.median(v)), float(v.min()), float(v.max())] if v.size else None
    return row


def score_agents(
    agents: dict[str, Any], run: RunRecord, scenarios: ScenarioSet, simulators: list[str]
) -> list[dict[str, Any]]:
    """One row per (agent, simulator): trained RL agents (closed loop by nature) on the set,
    in the run's paper experiment (robot, time step, substeps, f3 tolerance)."""
    from posture_gym.scoring import score_scenarios

    paper = run.problem("paper")
    rows = []
    for name, agent in agents.items():
        for simulator in simulators:
            objectives, _ = score_scenarios(
                agent,
                scenarios,
                paper.model,
                steps=paper.horizon,
                tolerance_deg=paper.tolerance_deg,
                dt=paper.dt,
                substeps=paper.substeps,
                simulator=simulator,
            )
            rows.append(_row("rl", name, "closed", simulator, scenarios, objectives.F, ~objectives.fell))
    return rows


def _cell(spread: list[float] | None, digits: int) -> str:
    if spread is None:
        return "-"
    med, lo, hi = spread
    return f"{med:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def write_report(
    out: Path, rows: list[dict[str, Any]], set_name: str, scenarios: ScenarioSet, dpi: int
) -> None:
    lines = [
        f"# Robustness of the selected controllers: scenario set {set_name!r} ({len(scenarios)} scenarios)",
        "",
        "Success: scenarios stood. f1 (deg), f2 (N m), f3 (s): median [min, max] over the "
        "scenarios stood. Scenarios: " + "; ".join(s.name for s in scenarios.scenarios) + ".",
        "",
        "| experiment | controller | simulator | loop | success | f1 | f2 | f3 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['experiment']} | {r['controller']} | {r['simulator']} | {r['loop']} | "
            f"{r['stood']}/{r['scenarios']} | {_cell(r['f1'], 3)} | {_cell(r['f2'], 1)} | "
            f"{_cell(r['f3'], 2)} |"
        )
    atomic_write(out / "robustness.md", ("\n".join(lines) + "\n").encode())
    record = {"scenario_set": set_name, "scenarios": scenarios.to_dict(), "rows": rows}
    atomic_write(out / "robustness.json", (json.dumps(record, indent=1) + "\n").encode())
    fig = new_figure(8, 0.35 * len(rows) + 1.2, dpi=dpi)
    ax = fig.add_subplot()
    labels = [f"{r['experiment']} {r['controller']} ({r['simulator']}, {r['loop']})" for r in rows]
    rate = [r["stood"] / r["scenarios"] for r in rows]
    colours = ["0.3" if r["loop"] == "closed" else "0.7" for r in rows]
    ax.barh(np.arange(len(rows)), rate, color=colours)
    ax.set_yticks(np.arange(len(rows)), labels, fontsize=6)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel(f"success rate on {set_name!r} (dark: closed loop, light: open loop)")
    fig.tight_layout()
    fig.savefig(out / "robustness.png")


def cmd_robustness(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    path = Path(args.record)
    if not path.is_file():
        raise CliError(f"no run record at {path}: run posture-gym reproduce first")
    try:
        scenarios = trials_of(ScenarioSet.parse(args.scenarios), args.trials)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    simulators = args.simulators
    if "mujoco" in simulators and any(s.noisy or s.torque_delay for s in scenarios.scenarios):
        raise CliError(f"scenario set {args.scenarios!r} has noise or delays, which only the model simulates")
    agents = load_agents(args.models)
    out = output_dir(args.out)
    try:
        run = RunRecord.load(path)
        rows = score_agents(agents, run, scenarios, simulators) + score_run(
            run, scenarios, args.loops, simulators
        )
    except ValueError as exc:
        raise CliError(str(exc)) from None
    write_report(out, rows, args.scenarios, scenarios, args.dpi)
    print((out / "robustness.md").read_text())
    print(
        f"{len(rows)} rows in {time.perf_counter() - started:.1f} s; wrote {out / 'robustness.md'}, "
        f"{out / 'robustness.json'}, {out / 'robustness.png'}"
    )
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser("robustness", help="score a run's selected controllers on a scenario set")
    p.add_argument("record", metavar="RUN.json", help="a run record (run.json of posture-gym reproduce)")
    p.add_argument(
        "--scenarios", default="held-out", help=f"a named set ({', '.join(SCENARIO_SETS)}); default held-out"
    )
    p.add_argument("--loops", nargs="+", choices=("closed", "open"), default=["closed", "open"])
    p.add_argument("--simulators", nargs="+", choices=("model", "mujoco"), default=["model"])
    p.add_argument(
        "--models",
        nargs="*",
        default=[],
        help="trained agents (ppo*.zip, sac*.zip of posture-gym train-rl) scored beside the controllers",
    )
    p.add_argument("--trials", type=positive(int, "--trials"), default=1, help="seeds of each noisy scenario")
    p.add_argument("--out", default="out/robustness", help="output directory (default: out/robustness)")
    p.add_argument("--dpi", type=dpi_type(), default=110)
    p.set_defaults(run=cmd_robustness)
