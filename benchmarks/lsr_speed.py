"""The kernels built without LLVM's Loop Strength Reduction against with it, side by side in one process.

``posture_gym/kernels/codegen.py`` compiles our kernels without LSR (a fifth of their
compile time). This checks what it costs at run time: each of the solver's and the env's
large kernels is built twice in this process, with LSR (``POSTURE_GYM_LSR=1`` while it
compiles) and without, and both builds are called alternately on the same inputs,
captured from a real call (a 3-iteration ILQR solve of 128 problems, the vector env of
4,096 robots, a 4-problem solve for the per-problem sweep). Printed: the best and the
median time of each, and the ratios without / with.

    python benchmarks/lsr_speed.py [--calls 31]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numpy as np
from numba import njit

import posture_gym  # noqa: F401 (registers the envs)
from posture_gym.control.discretization import discretize
from posture_gym.control.ilqr import ILQR
from posture_gym.kernels import codegen
from posture_gym.kernels import ilqr_blocks as ib
from posture_gym.kernels import riccati as R
from posture_gym.kernels import task as kt
from posture_gym.kernels.first_use import in_process
from posture_gym.model import FourLinkModel

KERNELS = {
    "block sweep (sweep_block)": (R, "sweep_block"),
    "per-problem sweep (sweep_each)": (R, "sweep_each"),
    "line-search rollouts (feedback_rollout_range)": (ib, "feedback_rollout_range"),
    "Euler Jacobians (euler_jacobians_range)": (ib, "euler_jacobians_range"),
    "vector env step (env_step_parallel)": (kt, "env_step_parallel"),
}


def captured_inputs() -> dict[str, tuple]:
    """The largest call's arguments of each kernel in :data:`KERNELS`, copied."""
    captured: dict[str, tuple] = {}
    originals = {name: getattr(module, attr) for name, (module, attr) in KERNELS.items()}

    def spy(name: str):
        def call(*args):
            size = sum(a.size for a in args if isinstance(a, np.ndarray))
            if name not in captured or size > captured[name][0]:
                captured[name] = (size, tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args))
            return originals[name](*args)

        return call

    for name, (module, attr) in KERNELS.items():
        setattr(module, attr, spy(name))
    try:
        with in_process():
            model = FourLinkModel()
            x0, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
            rng = np.random.default_rng(0)
            W = np.column_stack(
                [rng.uniform(0, 3000, (128, 4)), rng.uniform(0, 5, (128, 4)), rng.uniform(0, 1e-5, (128, 4))]
            )
            solver = ILQR(discretize(model, 0.01), horizon=500, running_scale=0.01, terminal_scale=1.0)
            solver.solve(np.tile(x0, (128, 1)), W, max_iter=3)
            solver.solve(np.tile(x0, (4, 1)), W[:4], max_iter=3)  # per-problem sweeps
            # the ILQR's backward pass linearises the Euler step itself; a linearisation of as many rows
            solver.dynamics.linearize(np.broadcast_to(x0, (128, 500, 8)), np.zeros((128, 500, 4)))
            envs = gym.make_vec("FourLinkImpulse-v0", num_envs=4096, vectorization_mode="vector_entry_point")
            envs.reset(seed=0)
            for _ in range(3):
                envs.step(np.zeros((4096, 4), np.float32))
            envs.close()
    finally:
        for name, (module, attr) in KERNELS.items():
            setattr(module, attr, originals[name])
    return {name: args for name, (_, args) in captured.items()}


def fresh(args: tuple) -> list:
    return [a.copy() if isinstance(a, np.ndarray) else a for a in args]


def build(name: str, keep_lsr: bool, args: tuple):
    """A fresh build of kernel ``name`` (not cached), compiled by a first call on ``args``
    with or without LSR."""
    module, attr = KERNELS[name]
    kernel = getattr(module, attr)
    options = {k: v for k, v in kernel.targetoptions.items() if k != "nopython"}
    copy = njit(**{**options, "cache": False})(kernel.py_func)
    previous = os.environ.get(codegen.KEEP_VARIABLE)
    os.environ[codegen.KEEP_VARIABLE] = "1" if keep_lsr else "0"
    try:
        copy(*fresh(args))
    finally:
        if previous is None:
            del os.environ[codegen.KEEP_VARIABLE]
        else:
            os.environ[codegen.KEEP_VARIABLE] = previous
    return copy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=31, help="timed calls of each build")
    args = parser.parse_args()
    inputs = captured_inputs()
    print("| kernel | without LSR, best ms | with LSR, best ms | without / with, best | median |")
    print("|---|---|---|---|---|")
    for name in KERNELS:
        builds = {keep: build(name, keep, inputs[name]) for keep in (False, True)}
        times: dict[bool, list[float]] = {False: [], True: []}
        for _ in range(args.calls):
            for keep in (False, True):
                call = fresh(inputs[name])
                start = time.perf_counter()
                builds[keep](*call)
                times[keep].append(time.perf_counter() - start)
        best = {k: min(v) for k, v in times.items()}
        median = {k: statistics.median(v) for k, v in times.items()}
        print(
            f"| {name} | {best[False] * 1e3:.3f} | {best[True] * 1e3:.3f} | "
            f"{best[False] / best[True]:.3f} | {median[False] / median[True]:.3f} |"
        )


if __name__ == "__main__":
    main()
