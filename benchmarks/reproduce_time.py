"""Time `posture-gym reproduce` on its defaults, and the same pipeline one individual at a time.

(1) the whole command, as a user runs it (subprocess, wall time, figures included), in
    its own process (the default), the same with the envelopes' helper process turned off
    (``POSTURE_GYM_HELPER_PROCESS=0``: every envelope in the main process, as before), on
    a local Dask cluster of two workers (``--workers 2``, the default before), and the
    paper-faithful experiment alone (without the feasible experiment and the MuJoCo
    validation); prints the ratios to the first, and the seconds each run's output gives
    for its optimization and its validation stage;
(2) in-process, interleaved: MQEA's 550 evaluations plus PSSA with the population
    solved in one batched ILQR call per generation, against a PostureProblem that
    solves and replays each individual alone. Prints the ratio.

(3) with ``--reference COMMIT``: the default command of that commit too (a git worktree
    on ``PYTHONPATH``, its kernels cached by an untimed run first), in the same rounds;
    ``--only-reference`` leaves out the other variants (ours against the reference only).

    python benchmarks/reproduce_time.py [--rounds 3] [--reference 5170f61 [--only-reference]]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymoo.optimize import minimize

from optimizers import MQEA, PSSA
from posture_gym._reference_tree import reference_tree
from posture_gym.tuning.problem import PostureProblem

ROOT = Path(__file__).resolve().parents[1]
"""The checkout this script belongs to (its package is "ours")."""


class OneAtATime(PostureProblem):
    """The same problem, evaluated one weight vector per ILQR solve."""

    def _evaluate(self, X, out, *args, **kwargs):
        rows = []
        for x in X:
            single = {}
            super()._evaluate(x[None], single)
            rows.append(single)
        for key in rows[0]:
            out[key] = np.concatenate([r[key] for r in rows])


STAGES = r"evaluations in ([\d.]+) s(?:; MuJoCo validation and envelopes ([\d.]+) s)?"
"""The stage times in the command's last lines."""


def pipeline(problem_class) -> float:
    start = time.perf_counter()
    res = minimize(problem_class(), MQEA(), ("n_eval", 550), seed=1)
    for prefs in ((10, 2, 1), (1, 2, 10)):
        for measure in ("belief", "plausibility"):
            PSSA(preferences=prefs, measure=measure).do(res.F)
    return time.perf_counter() - start


def tree_env(tree: Path) -> dict[str, str]:
    """The environment that runs ``tree``'s package (this checkout's, or the reference's)."""
    return {**os.environ, "PYTHONPATH": str(tree)}


def table(walls: dict[str, list[float]], stages: dict[str, list], default: str, rounds: int) -> None:
    print(f"median of {rounds} rounds (each round's order the last one's reversed)\n")
    print("| run | seconds | / the default | optimization, s | validation and envelopes, s |")
    print("|---|---|---|---|---|")
    here = statistics.median(walls[default])
    for name, times in walls.items():
        wall = statistics.median(times)
        opt, val = (statistics.median(x) for x in zip(*stages[name], strict=True)) if stages[name] else (0, 0)
        print(f"| {name} | {wall:.1f} | {wall / here:.2f} | {opt:.1f} | {val:.1f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--reference", help="a commit whose default command is timed beside ours")
    parser.add_argument("--only-reference", action="store_true", help="ours and the reference only")
    args = parser.parse_args()
    if args.only_reference and not args.reference:
        parser.error("--only-reference needs --reference COMMIT")
    default = "`posture-gym reproduce` (defaults, all outputs, wall)"
    trees = {"ours": ROOT}
    variants = {  # (flags, environment, tree)
        default: ([], {}, "ours"),
        "the same, the envelopes in the main process (no helper process, as before)": (
            [],
            {"POSTURE_GYM_HELPER_PROCESS": "0"},
            "ours",
        ),
        "the same on a local Dask cluster (`--workers 2`, wall)": (["--workers", "2"], {}, "ours"),
        "the paper-faithful experiment only (`--no-feasible --no-validate`, wall)": (
            ["--no-feasible", "--no-validate"],
            {},
            "ours",
        ),
    }
    if args.only_reference:
        variants = {default: variants[default]}
    if args.reference:
        trees["reference"] = reference_tree(args.reference, ROOT)
        variants[f"the default command at {args.reference}"] = ([], {}, "reference")
    for tree in trees.values():  # the kernels cached (a first run compiles what is not)
        with tempfile.TemporaryDirectory() as out:
            command = [sys.executable, "-m", "posture_gym.cli", "reproduce", "--out", out, "--quiet"]
            subprocess.run(command, check=True, capture_output=True, cwd=tree, env=tree_env(tree))
    walls: dict[str, list[float]] = {name: [] for name in variants}
    stages: dict[str, list[tuple[float, float]]] = {name: [] for name in variants}
    for r in range(args.rounds):
        for name in list(variants) if r % 2 == 0 else list(variants)[::-1]:  # both orders
            flags, env, tree = variants[name]
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                done = subprocess.run(
                    [sys.executable, "-m", "posture_gym.cli", "reproduce", "--out", out, *flags],
                    check=True,
                    capture_output=True,
                    text=True,
                    cwd=trees[tree],
                    env={**tree_env(trees[tree]), **env},
                )
                walls[name].append(time.perf_counter() - start)
                found = re.search(STAGES, done.stdout)
                if found:
                    stages[name].append((float(found[1]), float(found[2] or "nan")))
    if args.only_reference:
        table(walls, stages, default, args.rounds)
        return
    batched, single = [], []
    pipeline(PostureProblem)  # first calls (kernel cache loads) outside the timing
    for r in range(args.rounds):  # alternate which goes first
        for problem_class in (PostureProblem, OneAtATime) if r % 2 == 0 else (OneAtATime, PostureProblem):
            (batched if problem_class is PostureProblem else single).append(pipeline(problem_class))
    b, s = statistics.median(batched), statistics.median(single)
    table(walls, stages, default, args.rounds)
    print(f"| MQEA 550 evaluations + PSSA, batched population | {b:.1f} | | | |")
    print(f"| the same, one individual per ILQR solve | {s:.1f} | | | |")
    print(f"\nbatched / one at a time = {b / s:.2f}")


if __name__ == "__main__":
    main()
