"""RL agents beside the PSSA-selected ILQR controllers (``posture-gym compare-controllers``).

Saved agents and the selected controllers of a reproduction run (every experiment's:
paper-faithful, feasible, robust) are scored with the same objectives, on the paper's
push and on the held-out pushes, in the chain model and in the MuJoCo twin, and their
trajectories are drawn side by side.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym._checks import choice
from posture_gym.control.policy import ILQRPolicy
from posture_gym.experiments.figures import check_dpi, trajectories
from posture_gym.experiments.folders import output_dir
from posture_gym.experiments.outputs import (
    listed,
    output_set,
    save_figure,
    write_json,
    write_text,
)
from posture_gym.experiments.train_rl import rl_module
from posture_gym.model import PlanarChain
from posture_gym.push import HELD_OUT_PUSHES, PAPER_PUSH
from posture_gym.task import post_push
from posture_gym.tuning.runs import RunRecord
from posture_gym.tuning.scoring import score

SIMULATORS = ("model", "mujoco", "both")
SKIPPED_EXPERIMENTS = ("one_iteration",)
"""Readings of the paper, not controllers anyone would deploy."""


def load_agents(paths: list[str | Path], robot: PlanarChain | None = None) -> dict[str, Any]:
    """Saved agents by name (the file's stem, upper case); a missing file, a file that is
    not a loadable PPO or SAC agent, an agent for another robot than ``robot`` (its
    observation or action shape), or two agents of one name are a ``ValueError`` naming
    the file."""
    agents: dict[str, Any] = {}
    files: dict[str, Path] = {}
    for path in map(Path, paths):
        if not path.is_file():
            raise ValueError(f"no model file at {path}: train one with posture-gym train-rl")
        name = path.stem.upper()
        if name in agents:
            raise ValueError(
                f"two agents named {name} ({files[name]} and {path}): the tables name an agent by "
                "its file's name; rename one of the files"
            )
        agents[name], files[name] = rl_module().load_agent(path, robot), path
    return agents


def check_agents(paths: list[str | Path], agents: dict[str, Any], robot: PlanarChain) -> None:
    """The agents :func:`load_agents` loaded from ``paths``, checked against the run's
    ``robot``: an agent for another (its observation or action shape) is a ``ValueError``
    naming the file and both shapes."""
    for path in map(Path, paths):
        rl_module().check_agent(agents[path.stem.upper()], path, robot)


@dataclass
class RecordedRun:
    """What a comparison needs of a run record: its selected ILQR controllers (of every
    experiment) and the experiment they were measured in (robot, time step, substeps, f3
    tolerance)."""

    controllers: dict[str, ILQRPolicy]
    robot: PlanarChain
    dt: float
    substeps: int
    tolerance_deg: float


def ilqr_controllers(run_json: Path) -> RecordedRun:
    """The PSSA-selected ILQR controllers of a run record, with the run's experiment.

    Anything missing or malformed in the record is a ``ValueError`` naming the file.
    """
    if not run_json.is_file():
        raise ValueError(
            f"no reproduction record at {run_json}: run posture-gym reproduce first, or pass --ilqr-run"
        )
    run = RunRecord.load(run_json)
    controllers: dict[str, ILQRPolicy] = {}
    for exp in run.experiments():
        if exp in SKIPPED_EXPERIMENTS:
            continue
        problem = run.problem(exp)
        prefix = "ILQR" if exp == "paper" else f"ILQR {exp}"
        for name in run.selections(exp):
            controllers[f"{prefix} {name}"] = run.policy(name, exp, problem=problem)
    paper = run.problem("paper")
    return RecordedRun(controllers, paper.model, paper.dt, paper.substeps, paper.tolerance_deg)


def score_controller(
    name: str, controller: Any, run: RecordedRun, simulator: str
) -> tuple[dict[str, Any], Any]:
    """One row of the comparison (the paper's push, the held-out pushes, and with
    ``simulator="both"`` the twin's falls beside them) and the trajectory on the paper's push."""
    experiment = {
        "model": run.robot,
        "dt": run.dt,
        "substeps": run.substeps,
        "tolerance_deg": run.tolerance_deg,
    }
    in_twin = {k: v for k, v in experiment.items() if k != "substeps"}
    main = {**in_twin, "simulator": "mujoco"} if simulator == "mujoco" else experiment
    paper, traj, ret = score(controller, [PAPER_PUSH], **main)
    held, _, held_ret = score(controller, HELD_OUT_PUSHES, **main)
    standing = ~held.fell
    mujoco: dict[str, Any] = {}
    if simulator == "both":
        tp, _, _ = score(controller, [PAPER_PUSH], simulator="mujoco", **in_twin)
        th, _, _ = score(controller, HELD_OUT_PUSHES, simulator="mujoco", **in_twin)
        mujoco = {"paper_fell": bool(tp.fell[0]), "held_out_falls": int(th.fell.sum())}
    row = {
        "mujoco": mujoco,
        "controller": name,
        "paper": paper.row(0),
        "paper_return": float(ret[0]),
        "held_out_falls": int(held.fell.sum()),
        "held_out_n": len(HELD_OUT_PUSHES),
        "held_out_median": {
            k: float(np.median(getattr(held, k)[standing])) if standing.any() else None
            for k in ("f1", "f2", "f3")
        },
        "held_out_mean_return": float(held_ret.mean()),
    }
    return row, traj


def table_lines(rows: list[dict[str, Any]], run: RecordedRun, simulator: str) -> list[str]:
    """``controllers.md``: a row per controller, and which held-out pushes topple the robot
    before any controller acts."""
    twin = simulator == "both"
    where = {"model": "the chain model", "mujoco": "the MuJoCo twin (a real foot)", "both": "the chain model"}
    lines = [
        f"# Controllers on the paper's push and on held-out pushes, in {where[simulator]}",
        "",
        "Same objectives for every controller (`posture_gym.tuning.score`). Held-out pushes: 10, 15, 25, "
        "30 N for 0.3 and 0.7 s, and 4 and 8 N s impulses; medians over the pushes survived.",
        "",
        "| controller | paper f1 (deg) | paper f2 (N m) | paper f3 (s) | paper fell | held-out falls "
        "| held-out f1 | held-out f2 | held-out f3 | mean return (held-out) |"
        + (" MuJoCo: paper fell | MuJoCo: held-out falls |" if twin else ""),
        "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if twin else ""),
    ]
    for r in rows:
        p, h = r["paper"], r["held_out_median"]
        cells = ["-" if h[k] is None else f"{h[k]:.2f}" for k in ("f1", "f2", "f3")]
        twin_cells = (
            f" {r['mujoco']['paper_fell']} | {r['mujoco']['held_out_falls']}/{r['held_out_n']} |"
            if twin
            else ""
        )
        lines.append(
            f"| {r['controller']} | {p['f1']:.2f} | {p['f2']:.1f} | {p['f3']:.2f} | {p['fell']} "
            f"| {r['held_out_falls']}/{r['held_out_n']} | "
            + " | ".join(cells)
            + f" | {r['held_out_mean_return']:.1f} |"
            + twin_cells
        )
    toppled = [p.to_options() for p in HELD_OUT_PUSHES if post_push(run.robot, p, run.dt, run.substeps)[1][0]]
    lines += [
        "",
        f"{len(toppled)} of the {len(HELD_OUT_PUSHES)} held-out pushes topple the robot during the "
        f"push itself, before any controller acts: {toppled}.",
    ]
    return lines


@output_set()
def compare_controllers(
    models: list[str | Path],
    ilqr_run: str | Path = "out/run.json",
    out: str | Path = "out/compare-controllers",
    simulator: str = "both",
    dpi: int = 110,
) -> list[Path]:
    """Score the agents saved at ``models`` and the ILQR picks of ``ilqr_run`` (see the module
    docstring) in ``simulator`` (``"model"``, ``"mujoco"`` or ``"both"``: the model's columns
    and the twin's falls beside them); write ``controllers.md``, ``controllers.png`` and
    ``controllers.json``."""
    choice("simulator", simulator, SIMULATORS)
    check_dpi(dpi)
    models = list(listed("models", models))
    controllers: dict[str, Any] = load_agents(models)  # a missing or broken file is named first
    run = ilqr_controllers(Path(ilqr_run))
    check_agents(models, controllers, run.robot)
    folder = output_dir(out)
    controllers.update(run.controllers)
    rows, paper_traj = [], {}
    for name, controller in controllers.items():
        row, paper_traj[name] = score_controller(name, controller, run, simulator)
        rows.append(row)
    write_text(folder / "controllers.md", "\n".join(table_lines(rows, run, simulator)) + "\n")
    write_json(folder / "controllers.json", rows)
    fig = trajectories(
        {k: t.x[0] for k, t in paper_traj.items()},
        {k: t.u[0] for k, t in paper_traj.items()},
        run.dt,
        dpi=dpi,
        target_q=run.robot.upright_q,
    )
    save_figure(fig, folder / "controllers.png")
    return [folder / "controllers.md", folder / "controllers.png", folder / "controllers.json"]
