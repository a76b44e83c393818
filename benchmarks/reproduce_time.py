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

    python benchmarks/reproduce_time.py [--rounds 3]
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

import numpy as np
from pymoo.optimize import minimize

from optimizers import MQEA, PSSA
from posture_gym.tuning.problem import PostureProblem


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    default = "`posture-gym reproduce` (defaults, all outputs, wall)"
    variants = {  # (flags, environment)
        default: ([], {}),
        "the same, the envelopes in the main process (no helper process, as before)": (
            [],
            {"POSTURE_GYM_HELPER_PROCESS": "0"},
        ),
        "the same on a local Dask cluster (`--workers 2`, wall)": (["--workers", "2"], {}),
        "the paper-faithful experiment only (`--no-feasible --no-validate`, wall)": (
            ["--no-feasible", "--no-validate"],
            {},
        ),
    }
    walls: dict[str, list[float]] = {name: [] for name in variants}
    stages: dict[str, list[tuple[float, float]]] = {name: [] for name in variants}
    for _ in range(args.rounds):
        for name, (flags, env) in variants.items():
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                done = subprocess.run(
                    [sys.executable, "-m", "posture_gym.cli", "reproduce", "--out", out, *flags],
                    check=True,
                    capture_output=True,
                    text=True,
                    env={**os.environ, **env},
                )
                walls[name].append(time.perf_counter() - start)
                found = re.search(STAGES, done.stdout)
                if found:
                    stages[name].append((float(found[1]), float(found[2] or "nan")))
    batched, single = [], []
    pipeline(PostureProblem)  # first calls (kernel cache loads) outside the timing
    for r in range(args.rounds):  # alternate which goes first
        for problem_class in (PostureProblem, OneAtATime) if r % 2 == 0 else (OneAtATime, PostureProblem):
            (batched if problem_class is PostureProblem else single).append(pipeline(problem_class))
    b, s = statistics.median(batched), statistics.median(single)
    print(f"median of {args.rounds} rounds\n")
    print("| run | seconds | / the default | optimization, s | validation and envelopes, s |")
    print("|---|---|---|---|---|")
    here = statistics.median(walls[default])
    for name, times in walls.items():
        wall = statistics.median(times)
        opt, val = (statistics.median(x) for x in zip(*stages[name], strict=True)) if stages[name] else (0, 0)
        print(f"| {name} | {wall:.1f} | {wall / here:.2f} | {opt:.1f} | {val:.1f} |")
    print(f"| MQEA 550 evaluations + PSSA, batched population | {b:.1f} | | | |")
    print(f"| the same, one individual per ILQR solve | {s:.1f} | | | |")
    print(f"\nbatched / one at a time = {b / s:.2f}")


if __name__ == "__main__":
    main()
