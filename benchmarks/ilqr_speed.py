"""Our batched ILQR beside crocoddyl's FDDP/BoxFDDP on the same problems, in one run.

The problem: the Table I robot after the paper's push (20 N at the shoulder for 0.5 s),
N = 500 steps of dt = 0.01 s, semi-implicit Euler, the 500 N*m torque box, and the cost
in crocoddyl's convention (running cost times dt) so that both solve the same thing.

(a) ours, one batched solve of 50 weight vectors drawn within the paper's bounds,
    3 iterations each;
(b) crocoddyl FDDP on the same 50 problems one after another, 3 iterations each
    (single thread; the shooting problems are built outside the timing, the solver
    objects inside);
(c) ours on one problem at a time, 3 iterations each;
(d) one converged solve of the issue's check problem, ours against crocoddyl FDDP
    (no limits) and BoxFDDP (with limits), with the costs reached.

Rounds are interleaved and the median of each is reported, with ratios. The FLOP
estimate counts the Riccati sweep, the linearisation and the rollout (about 4 MFLOP
per iteration of one problem).

    python benchmarks/ilqr_speed.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import gymnasium as gym
import numpy as np

import posture_gym  # noqa: F401
from posture_gym.ilqr import ILQR
from posture_gym.model import FourLinkModel

sys.path.insert(0, str(Path(__file__).parent))

CHECK_WEIGHTS = np.array([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])
FLOP_PER_ITERATION = 4e6
N, DT = 500, 0.01


def paper_weights(count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(0, 3000, (count, 4)), rng.uniform(0, 5, (count, 4)), rng.uniform(0, 1e-5, (count, 4))]
    )


def timed(fn) -> tuple[float, object]:
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    model = FourLinkModel()
    x0, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
    weights = paper_weights(50)
    ours = ILQR(model, dt=DT, horizon=N, running_scale=DT, terminal_scale=1.0)
    ours_free = ILQR(model, dt=DT, horizon=N, running_scale=DT, terminal_scale=1.0, use_limits=False)
    try:
        import crocoddyl
        from crocoddyl_fourlink import check_one_step, shooting_problem

        step_error = check_one_step(model)
        if step_error > 1e-10:
            raise RuntimeError(
                f"crocoddyl's dynamics differ from ours by {step_error:g}: check the pin pairing"
            )
        problems = [shooting_problem(model, x0, w, N, DT) for w in weights]
        check = shooting_problem(model, x0, CHECK_WEIGHTS, N, DT)
        print(f"crocoddyl {crocoddyl.__version__}: one Euler step matches ours to {step_error:.1e}")
    except ImportError:
        crocoddyl = None
        print("crocoddyl not installed (pip install '.[bench]'): timing ours only")

    times: dict[str, list[float]] = {}
    costs: dict[str, float] = {}

    def record(name: str, seconds: float) -> None:
        times.setdefault(name, []).append(seconds)

    for _ in range(args.rounds):
        t, res = timed(lambda: ours.solve(np.tile(x0, (50, 1)), weights, max_iter=3))
        record("(a) ours, 50 batched, 3 iter", t)
        t, _ = timed(lambda: [ours.solve(x0, w, max_iter=3) for w in weights])
        record("(c) ours, 50 one at a time, 3 iter", t)
        t, r = timed(lambda: ours_free.solve(x0, CHECK_WEIGHTS, max_iter=200, tol=1e-12))
        record("(d) ours converged, no limits", t)
        costs["ours, no limits"] = float(r.cost)
        t, r = timed(lambda: ours.solve(x0, CHECK_WEIGHTS, max_iter=200, tol=1e-12))
        record("(d) ours converged, 500 N*m box", t)
        costs["ours, 500 N*m box"] = float(r.cost)
        if crocoddyl is not None:
            crocoddyl.set_nthreads(1) if hasattr(crocoddyl, "set_nthreads") else None

            def fddp_all():
                for p in problems:
                    crocoddyl.SolverFDDP(p).solve([], [], 3)

            t, _ = timed(fddp_all)
            record("(b) crocoddyl FDDP, 50 in turn, 3 iter", t)
            for name, solver_class in (
                ("crocoddyl FDDP converged, no limits", crocoddyl.SolverFDDP),
                ("crocoddyl BoxFDDP converged, 500 N*m box", crocoddyl.SolverBoxFDDP),
            ):
                solver = solver_class(check)
                t, _ = timed(partial(solver.solve, [], [], 200))
                record(f"(d) {name}", t)
                costs[name.replace(" converged", "")] = solver.cost

    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"\nmedian of {args.rounds} interleaved rounds\n")
    print("| run | seconds | FLOP rate (GFLOP/s) |")
    print("|---|---|---|")
    for name, sec in med.items():
        iters = 150 if "3 iter" in name else None
        rate = f"{FLOP_PER_ITERATION * iters / sec / 1e9:.3f}" if iters else "-"
        print(f"| {name} | {sec:.3f} | {rate} |")
    print()
    a, c = med["(a) ours, 50 batched, 3 iter"], med["(c) ours, 50 one at a time, 3 iter"]
    print(f"batching: (a) / (c) = {a / c:.2f}")
    if crocoddyl is not None:
        b = med["(b) crocoddyl FDDP, 50 in turn, 3 iter"]
        print(f"(a) / (b) = {a / b:.2f}   (goal <= 0.3)")
        print(f"(c) / (b) = {c / b:.2f}")
        free = med["(d) ours converged, no limits"] / med["(d) crocoddyl FDDP converged, no limits"]
        boxed = med["(d) ours converged, 500 N*m box"] / med["(d) crocoddyl BoxFDDP converged, 500 N*m box"]
        print(f"converged, no limits: ours / FDDP = {free:.2f}   (goal <= 2)")
        print(f"converged, 500 N*m box: ours / BoxFDDP = {boxed:.2f}")
    print("\ncosts reached (crocoddyl's convention):")
    for name, value in costs.items():
        print(f"  {name}: {value!r}")
    if crocoddyl is not None:
        for kind, ref in (
            ("no limits", "crocoddyl FDDP, no limits"),
            ("500 N*m box", "crocoddyl BoxFDDP, 500 N*m box"),
        ):
            rel = (costs[f"ours, {kind}"] - costs[ref]) / costs[ref]
            print(f"  ours - crocoddyl, {kind}: {rel:+.2e} relative (<= 1e-6 required)")


if __name__ == "__main__":
    main()
