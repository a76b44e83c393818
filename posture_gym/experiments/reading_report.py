"""The outputs of a readings search: ``readings.md``, ``readings.json``, ``readings.png``
and ``index.html`` (see :mod:`~posture_gym.experiments.reading_search`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from posture_gym.experiments.figures import new_figure
from posture_gym.experiments.html_report import write_index
from posture_gym.experiments.outputs import output_set, save_figure, write_json, write_text
from posture_gym.experiments.paper import PAPER_TABLE_III
from posture_gym.experiments.reading import Reading
from posture_gym.experiments.reading_search import GOAL_CHECKS, GOAL_DISTANCE, SearchResult
from posture_gym.experiments.readings import FLOOR


def _fmt(value: Any, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _choices(choices: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in choices.items()) or "(the text's)"


def choice_effects(result: SearchResult) -> dict[str, dict[str, float]]:
    """Each choice's effect: the median stage-1 distance of the readings taking each of its
    values (among the readings with a distance)."""
    effects: dict[str, dict[str, float]] = {}
    for key, values in result.spec.space.items():
        per = {}
        for value in values:
            d = [
                row["distance"]
                for reading, row in zip(result.readings, result.stage1, strict=True)
                if row.get("distance") is not None and getattr(reading, key) == value
            ]
            if d:
                per[str(value)] = float(np.median(d))
        if per:
            effects[key] = per
    return effects


def markdown(result: SearchResult, seconds: float | None = None) -> str:
    spec, rows = result.spec, result.stage1
    ranked = sorted(
        range(len(rows)), key=lambda i: (rows[i].get("distance") is None, rows[i].get("distance") or 0.0)
    )
    lines = [
        "# Which reading of the paper gives its Table III",
        "",
        f"Stage 1: {len(rows)} readings, each scored on the same {spec.samples} random weight vectors "
        f"(seed {spec.seed}): the share of controllers that stand and the distance of their median "
        "f1-f3 to Table III (the median over its twelve numbers of |log10(ours / paper)|; 0 is the "
        "paper, 0.30 a factor of two, 1 a factor of ten). Stage 2: the whole experiment (MQEA, "
        f"{spec.budget} evaluations in populations of {spec.pop_size}; PSSA's four picks) for the "
        f"{spec.finalists} nearest readings where at least {spec.min_standing:.0%} stand.",
        "",
    ]
    if seconds is not None:
        lines += [f"Wall time of this invocation: {seconds:.0f} s.", ""]
    lines += ["## Stage 2: the finalists' picks against Table III", ""]
    lines += [
        "| reading | picks' distance | worst number | checks | "
        + " | ".join(PAPER_TABLE_III)
        + " | choices |",
        "|---|---|---|---|" + "---|" * len(PAPER_TABLE_III) + "---|",
    ]
    for run in sorted(result.stage2, key=lambda r: r["distance"]):
        checks = sum(bool(v) for v in run["checks"].values())
        cells = [
            "{f1:.2f} / {f2:.1f} / {f3:.2f}".format(**run["selections"][case]) for case in PAPER_TABLE_III
        ]
        choices = {k: v for k, v in run["reading"].items() if k not in ("name", "description")}
        lines.append(
            f"| {run['name']} | {run['distance']:.2f} | {run['worst']:.2f} | {checks}/{len(run['checks'])} | "
            + " | ".join(cells)
            + f" | {_choices(_differ(choices))} |"
        )
    lines += [
        "| Table III | 0 | 0 | 7/7 | "
        + " | ".join("{:.2f} / {:.1f} / {:.2f}".format(*v) for v in PAPER_TABLE_III.values())
        + " | |",
        "",
        "Cells: f1 (deg) / f2 (N m) / f3 (s) of each case's pick.",
        "",
        goal_line(result),
        "",
        "## Each choice's effect (stage 1)",
        "",
        "Median distance of the readings taking each value:",
        "",
        "| choice | values |",
        "|---|---|",
    ]
    for key, per in choice_effects(result).items():
        lines.append(f"| {key} | " + ", ".join(f"{v}: {d:.2f}" for v, d in per.items()) + " |")
    lines += [
        "",
        "## Stage 1: every reading, nearest first",
        "",
        "| reading | stand | f1 median (deg) | f2 median (N m) | f3 median (s) | distance | choices |",
        "|---|---|---|---|---|---|---|",
    ]
    for i in ranked:
        r = rows[i]
        med = [r[k][1] if r.get(k) else None for k in ("f1", "f2", "f3")]
        stand = f"{r['standing']:.0%}" if "error" not in r else "error: " + r["error"][:60]
        lines.append(
            f"| {r['name']} | {stand} | {_fmt(med[0])} | {_fmt(med[1], 1)} | {_fmt(med[2])} "
            f"| {_fmt(r.get('distance'))} | {_choices(r['choices'])} |"
        )
    return "\n".join(lines) + "\n"


def _differ(choices: dict[str, Any]) -> dict[str, Any]:
    default = Reading().to_dict()
    return {k: v for k, v in choices.items() if default.get(k) != v}


def goal_line(result: SearchResult) -> str:
    """Whether the closest reading meets the goal, in one sentence."""
    best = result.closest
    if best is None:
        return "No reading reached stage 2."
    stood = next(r["standing"] for r in result.stage1 if r["key"] == best["key"])
    checks = sum(bool(v) for v in best["checks"].values())
    met = best["distance"] <= GOAL_DISTANCE and stood >= result.spec.min_standing and checks >= GOAL_CHECKS
    return (
        f"Closest: **{best['name']}**, picks' distance {best['distance']:.2f} (goal <= {GOAL_DISTANCE}), "
        f"{stood:.0%} of random controllers stand, {checks} of 7 checks: the goal is "
        + ("**met**." if met else "**not met**.")
    )


def figure(result: SearchResult, path: Path, dpi: int = 110) -> Path:
    """Left: each choice's effect on the stage-1 distance; right: the finalists' picks as
    ``log10(ours / paper)`` of Table III's twelve numbers."""
    fig = new_figure(12, 6, dpi)
    left, right = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.2, 1]})
    effects = choice_effects(result)
    y = 0
    ticks, labels = [], []
    for key, per in effects.items():
        for value, d in per.items():
            left.plot(d, y, "o", color="C0")
            ticks.append(y)
            labels.append(f"{key} = {value}")
            y += 1
        y += 0.6
    left.set_yticks(ticks, labels, fontsize=6)
    left.invert_yaxis()
    left.axvline(GOAL_DISTANCE, color="C3", ls="--", lw=1, label="factor of two")
    left.set_xlabel("median stage-1 distance to Table III")
    left.legend(fontsize=7)
    names = ["f1", "f2", "f3"]
    x = np.arange(12)
    for k, run in enumerate(sorted(result.stage2, key=lambda r: r["distance"])[:5]):
        ours = [[run["selections"][case][n] for n in names] for case in PAPER_TABLE_III]
        signed = np.log10(np.maximum(np.asarray(ours), FLOOR) / np.array(list(PAPER_TABLE_III.values())))
        right.plot(
            x, signed.ravel(), "o-", ms=4, label=f"{run['name']} ({run['distance']:.2f})", color=f"C{k}"
        )
    right.axhspan(-GOAL_DISTANCE, GOAL_DISTANCE, color="0.9", label="within a factor of two")
    right.axhline(0, color="k", lw=0.8)
    short = ["C" + c.split()[1] + c.split("(")[1][0] for c in PAPER_TABLE_III]  # "C1b": Case 1 (belief)
    right.set_xticks(x, [f"{c} {n}" for c in short for n in names], rotation=90, fontsize=7)
    right.set_ylabel("log10(ours / Table III)")
    right.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def write_search(out: Path, result: SearchResult, seconds: float | None = None, dpi: int = 110) -> list[Path]:
    """The search's outputs, together or none (an earlier search's are replaced)."""
    with output_set(out, ("readings.md", "readings.json", "readings.png", "index.html")):
        written = [
            write_text(out / "readings.md", markdown(result, seconds)),
            write_json(out / "readings.json", result.to_dict()),
            figure(result, out / "readings.png", dpi),
        ]
        written.append(write_index(out, "posture-gym readings", result.spec.to_dict()))
    return written
