"""The selected controllers of a run on a scenario set (``posture-gym robustness RUN.json``).

Every PSSA-selected ILQR controller of every experiment of a run record (paper-faithful,
feasible, robust: whatever the run has), and any trained agents (``--models``), is
replayed on every scenario of a set (:mod:`posture_gym.tuning.scenarios`; default the ten
held-out pushes), closed loop and open loop (agents: closed), in the chain model and,
where asked, in the MuJoCo twin. Noisy scenarios are repeated over ``--trials`` seeds.
Reported per controller, loop and simulator: the success rate (scenarios stood), and the
median and range of f1, f2 and f3 over the scenarios it stood. Writes
``robustness.md``, ``robustness.json`` and ``robustness.png``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym._checks import choice, distinct, integer, same_file
from posture_gym.control.mpc import MPCPolicy
from posture_gym.control.policy import LOOPS
from posture_gym.experiments.controller_comparison import SKIPPED_EXPERIMENTS, load_agents
from posture_gym.experiments.figures import check_dpi, new_figure
from posture_gym.experiments.folders import output_dir
from posture_gym.experiments.html_report import write_index
from posture_gym.experiments.outputs import (
    listed,
    output_set,
    save_figure,
    write_json,
    write_text,
)
from posture_gym.push import check_push_mode
from posture_gym.tuning.problem import SIMULATORS
from posture_gym.tuning.runs import RunRecord, load_mpc_policy
from posture_gym.tuning.scenarios import ScenarioSet
from posture_gym.tuning.scoring import score_scenarios


def trials_of(scenarios: ScenarioSet, trials: int) -> ScenarioSet:
    """Each noisy scenario repeated with seeds ``seed`` to ``seed + trials - 1``."""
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
    run: RunRecord,
    scenarios: ScenarioSet,
    loops: list[str],
    simulators: list[str],
    push_modes: list[str] = ["unactuated"],  # noqa: B006 (read only)
) -> list[dict[str, Any]]:
    """One row per (experiment, controller, loop, simulator, push mode): success and
    objective spread of the run's one-shot ILQR picks."""
    rows = []
    for exp in run.experiments():
        if exp in SKIPPED_EXPERIMENTS:
            continue
        weights = run.weights(exp)
        names, W = list(weights), np.stack(list(weights.values()))
        for push_mode in push_modes:
            for simulator in simulators:
                for loop in loops:
                    problem = run.problem(
                        exp, scenarios=scenarios, loop=loop, simulator=simulator, push_mode=push_mode
                    )
                    objectives, _, _ = problem.simulate_scenarios(W)
                    fell = np.stack([o.fell for o in objectives], axis=1)  # (P, S)
                    F = np.stack([o.F for o in objectives], axis=1)  # (P, S, 3)
                    rows += [
                        _row(exp, name, loop, simulator, scenarios, F[i], ~fell[i], push_mode)
                        for i, name in enumerate(names)
                    ]
    return rows


def mpc_controllers(run: RunRecord, experiments: list[str]) -> dict[tuple[str, str], Any]:
    """Receding-horizon controllers to score, by (experiment label, name): ``"default"`` is
    ``MPCPolicy()`` on the run's robot; an experiment of the run gives its picks' weights
    replanning (:func:`~posture_gym.tuning.runs.load_mpc_policy`)."""
    out: dict[tuple[str, str], Any] = {}
    paper = run.problem("paper")
    for exp in experiments:
        if exp == "default":
            out[("mpc", "MPCPolicy()")] = MPCPolicy(model=paper.model, dt=paper.dt)
            continue
        if exp not in run.experiments():
            raise ValueError(
                f"{run.source}: no experiment {exp!r} to replan with; it has {sorted(run.experiments())} "
                "(or 'default' for MPCPolicy())"
            )
        for name in run.weights(exp):
            out[(f"{exp} (MPC)", name)] = load_mpc_policy(run, name, exp)
    return out


def _row(
    experiment: str,
    controller: str,
    loop: str,
    simulator: str,
    scenarios: ScenarioSet,
    F: np.ndarray,
    stood: np.ndarray,
    push_mode: str = "unactuated",
) -> dict[str, Any]:
    """One report row: scenarios stood and fallen on, and the median, min and max of each
    objective (``F`` (S, 3)) over the scenarios stood (None if none)."""
    row: dict[str, Any] = {
        "experiment": experiment,
        "controller": controller,
        "loop": loop,
        "simulator": simulator,
        "push_mode": push_mode,
        "stood": int(stood.sum()),
        "scenarios": int(stood.size),
        "fell_on": [scenarios.scenarios[s].name for s in np.flatnonzero(~stood)],
    }
    for j, key in enumerate(("f1", "f2", "f3")):
        v = F[stood, j]
        row[key] = [float(np.median(v)), float(v.min()), float(v.max())] if v.size else None
    return row


def score_agents(
    agents: dict[Any, Any],
    run: RunRecord,
    scenarios: ScenarioSet,
    simulators: list[str],
    push_modes: list[str] = ["unactuated"],  # noqa: B006 (read only)
) -> list[dict[str, Any]]:
    """One row per (agent, simulator, push mode): controllers with SB3's ``predict`` (trained
    RL agents, MPC controllers; closed loop by nature) on the set, in the run's paper
    experiment (robot, time step, substeps, f3 tolerance). A key ``(experiment, name)``
    labels its rows so; a plain name is an RL agent (experiment ``"rl"``)."""
    paper = run.problem("paper")
    rows = []
    for key, agent in agents.items():
        experiment, name = key if isinstance(key, tuple) else ("rl", key)
        for push_mode in push_modes:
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
                    push_mode=push_mode,
                )
                F, stood = objectives.F, ~objectives.fell
                rows.append(_row(experiment, name, "closed", simulator, scenarios, F, stood, push_mode))
    return rows


def _cell(spread: list[float] | None, digits: int) -> str:
    if spread is None:
        return "-"
    med, lo, hi = spread
    return f"{med:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


@output_set()
def write_report(
    out: Path, rows: list[dict[str, Any]], set_name: str, scenarios: ScenarioSet, dpi: int
) -> None:
    lines = [
        f"# Robustness of the selected controllers: scenario set {set_name!r} ({len(scenarios)} scenarios)",
        "",
        "Success: scenarios stood. f1 (deg), f2 (N m), f3 (s): median [min, max] over the "
        "scenarios stood. Scenarios: " + "; ".join(s.name for s in scenarios.scenarios) + ".",
        "",
        "| experiment | controller | simulator | loop | push | success | f1 | f2 | f3 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['experiment']} | {r['controller']} | {r['simulator']} | {r['loop']} | "
            f"{r.get('push_mode', 'unactuated')} | "
            f"{r['stood']}/{r['scenarios']} | {_cell(r['f1'], 3)} | {_cell(r['f2'], 1)} | "
            f"{_cell(r['f3'], 2)} |"
        )
    write_text(out / "robustness.md", "\n".join(lines) + "\n")
    record = {"scenario_set": set_name, "scenarios": scenarios.to_dict(), "rows": rows}
    write_json(out / "robustness.json", record, sort_keys=False)
    fig = new_figure(8, 0.35 * len(rows) + 1.2, dpi=dpi)
    ax = fig.add_subplot()
    labels = [
        f"{r['experiment']} {r['controller']} ({r['simulator']}, {r['loop']}, {r['push_mode']})" for r in rows
    ]
    rate = [r["stood"] / r["scenarios"] for r in rows]
    colors = ["0.3" if r["loop"] == "closed" else "0.7" for r in rows]
    ax.barh(np.arange(len(rows)), rate, color=colors)
    ax.set_yticks(np.arange(len(rows)), labels, fontsize=6)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel(f"success rate on {set_name!r} (dark: closed loop, light: open loop)")
    fig.tight_layout()
    save_figure(fig, out / "robustness.png")
    write_index(out, f"posture-gym robustness: scenario set {set_name!r}", record["scenarios"])


def score_robustness(
    record: str | Path,
    scenarios: str = "held-out",
    loops: tuple[str, ...] = LOOPS,
    simulators: tuple[str, ...] = ("model",),
    models: tuple[str | Path, ...] = (),
    trials: int = 1,
    out: str | Path = "out/robustness",
    dpi: int = 110,
    push_modes: tuple[str, ...] = ("unactuated",),
    mpc: tuple[str, ...] = (),
) -> tuple[list[dict[str, Any]], list[Path]]:
    """Score the run record's selected controllers (and the agents saved at ``models``) on
    the scenario set ``scenarios`` (each noisy scenario over ``trials`` seeds), for every
    loop, simulator and push reading (``push_modes``: ``"unactuated"``, ``"actuated"``);
    ``mpc``: receding-horizon controllers scored beside them (``"default"`` for
    ``MPCPolicy()``, an experiment's name for its picks replanning, see
    :func:`mpc_controllers`). Writes ``robustness.md``, ``robustness.json`` and
    ``robustness.png``; returns the rows and the files."""
    path = Path(record)
    if not path.is_file():
        raise ValueError(f"no run record at {path}: run posture-gym reproduce first")
    # a loop, simulator or agent file given twice is scored once (not two rows alike)
    loops = distinct(choice("loop", loop, LOOPS) for loop in listed("loops", loops))
    simulators = distinct(choice("simulator", s, SIMULATORS) for s in listed("simulators", simulators))
    models = distinct(listed("models", models), key=same_file)
    push_modes = distinct(check_push_mode(m) for m in listed("push_modes", push_modes))
    mpc = distinct(listed("mpc", mpc))
    check_dpi(dpi)
    scenario_set = trials_of(ScenarioSet.parse(scenarios), integer("trials", trials, minimum=1))
    if "mujoco" in simulators and any(s.noisy or s.torque_delay for s in scenario_set.scenarios):
        raise ValueError(f"scenario set {scenarios!r} has noise or delays, which only the model simulates")
    run = RunRecord.load(path)
    agents: dict[Any, Any] = dict(load_agents(list(models), run.problem("paper").model))  # of its robot
    agents.update(mpc_controllers(run, list(mpc)))
    rows = score_agents(agents, run, scenario_set, list(simulators), list(push_modes)) + score_run(
        run, scenario_set, list(loops), list(simulators), list(push_modes)
    )
    folder = output_dir(out)
    write_report(folder, rows, scenarios, scenario_set, dpi)
    return rows, [folder / "robustness.md", folder / "robustness.json", folder / "robustness.png"]
