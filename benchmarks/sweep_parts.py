"""Where the block sweep's time goes: each step's parts timed alone, per lane and step.

:func:`posture_gym.kernels.riccati_blocks.sweep_block` runs five parts a step over a
block of ``L`` problems (lanes): the gather of the step's inputs from the problem-major
arrays into the lanes, the cost's derivatives among them as the start of the quadratic
model (``_gather``, with ``A`` and ``B``: the path of dynamics other than the chain's
Euler step, whose Jacobians the sweep computes itself in ``_euler_jacobians``, not timed
here), the quadratic model (``_expand``: about 200 sums of eight products, two
lane loops each), the clamping rule's factor (``_clamped``), the gains (``_gains``) and
the value function (``_value``). Here each runs ``--repeats`` times in a compiled loop on
random inputs of the ILQR's shapes (8 states, 4 controls, 500 steps, constant cost
Hessians as the paper's cost has them), at each lane count asked for, and prints
microseconds per lane and step: a diagnosis, not a comparison (the sweep's speed against
the per-problem sweep and crocoddyl is in ``ilqr_speed.py`` and ``batch_major.py``). The
loops compile at each run: numba's cache would not see a cached loop's callees change.

    python benchmarks/sweep_parts.py [--lanes 25 128] [--repeats 2000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

from posture_gym.kernels import riccati_blocks as rb

N_STATES, N_CONTROLS, STEPS = 8, 4, 500
MAX_LANES = 1024


@njit
def _gather_loop(repeats, A, B, lx, lu, gaps, U, Hxx, Huu, Hux, a, b, g, u, Qx, Qu, Qxx, Quu, Qux):
    for r in range(repeats):
        k = STEPS - 1 - r % STEPS
        L = a.shape[2]
        rb._gather(0, L, k, A, B, True, lx, lu, gaps, U, Hxx, Huu, Hux, a, b, g, u, Qx, Qu, Qxx, Quu, Qux)


@njit
def _expand_loop(repeats, V, v, a, b, g, vn, VA, VB, Qx, Qu, Qxx, Quu, Qux):
    for _ in range(repeats):
        rb._expand(V, v, a, b, g, vn, VA, VB, Qx, Qu, Qxx, Quu, Qux)


@njit
def _clamped_loop(repeats, u, Qu, Quu, lb, ub, reg, free, chol, inv_diag, kb, t):
    for _ in range(repeats):
        rb._clamped(u, Qu, Quu, lb, ub, True, reg, free, chol, inv_diag, kb, t)


@njit
def _gains_loop(repeats, chol, inv_diag, free, Qux, Kb, rhs, t):
    for _ in range(repeats):
        rb._gains(chol, inv_diag, free, Qux, Kb, rhs, t)


@njit
def _value_loop(repeats, Qx, Qu, Qxx, Quu, Qux, Kb, kb, exact, V, v, dd1, dd2, t):
    for _ in range(repeats):
        rb._value(Qx, Qu, Qxx, Quu, Qux, Kb, kb, exact, False, V, v, dd1, dd2, t)


def _inputs(lanes: int, seed: int = 0) -> dict[str, tuple]:
    """Each part's loop and arguments for a block of ``lanes`` problems."""
    n, m, L = N_STATES, N_CONTROLS, lanes
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(L, STEPS, n, n)) * 0.1 + np.eye(n)
    B = rng.normal(size=(L, STEPS, n, m)) * 0.1
    lx, lu = rng.normal(size=(L, STEPS + 1, n)), rng.normal(size=(L, STEPS, m))
    lxx, luu = np.tile(np.eye(n), (L, 2, 1, 1)), np.tile(np.eye(m), (L, 1, 1, 1)) * 10.0
    lux, gaps, U = np.zeros((L, 1, m, n)), rng.normal(size=(L, STEPS, n)) * 1e-3, np.zeros((L, STEPS, m))
    V, v = np.tile(np.eye(n)[:, :, None], (1, 1, L)), rng.normal(size=(n, L))
    a, b, g, u = np.empty((n, n, L)), np.empty((m, n, L)), np.empty((n, L)), np.empty((m, L))
    Qx, Qu, Qxx = np.empty((n, L)), np.empty((m, L)), np.empty((n, n, L))
    Quu, Qux = np.empty((m, m, L)), np.empty((m, n, L))
    vn, VA, VB = np.empty((n, L)), np.empty((n, n, L)), np.empty((m, n, L))
    lb, ub = np.full(m, -500.0), np.full(m, 500.0)
    reg, free = np.full(L, 1e-6), np.ones((m, L), dtype=np.bool_)
    chol, inv_diag, kb, t = np.empty((m, m, L)), np.empty((m, L)), np.empty((m, L)), np.empty(L)
    Kb, rhs, exact = np.empty((m, n, L)), np.empty((m, L)), np.zeros(L, dtype=np.bool_)
    dd1, dd2 = np.zeros(L), np.zeros(L)
    Hxx, Huu, Hux = np.empty((n, n, L)), np.empty((m, m, L)), np.empty((m, n, L))
    rb._hessians(0, L, 0, 0, lxx, luu, lux, Hxx, Huu, Hux)  # constant: once a sweep
    gather = (A, B, lx, lu, gaps, U, Hxx, Huu, Hux, a, b, g, u, Qx, Qu, Qxx, Quu, Qux)
    _gather_loop(1, *gather)  # the parts after it read a real step's model
    return {
        "gather": (_gather_loop, gather),
        "expand": (_expand_loop, (V, v, a, b, g, vn, VA, VB, Qx, Qu, Qxx, Quu, Qux)),
        "clamped": (_clamped_loop, (u, Qu, Quu, lb, ub, reg, free, chol, inv_diag, kb, t)),
        "gains": (_gains_loop, (chol, inv_diag, free, Qux, Kb, rhs, t)),
        "value": (_value_loop, (Qx, Qu, Qxx, Quu, Qux, Kb, kb, exact, V, v, dd1, dd2, t)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    parser.add_argument("--lanes", type=int, nargs="+", default=[25, 128], help="block widths (problems)")
    parser.add_argument("--repeats", type=int, default=2000, help="steps a timing")
    parser.add_argument("--rounds", type=int, default=3, help="timings a part (the median counts)")
    args = parser.parse_args()
    if min(args.lanes) < 1 or args.repeats < 1 or args.rounds < 1:
        parser.error("--lanes, --repeats and --rounds must be positive")
    if max(args.lanes) > MAX_LANES:
        parser.error(f"--lanes at most {MAX_LANES} (the sweep's blocks are {rb.LANES} problems at most)")
    args.lanes = list(dict.fromkeys(args.lanes))
    parts = {lanes: _inputs(lanes) for lanes in args.lanes}
    for lanes in args.lanes:
        for loop, loop_args in parts[lanes].values():
            loop(1, *loop_args)  # compile or load outside the timing
    seconds: dict[tuple[int, str], list[float]] = {}
    for _ in range(args.rounds):  # interleaved: the machine's noise hits every part alike
        for lanes in args.lanes:
            for name, (loop, loop_args) in parts[lanes].items():
                start = time.perf_counter()
                loop(args.repeats, *loop_args)
                seconds.setdefault((lanes, name), []).append(time.perf_counter() - start)
    names = list(parts[args.lanes[0]])
    print(f"us per lane and step, median of {args.rounds} rounds of {args.repeats} steps\n")
    print("| lanes | " + " | ".join(names) + " | all |")
    print("|---" * (len(names) + 2) + "|")
    for lanes in args.lanes:
        us = [statistics.median(seconds[lanes, name]) / args.repeats / lanes * 1e6 for name in names]
        print(f"| {lanes} | " + " | ".join(f"{x:.3f}" for x in us) + f" | {sum(us):.3f} |")


if __name__ == "__main__":
    main()
