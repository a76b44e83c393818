"""First use on an empty numba cache: this tree against a reference commit, side by side in one run.

Each measurement is a fresh process with an empty ``NUMBA_CACHE_DIR``, this tree or the
reference's (a git worktree, as in ``benchmarks/batch_major.py``) on ``PYTHONPATH``,
in interleaved rounds (median counts). Measured: the first ``gym.make``, ``reset`` and
``step`` of FourLinkImpulse-v0 (the issue's goal: within 3 s), and with ``--reproduce``
the first ``posture-gym reproduce`` on its defaults (slow: minutes). For this tree it
also lists each kernel's compile time (numba's compile events). With ``--paths``, instead,
``posture-gym compile --jobs 1`` of every path, each path's compile time side by side
(a reference that has the ``compile`` command, e.g. 30f86a2).

    python benchmarks/compile_times.py [--reference 5bf9289] [--rounds 3] [--reproduce]
    python benchmarks/compile_times.py --paths --reference 30f86a2 [--rounds 1]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from posture_gym._reference_tree import reference_tree

ROOT = Path(__file__).resolve().parents[1]
"""The checkout this script belongs to (its package is "ours")."""


def _first_env() -> None:
    """Print the first make, reset and step's times, and the top-level compilations."""
    from numba.core import event

    compiled: list[tuple[str, float]] = []
    depth, start = [0], [0.0]

    class Listener(event.Listener):
        def on_start(self, ev):
            if depth[0] == 0:
                start[0] = time.perf_counter()
            depth[0] += 1

        def on_end(self, ev):
            depth[0] -= 1
            if depth[0] == 0:
                compiled.append((ev.data["dispatcher"].py_func.__qualname__, time.perf_counter() - start[0]))

    event.register("numba:compile", Listener())
    t0 = time.perf_counter()
    import gymnasium as gym

    import posture_gym  # noqa: F401

    t1 = time.perf_counter()
    env = gym.make("FourLinkImpulse-v0")
    t2 = time.perf_counter()
    env.reset(seed=0)
    t3 = time.perf_counter()
    env.step(env.action_space.sample())
    t4 = time.perf_counter()
    times = {"import": t1 - t0, "make": t2 - t1, "reset": t3 - t2, "step": t4 - t3}
    episode(env, 1000)
    times["1000 more steps"] = time.perf_counter() - t4
    times["compiled kernel in use"] = until_compiled(env) - t0
    print(json.dumps({"times": times, "compiled": compiled}))


def episode(env, steps: int) -> None:
    """``steps`` steps of no torque, a new episode whenever one ends."""
    action = np.zeros(env.action_space.shape, env.action_space.dtype)
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()


def until_compiled(env) -> float:
    """Step until the env's step runs compiled (this tree's first use runs it interpreted
    while it compiles in the background: ``posture_gym.kernels.first_use``); the time then.
    The reference compiles in the first call, so it is compiled after the first step."""
    import posture_gym.task as task

    step = getattr(task, "ENV_STEP_ONE", None) or getattr(task, "ENV_STEP", None)  # the single env's
    deadline = time.perf_counter() + 300.0
    while step is not None and not step.compiled:
        if time.perf_counter() > deadline:
            raise SystemExit("the env's step still runs interpreted after 300 s")
        episode(env, 100)
    return time.perf_counter()


def run_fresh(tree: Path, what: str) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": cache}
        env["POSTURE_GYM_COMPILE_NOTICE"] = "0"
        if what == "env":
            cmd = [sys.executable, str(Path(__file__).resolve()), "--child"]
            out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=True)
            return json.loads(out.stdout.strip().splitlines()[-1])
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            cmd = [sys.executable, "-m", "posture_gym.cli", "reproduce", "--out", folder, "--quiet"]
            subprocess.run(cmd, env=env, cwd=tree, capture_output=True, check=True)
            return {"times": {"reproduce": time.perf_counter() - start}, "compiled": []}


def compile_paths_fresh(tree: Path) -> dict[str, float]:
    """Each path's compile time (s) of ``posture-gym compile --jobs 1`` in ``tree`` on an
    empty cache, and the whole run's under ``"all paths, one process"``."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": cache}
        cmd = [sys.executable, "-m", "posture_gym.cli", "compile", "--quiet", "--jobs", "1", "--json"]
        start = time.perf_counter()
        out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
        wall = time.perf_counter() - start
    if out.returncode:
        raise SystemExit(
            f"{tree}: posture-gym compile failed (a tree without the command?):\n{out.stderr[-500:]}"
        )
    paths = {p["path"]: p["seconds"] for p in json.loads(out.stdout.strip().splitlines()[-1])}
    return {**paths, "all paths, one process": wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", default="5bf9289", help="the commit to compare against")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--reproduce", action="store_true", help="also time a first reproduce (minutes)")
    parser.add_argument("--paths", action="store_true", help="each compile path's time instead")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    if args.child:
        _first_env()
        return
    trees = {"ours": ROOT, "reference": reference_tree(args.reference, ROOT)}
    if args.paths:
        runs: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                runs[name].append(compile_paths_fresh(tree))
        print(f"reference: {args.reference}; empty numba cache; median of {args.rounds} interleaved rounds\n")
        print("| path | ours, s | reference, s | ours / reference |")
        print("|---|---|---|---|")
        for key in runs["ours"][0]:
            if all(key in r for r in runs["reference"]):
                ours = statistics.median(r[key] for r in runs["ours"])
                ref = statistics.median(r[key] for r in runs["reference"])
                print(
                    f"| {key} | {ours:.1f} | {ref:.1f} | {ours / ref:.2f} |"
                    if ref
                    else f"| {key} | {ours:.1f} | {ref:.1f} | n/a |"
                )
        return
    whats = ["env", "reproduce"] if args.reproduce else ["env"]
    results: dict[tuple[str, str], list[dict]] = {}
    for _ in range(args.rounds):
        for what in whats:
            for name, tree in trees.items():
                results.setdefault((name, what), []).append(run_fresh(tree, what))
    print(f"reference: {args.reference}; empty numba cache; median of {args.rounds} interleaved rounds\n")
    print("| first use | ours, s | reference, s | ours / reference |")
    print("|---|---|---|---|")
    for what in whats:
        keys = results[("ours", what)][0]["times"]
        for key in keys:
            ours = statistics.median(r["times"][key] for r in results[("ours", what)])
            ref = statistics.median(r["times"][key] for r in results[("reference", what)])
            print(f"| {key} | {ours:.2f} | {ref:.2f} | {ours / ref:.2f} |")
        if what == "env":
            first = ("import", "make", "reset", "step")
            ours = statistics.median(sum(r["times"][k] for k in first) for r in results[("ours", what)])
            ref = statistics.median(sum(r["times"][k] for k in first) for r in results[("reference", what)])
            print(f"| import + make + reset + step | {ours:.2f} | {ref:.2f} | {ours / ref:.2f} |")
    for name in trees:
        print(f"\n{name}: kernels compiled by the first make, reset and step (last round)")
        for kernel, seconds in sorted(results[(name, "env")][-1]["compiled"], key=lambda c: -c[1]):
            print(f"  {seconds:6.2f} s  {kernel}")


if __name__ == "__main__":
    main()
