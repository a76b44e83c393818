"""How long the ``posture-gym`` command takes to start: this tree against a reference commit,
side by side in one run.

Each measurement is a fresh ``python -m posture_gym ...`` process (kernels cached, wall time
to its exit), this tree or the reference's (a git worktree, as in
``benchmarks/batch_major.py``) on ``PYTHONPATH``, in interleaved rounds (the median counts):
the top-level ``--help``, and a command's own ``--help`` (its flags built, nothing run),
which every run of that command pays before its work starts.

    python benchmarks/cli_start.py [--reference 3e4d66a] [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from posture_gym._reference_tree import reference_tree

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = (["--help"], ["reproduce", "--help"], ["demo", "--help"], ["validate", "--help"])


def seconds(tree: Path, argv: list[str]) -> float:
    """Wall time of one ``python -m posture_gym ARGV`` with ``tree`` on ``PYTHONPATH``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    where = tempfile.gettempdir()  # not a checkout: ``-m`` puts the working directory first on the path
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "posture_gym", *argv], env=env, cwd=where, check=True, capture_output=True
    )
    return time.perf_counter() - start


def check_tree(name: str, tree: Path) -> None:
    """Warm ``tree``'s imports and kernels outside the timing, running every timed command
    once, and ``SystemExit`` unless python takes the package and its ``__main__`` from
    ``tree`` (an editable install elsewhere would fill in a module the tree lacks) and every
    command runs there."""
    env, where = {**os.environ, "PYTHONPATH": str(tree)}, tempfile.gettempdir()
    probe = "import posture_gym, posture_gym.__main__ as m; print(posture_gym.__file__); print(m.__file__)"
    found = subprocess.run([sys.executable, "-c", probe], env=env, cwd=where, capture_output=True, text=True)
    files = found.stdout.split()
    if found.returncode or len(files) != 2 or not all(f.startswith(str(tree)) for f in files):
        got = ", ".join(files) or found.stderr.strip().splitlines()[-1:]
        raise SystemExit(f"{name}: python -m posture_gym does not run from {tree} (it imports {got})")
    for argv in COMMANDS:
        command = [sys.executable, "-m", "posture_gym", *argv]
        ran = subprocess.run(command, env=env, cwd=where, capture_output=True)
        if ran.returncode:
            raise SystemExit(f"{name} ({tree}): `posture-gym {' '.join(argv)}` exits {ran.returncode}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--reference", default="3e4d66a", help="the commit to compare against")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds (the median counts)")
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error("--rounds must be positive")
    trees = {"ours": ROOT, "reference": reference_tree(args.reference, ROOT)}
    for name, tree in trees.items():
        check_tree(name, tree)
    times: dict[tuple[str, str], list[float]] = {}
    for _ in range(args.rounds):
        for argv in COMMANDS:
            for name, tree in trees.items():
                times.setdefault((name, " ".join(argv)), []).append(seconds(tree, argv))
    print(f"reference: {args.reference}; median of {args.rounds} interleaved rounds, wall seconds\n")
    print("| command | ours | reference | ours / reference |")
    print("|---|---|---|---|")
    for argv in COMMANDS:
        key = " ".join(argv)
        ours, ref = (statistics.median(times[name, key]) for name in trees)
        print(f"| `posture-gym {key}` | {ours:.2f} | {ref:.2f} | {ours / ref:.2f} |")


if __name__ == "__main__":
    main()
