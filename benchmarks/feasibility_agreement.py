"""Which feasibility measure of the chain model predicts what the MuJoCo twin does?

Controllers of both kinds (random weights; torque weights up to 1e-5, the paper's bound,
or up to 1e-3, 1e-2, 3e-2; the ILQR with no contact penalty or with weight 1e3 or 1e5;
3 iterations or converged) are replayed in the chain model and in the twin on the
paper's push. Each measure of the model's trajectory is scored by how often "feasible
and not fallen in the model" equals "stands in the twin": the peak ZMP excursion (what
posture-gym reported before), the number of steps with the ZMP off the foot, and the
tipping and sliding impulses of :mod:`posture_gym.control.feasibility` at its default thresholds.
The thresholds are also scanned on the even-numbered controllers and checked on the odd.

    python benchmarks/feasibility_agreement.py [--per-cell 16] [--seed 11]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from posture_gym.control.discretization import discretize
from posture_gym.control.feasibility import Feasibility, FeasibilityPenalty, contact_impulses
from posture_gym.control.ilqr import ILQR
from posture_gym.control.policy import Plan
from posture_gym.control.replay import replay
from posture_gym.objectives import evaluate
from posture_gym.tuning.problem import PostureProblem, weight_bounds
from posture_gym.twin.replay import replay_in_twin


def collect(per_cell: int, seed: int) -> dict[str, np.ndarray]:
    problem = PostureProblem(record_history=False)
    model = problem.model
    rng = np.random.default_rng(seed)
    default = Feasibility()
    cols: dict[str, list] = {k: [] for k in ("stands", "fell", "excursion", "steps_out", "tip", "slide")}
    for penalty, r_max, iterations in itertools.product((0.0, 1e3, 1e5), (1e-5, 1e-3, 1e-2, 3e-2), (3, 20)):
        terms = [FeasibilityPenalty(model, Feasibility(weight=penalty))] if penalty else []
        ilqr = ILQR(discretize(model, problem.dt, "euler"), problem.horizon, 1.0, 2.0, cost_terms=terms)
        lo, hi = weight_bounds(model.n, (3000.0, 5.0, r_max))
        W = rng.uniform(lo, hi, (per_cell, 3 * model.n))
        x0 = np.tile(problem.x0, (per_cell, 1))
        res = ilqr.solve(x0, W, max_iter=iterations, tol=1e-6 if iterations > 3 else None)
        plan = Plan.from_result(res, ilqr.limits, "closed")
        traj = replay(model, plan, x0, problem.horizon, problem.dt)
        obj = evaluate(traj, model)
        trial = replay_in_twin(model, plan, problem.push, problem.horizon, problem.dt)
        tip, slide = contact_impulses(model, traj.x, traj.u, problem.dt, default.zmp_margin, default.friction)
        with np.errstate(all="ignore"):
            z = traj.zmp(model)
        out = (z < -model.foot_heel) | (z > model.foot_toe) | ~np.isfinite(z)
        cols["stands"].append(trial.stands)
        cols["fell"].append(obj.fell)
        cols["excursion"].append(obj.zmp_excursion)
        cols["steps_out"].append(out.sum(axis=1))
        cols["tip"].append(tip)
        cols["slide"].append(slide)
    return {k: np.concatenate(v) for k, v in cols.items()}


def score(pred: np.ndarray, stands: np.ndarray) -> str:
    agree = (pred == stands).mean()
    precision = (pred & stands).sum() / max(1, pred.sum())
    missed = (~pred & stands).sum()
    return f"{agree:6.1%} | {pred.sum():4d} | {precision:6.1%} | {missed:4d}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-cell", type=int, default=16, help="controllers per setting (24 settings)")
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    started = time.perf_counter()
    d = collect(args.per_cell, args.seed)
    stands, ok = d["stands"], ~d["fell"]
    f = Feasibility()
    print(
        f"{len(stands)} controllers, {stands.sum()} stand in the twin "
        f"({time.perf_counter() - started:.0f} s)\n"
    )
    print("| measure (feasible if ...) | agreement | called feasible | of them stand | standing missed |")
    print("|---|---|---|---|---|")
    for name, pred in (
        ("peak ZMP excursion = 0", d["excursion"] <= 0),
        ("peak ZMP excursion <= 0.1 m", d["excursion"] <= 0.1),
        ("peak ZMP excursion <= 0.5 m", d["excursion"] <= 0.5),
        ("ZMP off the foot on <= 10 steps", d["steps_out"] <= 10),
        (f"tipping impulse <= {f.tip_impulse:g} m s", d["tip"] <= f.tip_impulse),
        (
            f"tipping <= {f.tip_impulse:g} m s and sliding <= {f.slide_impulse:g} s (default G)",
            (d["tip"] <= f.tip_impulse) & (d["slide"] <= f.slide_impulse),
        ),
    ):
        print(f"| {name} | {score(pred & ok, stands)} |")
    train = np.arange(len(stands)) % 2 == 0
    best = max(
        (((((d["tip"] <= a) & (d["slide"] <= b) & ok) == stands)[train].mean(), a, b)
         for a in (1e-3, 2e-3, 3e-3, 5e-3, 7e-3, 1e-2) for b in (1e-3, 3e-3, 1e-2, 3e-2, 1e-1)),
    )  # fmt: skip
    _, a, b = best
    pred = (d["tip"] <= a) & (d["slide"] <= b) & ok
    print(
        f"\nthresholds fitted on the even controllers: tipping {a:g} m s, sliding {b:g} s; "
        f"agreement {(pred == stands)[train].mean():.1%} on them, {(pred == stands)[~train].mean():.1%} "
        "on the odd (held out)"
    )


if __name__ == "__main__":
    main()
