"""A reproduction's outputs: Tables III-IV beside the paper's, the readings table, figures and GIFs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from posture_gym.envs.render import StickFigure
from posture_gym.experiments.figures import front_planes, snapshot_strips, trajectories
from posture_gym.experiments.outputs import save_figure, save_gif, write_text
from posture_gym.experiments.paper import PAPER_TABLE_III, PAPER_TABLE_IV
from posture_gym.tuning.problem import PostureProblem


def _write_text(path: Path, lines: list[str]) -> Path:
    return write_text(path, "\n".join(lines) + "\n")


def _fmt(values: Any, digits: int = 2) -> str:
    return ", ".join(f"{v:.{digits}f}" if abs(v) >= 0.01 or v == 0 else f"{v:.2e}" for v in values)


def write_tables(
    out: Path,
    selections: dict[str, dict[str, Any]],
    suffix: str = "",
    note: str = "",
    outcomes: dict[str, str] | None = None,
) -> list[Path]:
    """Table III (with each pick's MuJoCo-twin outcome if ``outcomes`` is given) and IV;
    returns their paths."""
    twin = outcomes is not None
    lines = [
        f"# Table III: objectives of the selected solutions (ours beside the paper's){note}",
        "",
        "| case | f1 (deg) | f2 (N m) | f3 (s) | paper f1 | paper f2 | paper f3 | peak torque (N m) "
        "| ZMP outside foot (m) | joint past range (deg) | fell |" + (" MuJoCo twin |" if twin else ""),
        "|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if twin else ""),
    ]
    for label, s in selections.items():
        p = PAPER_TABLE_III[label]
        ours = f"{s['f1']:.2f} | {s['f2']:.2f} | {s['f3']:.2f}"
        paper = f"{p[0]:.2f} | {p[1]:.2f} | {p[2]:.2f}"
        extra = f"{s['peak_torque']:.1f} | {s['zmp_excursion']:.3f} | {s['range_excursion_deg']:.1f}"
        extra += f" | {s['fell']}"
        if twin:
            extra += f" | {outcomes.get(label, '-')}"
        lines.append(f"| {label} | {ours} | {paper} | {extra} |")
    table3 = _write_text(out / f"table3{suffix}.md", lines)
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
    return [table3, _write_text(out / f"table4{suffix}.md", lines)]


def write_readings(out: Path, rows: list[dict[str, Any]]) -> Path:
    """``readings.md``: each reading's objectives over random controllers and its distance to
    Table III."""
    lines = [
        "# Readings of the paper's open details against Table III",
        "",
        "Random weight vectors within each reading's bounds (the same draws); 10th / 50th / 90th "
        "percentiles of the controllers that stand (and, for the feasible reading, satisfy its "
        "constraints; the others count under 'falls'). Table III spans f1 2.76-4.30 deg, "
        "f2 189-398 N m, f3 1.06-2.59 s. Distance: the median over Table III's twelve numbers of "
        "|log10(reading's median / paper)|, f1 floored at 0.01 deg (0 = the paper's numbers; "
        "1 = a factor of 10 off).",
        "",
        "| reading | falls | f1 (deg) | f2 (N m) | f3 (s) | distance to Table III |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = ["-" if r[k] is None else " / ".join(f"{v:.2f}" for v in r[k]) for k in ("f1", "f2", "f3")]
        distance = "-" if r.get("distance") is None else f"{r['distance']:.2f}"
        lines.append(
            f"| {r['reading']} | {r['falls']}/{r['samples']} | " + " | ".join(cells) + f" | {distance} |"
        )
    return _write_text(out / "readings.md", lines)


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
    """Fig. 2 (the front, the picks marked), Fig. 3 (snapshots), the trajectories and a GIF
    per pick; returns their paths."""
    labels = list(picks)
    states = {label: traj.x[k] for k, label in enumerate(labels)}
    torques = {label: traj.u[k] for k, label in enumerate(labels)}
    zmp = traj.zmp(problem.model)
    written = []
    fig = front_planes(front, picks, others=others, dpi=dpi)
    save_figure(fig, out / "fig2_front.png")
    fig = snapshot_strips(problem.model, states, problem.dt, every=0.2, until=3.0, dpi=dpi)
    save_figure(fig, out / "fig3_snapshots.png")
    fig = trajectories(
        states,
        torques,
        problem.dt,
        zmp={label: zmp[k] for k, label in enumerate(labels)},
        foot=(problem.model.foot_heel, problem.model.foot_toe),
        dpi=dpi,
        target_q=problem.model.upright_q,
    )
    save_figure(fig, out / "trajectories.png")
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
