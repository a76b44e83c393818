"""How much of the robust experiment's held-out result is MQEA's seed: its picks over five seeds.

    python benchmarks/robust_seeds.py [--seeds 5] [--workers 2] [--out out/robust_seeds]

For each seed, exactly as docs/robustness.md measures one seed:
``posture-gym reproduce --robust robust --no-readings`` (the paper-faithful, feasible and
robust-feasible experiments) and ``posture-gym reproduce --robust robust
--robust-unconstrained --no-feasible --no-readings`` (the robust experiment without the
contact constraints), each followed by ``posture-gym robustness RUN.json --loops closed
--simulators model mujoco`` on the ten held-out pushes. The twin validation, envelopes and
animations of ``reproduce`` are skipped (``robustness`` replays every pick in the twin).
Prints, per experiment and PSSA case, the median and range over seeds of the held-out
pushes stood in the chain model and in the twin. A seed whose ``robustness.json`` exists
is not run again, nor a finished experiment (its ``run.json``), so the command resumes
where it was stopped; ``--table-only`` redraws the table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

VARIANTS = {
    "constrained": ["--robust", "robust"],
    "unconstrained": ["--robust", "robust", "--robust-unconstrained", "--no-feasible"],
}
EXPERIMENT_LABELS = {
    ("constrained", "paper"): "paper-faithful",
    ("constrained", "feasible"): "feasible",
    ("constrained", "robust"): "robust, feasible",
    ("unconstrained", "robust"): "robust, unconstrained",
}


def run_seed(folder: Path, variant: str, seed: int, workers: int) -> float:
    """Run one seed of one variant into ``folder``; return its wall time in seconds."""
    started = time.perf_counter()
    cli = [sys.executable, "-m", "posture_gym"]
    if not (folder / "run.json").is_file():  # written last, atomically: the run finished
        subprocess.run(
            [*cli, "reproduce", *VARIANTS[variant], "--no-readings", "--no-validate",
             "--envelope-iterations", "0", "--no-animations", "--quiet", "--seed", str(seed),
             "--workers", str(workers), "--out", str(folder), "--force"],
            check=True,
        )  # fmt: skip
    subprocess.run(
        [*cli, "robustness", str(folder / "run.json"), "--loops", "closed",
         "--simulators", "model", "mujoco", "--out", str(folder / "robustness")],
        check=True,
    )  # fmt: skip
    return time.perf_counter() - started


def collect(out: Path) -> list[dict]:
    """Every held-out row of every finished seed, labelled with its variant and seed."""
    rows = []
    for variant in VARIANTS:
        for path in sorted(out.glob(f"{variant}-seed*/robustness/robustness.json")):
            seed = int(path.parent.parent.name.rsplit("seed", 1)[1])
            for row in json.loads(path.read_text())["rows"]:
                label = EXPERIMENT_LABELS.get((variant, row["experiment"]))
                if label is not None:  # the unconstrained runs' paper experiment repeats
                    rows.append({**row, "label": label, "seed": seed})
    return rows


def table(rows: list[dict]) -> str:
    lines = [
        "| experiment | PSSA case | seeds | held-out stood, model: median [range] | twin: median [range] |",
        "|---|---|---|---|---|",
    ]
    keys = dict.fromkeys((r["label"], r["controller"]) for r in rows)
    for label, controller in keys:
        cells = []
        for simulator in ("model", "mujoco"):
            stood = np.array(
                [
                    r["stood"]
                    for r in rows
                    if (r["label"], r["controller"], r["simulator"]) == (label, controller, simulator)
                ]
            )
            cells.append(f"{np.median(stood):g} [{stood.min()}-{stood.max()}]" if stood.size else "-")
        seeds = len({r["seed"] for r in rows if (r["label"], r["controller"]) == (label, controller)})
        lines.append(f"| {label} | {controller} | {seeds} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("out/robust_seeds"))
    parser.add_argument("--table-only", action="store_true", help="redraw the table from --out")
    args = parser.parse_args()
    if args.seeds < 1 or args.workers < 1:
        parser.error("--seeds and --workers must be >= 1")
    if not args.table_only:
        for seed in range(args.seeds):
            for variant in VARIANTS:
                folder = args.out / f"{variant}-seed{seed}"
                if (folder / "robustness" / "robustness.json").is_file():
                    continue
                seconds = run_seed(folder, variant, seed, args.workers)
                print(f"seed {seed}, {variant}: {seconds:.0f} s", flush=True)
    print(table(collect(args.out)))


if __name__ == "__main__":
    main()
