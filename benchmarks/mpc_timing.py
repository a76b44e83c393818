"""MPCPolicy against its control period: the wall time of every replan, and what each
horizon and iteration count costs in success on the paper's push and the held-out pushes.

    python benchmarks/mpc_timing.py [--variants 0.5:2 0.5:1 ...] [--simulators model mujoco]
        [--push-mode unactuated|actuated]

For each ``horizon:iterations`` variant of ``MPCPolicy()`` (its other settings the
defaults: contact constraints on, replanning every 10 ms step), one episode per push, in
the chain model and in the MuJoCo twin (by default the paper's reading: joints unactuated
during the push; ``--push-mode actuated``: the controller acts while it lasts), scored as
``compare-controllers`` scores; and, for reference, the one-shot
``ILQRPolicy`` of the same default weights. Prints per variant the replans' median, 99th
percentile and worst wall time (ms) against the 10 ms period, the worst cold start, the
median time of its push observer's update (once a step, before the replan), and the
pushes stood. One process, one thread: what one core of this machine does.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from posture_gym.control import MPCPolicy
from posture_gym.control.mpc import DEFAULT_FEASIBILITY
from posture_gym.push import HELD_OUT_PUSHES, PAPER_PUSH
from posture_gym.tuning import load_policy, score


def stood(policy: object, simulators: list[str], push_mode: str) -> list[str]:
    """One controller's cells: the paper's push stood or not, and the held-out pushes stood,
    in each simulator."""
    cells = []
    for simulator in simulators:
        paper, _, _ = score(policy, [PAPER_PUSH], simulator=simulator, push_mode=push_mode)
        held, _, _ = score(policy, HELD_OUT_PUSHES, simulator=simulator, push_mode=push_mode)
        cells += ["stands" if not paper.fell[0] else "falls", f"{int((~held.fell).sum())}/{len(held.fell)}"]
    return cells


def variant(text: str) -> tuple[float, int]:
    horizon, iterations = text.split(":")
    return float(horizon), int(iterations)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--variants", nargs="+", type=variant, default=[(0.5, 2), (0.5, 1), (0.5, 3), (0.3, 2)]
    )
    parser.add_argument("--simulators", nargs="+", choices=("model", "mujoco"), default=["model", "mujoco"])
    parser.add_argument("--push-mode", choices=("unactuated", "actuated"), default="unactuated")
    args = parser.parse_args()
    MPCPolicy(horizon=0.1).predict(np.array([np.pi / 2, 0, 0, np.pi, 0, 0, 0, 0]))  # compile first

    lines = [
        "| controller | horizon (s) | iterations | replans | median (ms) | p99 (ms) | worst (ms) "
        "| worst cold start (ms) | observer (ms) | "
        + " | ".join(f"{s}: paper's push | {s}: held-out stood" for s in args.simulators)
        + " |",
        "|---|---|---|---|---|---|---|---|---|" + "---|---|" * len(args.simulators),
    ]
    for horizon, iterations in args.variants:
        policy = MPCPolicy(horizon=horizon, iterations=iterations)
        started = time.perf_counter()
        cells = stood(policy, args.simulators, args.push_mode)
        t = policy.timing()
        lines.append(
            f"| MPCPolicy | {horizon:g} | {iterations} | {t['replans']} | {1e3 * t['median']:.2f} "
            f"| {1e3 * t['p99']:.2f} | {1e3 * t['worst']:.2f} | {1e3 * t['start_worst']:.1f} | "
            f"{1e3 * t['observer_median']:.3f} | " + " | ".join(cells) + " |"
        )
        print(
            f"horizon {horizon:g} s, {iterations} iterations: {time.perf_counter() - started:.0f} s",
            flush=True,
        )
    # the one-shot plan of the same weights and constraints, for reference
    one_shot = MPCPolicy(horizon=5.0, period=None, feasibility=DEFAULT_FEASIBILITY)
    cells = stood(one_shot, args.simulators, args.push_mode)
    head = "| one-shot plan (no replanning) | 5 | 3 | 0 | - | - | - | - | - | "
    lines.append(head + " | ".join(cells) + " |")
    try:  # the feasible pick of the docs' reproduction, one-shot, as the tables report it
        pick = load_policy("docs/reproduction/run.json", "Case 1 (belief)", "feasible")
        cells = stood(pick, args.simulators, args.push_mode)
        lines.append(
            "| feasible Case 1 (belief), one-shot ILQRPolicy | 5 | 20 | 0 | - | - | - | - | - | "
            + " | ".join(cells)
            + " |"
        )
    except ValueError as exc:
        print(f"(no reference pick: {exc})")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
