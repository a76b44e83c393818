"""Our compiled, batched ILQR beside crocoddyl's FDDP/BoxFDDP on the same problems, in one run.

The problem: the Table I robot after the paper's push (20 N at the shoulder for 0.5 s),
N = 500 steps of dt = 0.01 s, semi-implicit Euler, the 500 N*m torque box, and the cost
in crocoddyl's convention (running cost times dt) so that both solve the same thing.

(a) ours, one batched solve of 50 weight vectors drawn within the paper's bounds,
    3 iterations each, torque box (clamping rule, the reproduction's setting);
(b) crocoddyl BoxFDDP and FDDP on the same 50 problems one after another, 3 iterations
    each (single thread; the shooting problems are built outside the timing, the solver
    objects inside);
(c) one converged solve of the check problem: ours with the clamping rule and with the
    box QP against BoxFDDP, and ours without limits against FDDP; iterations and costs.

Rounds are interleaved and the median of each is reported, with ratios. The FLOP rate
counts the Riccati sweep, the linearisation and one rollout per iteration (about 4
MFLOP per iteration of one problem).

    python benchmarks/ilqr_speed.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import posture_gym  # noqa: F401
from posture_gym.control.discretization import discretize
from posture_gym.control.ilqr import ILQR
from posture_gym.model import FourLinkModel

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
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    model = FourLinkModel()
    x0, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
    weights = paper_weights(50)
    X0 = np.tile(x0, (50, 1))
    euler = discretize(model, DT)
    convention = {"horizon": N, "running_scale": DT, "terminal_scale": 1.0}
    ours = {
        "clamp": ILQR(euler, **convention, box="clamp"),
        "qp": ILQR(euler, **convention, box="qp"),
        "free": ILQR(euler, **convention, use_limits=False),
    }
    try:
        import crocoddyl

        from posture_gym.control.crocoddyl_reference import check_one_step, shooting_problem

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
    # compile (or load the cache) outside the timing
    ours["clamp"].solve(X0, weights, max_iter=1)
    for solver in ours.values():
        solver.solve(x0, CHECK_WEIGHTS, max_iter=200, tol=1e-12)

    times: dict[str, list[float]] = {}
    facts: dict[str, tuple[int, float]] = {}

    def record(name: str, seconds: float) -> None:
        times.setdefault(name, []).append(seconds)

    for _ in range(args.rounds):
        t, _ = timed(lambda: ours["clamp"].solve(X0, weights, max_iter=3))
        record("(a) ours, 50 batched, 3 iter", t)
        for key, label in (("clamp", "clamping rule, box"), ("qp", "box QP, box"), ("free", "no limits")):
            t, r = timed(lambda key=key: ours[key].solve(x0, CHECK_WEIGHTS, max_iter=200, tol=1e-12))
            record(f"(c) ours converged, {label}", t)
            facts[f"ours, {label}"] = (int(r.iterations), float(r.cost))
        if crocoddyl is not None:
            crocoddyl.set_nthreads(1) if hasattr(crocoddyl, "set_nthreads") else None
            for name, cls in (("BoxFDDP", crocoddyl.SolverBoxFDDP), ("FDDP", crocoddyl.SolverFDDP)):
                t, _ = timed(lambda cls=cls: [cls(p).solve([], [], 3) for p in problems])
                record(f"(b) crocoddyl {name}, 50 in turn, 3 iter", t)
            for name, cls, label in (
                ("BoxFDDP", crocoddyl.SolverBoxFDDP, "box"),
                ("FDDP", crocoddyl.SolverFDDP, "no limits"),
            ):
                solver = cls(check)
                t, _ = timed(lambda solver=solver: solver.solve([], [], 200))
                record(f"(c) crocoddyl {name} converged, {label}", t)
                facts[f"crocoddyl {name}, {label}"] = (int(solver.iter), float(solver.cost))

    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"\nmedian of {args.rounds} interleaved rounds\n")
    print("| run | seconds | GFLOP/s |")
    print("|---|---|---|")
    for name, sec in med.items():
        if "3 iter" in name:
            iters = 150
        else:
            key = name.split("converged, ")[-1]
            match = [v for k, v in facts.items() if k.endswith(key) and k.startswith(name[4:].split(" ")[0])]
            iters = match[0][0] if match else None
        rate = f"{FLOP_PER_ITERATION * iters / sec / 1e9:.2f}" if iters else "-"
        print(f"| {name} | {sec:.4f} | {rate} |")
    print("\niterations and costs of the converged solves (crocoddyl's convention):")
    for name, (iters, cost) in facts.items():
        print(f"  {name}: {iters} iterations, cost {cost!r}")
    if crocoddyl is not None:
        a = med["(a) ours, 50 batched, 3 iter"]
        for name in ("BoxFDDP", "FDDP"):
            b = med[f"(b) crocoddyl {name}, 50 in turn, 3 iter"]
            goal = "   (issue 25's goal: <= 0.03)" if name == "BoxFDDP" else ""
            print(f"(a) / (b) {name} = {a / b:.3f}{goal}")
        box = med["(c) crocoddyl BoxFDDP converged, box"]
        free = med["(c) crocoddyl FDDP converged, no limits"]
        clamp, qp = med["(c) ours converged, clamping rule, box"], med["(c) ours converged, box QP, box"]
        print(f"converged, box: clamping rule / BoxFDDP = {clamp / box:.2f}")
        print(f"converged, box: box QP / BoxFDDP = {qp / box:.2f}   (goal <= 1)")
        unlimited = med["(c) ours converged, no limits"]
        print(f"converged, no limits: ours / FDDP = {unlimited / free:.2f}   (goal <= 1)")
        for ours_key, ref_key in (
            ("ours, clamping rule, box", "crocoddyl BoxFDDP, box"),
            ("ours, box QP, box", "crocoddyl BoxFDDP, box"),
            ("ours, no limits", "crocoddyl FDDP, no limits"),
        ):
            rel = (facts[ours_key][1] - facts[ref_key][1]) / facts[ref_key][1]
            print(f"  {ours_key} - {ref_key}: {rel:+.2e} relative (<= 1e-6 required)")


if __name__ == "__main__":
    main()
