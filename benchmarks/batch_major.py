"""The batch-major env kernels against the per-robot ones they replaced, side by side in one run.

The reference is an earlier commit of this repository (default: the last one with the
per-robot env step), checked out into a git worktree beside this one; each measurement
runs in a fresh process with that tree or this one on ``PYTHONPATH`` and its own numba
cache (warmed before the timing), in interleaved rounds so that the shared machine's
noise hits both alike; the median of the rounds counts. Measured: the native vector
env's env-steps/s at several batch sizes, the single env's steps/s and Gymnasium's
Acrobot-v1 beside it, and one batched ILQR solve of 50, 500 and 5000 problems (3
iterations; ``benchmarks/ilqr_speed.py``'s (a), best of the round's repeats). GFLOP/s
counts :func:`env_step_flops` per env-step and 4 MFLOP per ILQR iteration of a problem.

Also the per-robot paths, which the vector env and the Euler ILQR do not take (an
inlining change once made them 1.2-1.9x slower while the tables above held still): a
population's objectives (``PostureProblem`` on the paper's defaults, 50 individuals, one
pymoo ``evaluate``), the RK4 scheme's linearisation of 200 robots, and the single env
with 10 RK4 substeps a step (a reference without one of them prints n/a).

With ``--rl``, also PPO's training speed (posture-gym's settings, 16 robots, 50,000 steps,
PyTorch on one thread as ``OMP_NUM_THREADS=1`` asks) beside a process that keeps one core
busy (another seed's run, a test worker), and PyTorch's thread count after it: the
vector env's pool of pushed starts steps its robots over numba's threads, whose start
set PyTorch's count to numba's.

    python benchmarks/batch_major.py [--reference 5bf9289] [--rounds 5] [--seconds 1.0] [--no-ilqr] [--rl]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from posture_gym._reference_tree import reference_tree

ROOT = Path(__file__).resolve().parents[1]
"""The checkout this script belongs to (its package is "ours")."""

SIZES = (64, 1024, 4096, 16384)
POPULATIONS = (50, 500, 5000)
PER_ROBOT = {
    "objectives": (50, "a population's objectives (PostureProblem, defaults), 50 individuals"),
    "rk4-linearize": (200, "RK4 linearisation, 200 robots"),
    "single-10": (1, "single env, 10 RK4 substeps a step"),
}
"""The per-robot measurements: their size and their row in the table."""
ILQR_FLOP = 3 * 4e6
"""FLOP of one problem's 3-iteration solve (``benchmarks/ilqr_speed.py``: 4 MFLOP an iteration)."""


def env_step_flops(n: int = 4) -> int:
    """Floating-point operations of one env step of an ``n``-link chain, counted from the
    kernels' loops (an add, a multiply, a divide or a square root each one; the sincos
    polynomial 27 per angle):

    * per RK4 stage: angles 3n, sincos 27n, ``M_abs`` 2n(n-1), the right-hand side
      6n^2 + 8n, Cholesky n^3/3 + 2n, the two triangular solves 2n^2, accelerations and
      reaction 5n, the stage update 4n;
    * four stages, the RK4 sum 12n, and the step's tail (fall test 30n, centre of mass
      4n, reward 5n).
    """
    angles, matrix, rhs = 3 * n + 27 * n, 2 * n * (n - 1), 6 * n * n + 8 * n
    stage = angles + matrix + rhs + n**3 // 3 + 2 * n + 2 * n * n + 5 * n + 4 * n
    return 4 * stage + 12 * n + 30 * n + 4 * n + 5 * n


def _child(kind: str, size: int, seconds: float) -> None:
    """Print the rate of one measurement (run in a fresh process)."""
    import gymnasium as gym
    import numpy as np

    import posture_gym  # noqa: F401

    if kind == "ilqr":  # ilqr_speed.py's (a): one batched solve of ``size`` problems, 3 iterations
        from posture_gym.control.discretization import discretize
        from posture_gym.control.ilqr import ILQR
        from posture_gym.model import FourLinkModel

        x0, _ = gym.make("FourLinkImpulse-v0").reset(seed=0)
        rng = np.random.default_rng(0)
        weights = np.column_stack(
            [rng.uniform(0, 3000, (size, 4)), rng.uniform(0, 5, (size, 4)), rng.uniform(0, 1e-5, (size, 4))]
        )
        solver = ILQR(discretize(FourLinkModel(), 0.01), horizon=500, running_scale=0.01, terminal_scale=1.0)
        X0 = np.tile(x0, (size, 1))
        solver.solve(X0[:2], weights[:2], max_iter=3)
        solver.solve(X0, weights, max_iter=3)  # compiled or loaded before the timing
        best, start = np.inf, time.perf_counter()
        while time.perf_counter() - start < seconds or best == np.inf:
            t = time.perf_counter()
            solver.solve(X0, weights, max_iter=3)
            best = min(best, time.perf_counter() - t)
        print(json.dumps(size / best))  # problems solved per second
        return
    if kind in ("objectives", "rk4-linearize"):
        print(json.dumps(_per_robot_rate(kind, size, seconds)))
        return
    if kind == "ppo":  # --rl: PPO's env-steps/s on one torch thread, and torch's threads after
        import tempfile as tf

        import torch

        from posture_gym import rl

        torch.get_num_threads()  # set up from OMP_NUM_THREADS=1 before the env's first reset
        with tf.TemporaryDirectory() as out:
            start = time.perf_counter()
            rl.train("ppo", size, Path(out), seed=0)
            print(json.dumps([size / (time.perf_counter() - start), torch.get_num_threads()]))
        return
    if kind == "vector":
        envs = gym.make_vec("FourLinkImpulse-v0", num_envs=size, vectorization_mode="vector_entry_point")
        actions = np.random.default_rng(0).uniform(-0.2, 0.2, (16, size, 4)).astype(np.float32)
        envs.reset(seed=0)
        envs.step(actions[0])  # compiled or loaded before the timing
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            envs.step(actions[steps % 16])
            steps += 1
        print(json.dumps(steps * size / (time.perf_counter() - start)))
        return
    if kind == "acrobot":
        env = gym.make("Acrobot-v1")
    else:  # "single", or "single-10": 10 RK4 substeps a step
        env = gym.make("FourLinkImpulse-v0", **({"substeps": 10} if kind == "single-10" else {}))
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(256)]
    env.reset(seed=0)
    env.step(actions[0])
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        steps += len(actions)
    print(json.dumps(steps / (time.perf_counter() - start)))


def _per_robot_rate(kind: str, size: int, seconds: float) -> float | None:
    """Individuals or robots per second of a population's objectives or the RK4
    linearisation, the best of repeats over ``seconds``; None where the tree lacks the API."""
    import numpy as np

    rng = np.random.default_rng(0)
    try:  # each measurement needs only its own API
        if kind == "objectives":
            from posture_gym.tuning.problem import PostureProblem
        else:
            from posture_gym.control import discretize
            from posture_gym.model import FourLinkModel
    except ImportError:
        return None
    if kind == "objectives":
        problem = PostureProblem()
        X = rng.uniform(problem.xl, problem.xu, (size, problem.n_var))

        def run():
            problem.evaluate(X)
    else:
        model = FourLinkModel()
        scheme = discretize(model, 0.01, "rk4")
        X = np.tile(model.upright_state, (size, 1)) + rng.normal(0.0, 0.1, (size, 2 * model.n))
        U = rng.normal(0.0, 50.0, (size, model.n))

        def run():
            scheme.linearize(X, U)

    run()  # compiled or loaded before the timing
    best, start = np.inf, time.perf_counter()
    while time.perf_counter() - start < seconds or best == np.inf:
        t = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t)
    return size / best


def cache_dir(tree: Path) -> Path:
    """The tree's numba cache, one per content of its sources: numba's cache checks only
    a kernel's own file, so a kernel cached before a helper in another file changed keeps
    the old helper's code (a stale cache once made this tree's per-robot paths look 1.5-2x
    slower than they were)."""
    digest = hashlib.sha256()
    for source in sorted((tree / "posture_gym").rglob("*.py")):
        digest.update(source.read_bytes())
    return tree / ".numba-cache" / digest.hexdigest()[:16]


def measure(tree: Path, kind: str, size: int, seconds: float) -> float | list[float]:
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(cache_dir(tree))}
    env["POSTURE_GYM_COMPILE_NOTICE"] = "0"
    if kind == "ppo":
        env["OMP_NUM_THREADS"] = "1"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", kind, str(size), str(seconds)]
    out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def beside_a_busy_core(tree: Path, steps: int) -> list[float]:
    """:func:`measure` of PPO's training while another process keeps a core busy."""
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        return measure(tree, "ppo", steps, 0.0)
    finally:
        busy.kill()
        busy.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", default="5bf9289", help="the commit to compare against")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    parser.add_argument("--no-ilqr", action="store_true", help="the envs only (the ILQR takes most time)")
    parser.add_argument("--rl", action="store_true", help="also PPO's training beside a busy core")
    parser.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    if args.child:
        _child(args.child[0], int(args.child[1]), float(args.child[2]))
        return
    trees = {"ours": ROOT, "reference": reference_tree(args.reference, ROOT)}
    cases = [("vector", s) for s in SIZES] + [("single", 1)]
    cases += [(kind, size) for kind, (size, _) in PER_ROBOT.items()]
    if not args.no_ilqr:
        cases += [("ilqr", p) for p in POPULATIONS]
    for tree in trees.values():  # compile (or load) every kernel before any timing
        for kind, size in cases:
            measure(tree, kind, size, 0.05)
    rates: dict[tuple[str, str, int], list] = {}
    if args.rl:
        for tree in trees.values():
            measure(tree, "ppo", 1000, 0.0)  # compiled or loaded before the timing
    for _ in range(args.rounds):
        if args.rl:
            for name, tree in trees.items():
                rates.setdefault((name, "ppo", 50_000), []).append(beside_a_busy_core(tree, 50_000))
        for kind, size in cases:
            for name, tree in trees.items():
                rates.setdefault((name, kind, size), []).append(measure(tree, kind, size, args.seconds))
        rates.setdefault(("acrobot", "acrobot", 1), []).append(measure(ROOT, "acrobot", 1, args.seconds))
    ppo = {k: rates.pop(k) for k in list(rates) if k[1] == "ppo"}
    med = {k: None if None in v else statistics.median(v) for k, v in rates.items()}
    flops = env_step_flops()
    print(f"reference: {args.reference}; median of {args.rounds} rounds, interleaved; {flops} FLOP/env-step")
    print()
    print("| native vector env, robots | ours, env-steps/s | GFLOP/s | reference | ours / reference |")
    print("|---|---|---|---|---|")
    for size in SIZES:
        ours, ref = med[("ours", "vector", size)], med[("reference", "vector", size)]
        print(f"| {size} | {ours:,.0f} | {ours * flops / 1e9:.1f} | {ref:,.0f} | {ours / ref:.2f} |")
    single, ref_single = med[("ours", "single", 1)], med[("reference", "single", 1)]
    acro = med[("acrobot", "acrobot", 1)]
    print("\n| single env (gym.make, random actions) | steps/s | vs Acrobot-v1 |")
    print("|---|---|---|")
    print(f"| FourLinkImpulse-v0, ours | {single:,.0f} | {single / acro:.2f} |")
    print(f"| FourLinkImpulse-v0, reference | {ref_single:,.0f} | {ref_single / acro:.2f} |")
    print(f"| Acrobot-v1 | {acro:,.0f} | 1.00 |")
    print("\n| per-robot path | ours, per s | reference, per s | ours / reference (speed) |")
    print("|---|---|---|---|")
    for kind, (size, row) in PER_ROBOT.items():
        ours, ref = med[("ours", kind, size)], med[("reference", kind, size)]
        ratio = "n/a" if ours is None or ref is None else f"{ours / ref:.2f}"
        ours_s, ref_s = ("n/a" if r is None else f"{r:,.0f}" for r in (ours, ref))
        print(f"| {row} | {ours_s} | {ref_s} | {ratio} |")
    if ppo:
        print("\n| PPO, 16 robots, 50,000 steps, beside a busy core | env-steps/s | torch threads after |")
        print("|---|---|---|")
        for name in trees:
            runs = ppo[(name, "ppo", 50_000)]
            threads = sorted({int(t) for _, t in runs})
            print(f"| {name} | {statistics.median(r for r, _ in runs):,.0f} | {threads} |")
        ours, ref = (statistics.median(r for r, _ in ppo[(n, "ppo", 50_000)]) for n in trees)
        print(f"ours / reference (speed): {ours / ref:.2f}")
    if args.no_ilqr:
        return
    print("\n| ILQR population, 3 iterations | ours, s | GFLOP/s | reference, s | ours / reference (time) |")
    print("|---|---|---|---|---|")
    for size in POPULATIONS:
        ours, ref = size / med[("ours", "ilqr", size)], size / med[("reference", "ilqr", size)]
        print(f"| {size} | {ours:.4f} | {size * ILQR_FLOP / ours / 1e9:.2f} | {ref:.4f} | {ours / ref:.2f} |")


if __name__ == "__main__":
    main()
