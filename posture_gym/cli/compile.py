"""``posture-gym compile``: compile every kernel ahead of use, with a progress bar.

See :mod:`posture_gym.experiments.compilation`.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numba

from posture_gym.cli.arguments import positive
from posture_gym.cli.commands import COMMANDS
from posture_gym.experiments.compilation import PATHS, compile_paths, default_jobs


def cmd_compile(args: argparse.Namespace) -> int:
    if args.list:
        if args.paths:
            raise ValueError("--list lists every path: leave out the path names")
        for path in PATHS.values():
            print(f"{path.name:12s} {path.description}")
        return 0
    start = time.perf_counter()
    done = compile_paths(args.paths or None, progress=not args.quiet, jobs=args.jobs)
    wall = time.perf_counter() - start
    if args.json:  # a parallel compilation's helper process reports to its parent
        print(json.dumps([p.to_json() for p in done]))
        return 0
    total = sum(p.seconds for p in done)
    for p in done:
        kernels = len(p.compiled)
        what = f"{kernels} kernel{'s' if kernels != 1 else ''} compiled" if kernels else "nothing to compile"
        print(f"{p.path:12s} {p.seconds:6.1f} s  {what}")
        if args.verbose:
            for c in sorted(p.compiled, key=lambda c: -c.seconds):
                print(f"    {c.seconds:6.2f} s  {c.kernel}")
    jobs = (
        f" in {args.jobs} processes ({total:.1f} s of compiling)" if args.jobs > 1 and len(done) > 1 else ""
    )
    print(f"{'total':12s} {wall:6.1f} s{jobs}")
    if numba.config.DISABLE_JIT:
        print("NUMBA_DISABLE_JIT is set: the kernels run as Python and nothing compiles")
    return 0


def add_parser(sub: Any) -> None:
    parser = sub.add_parser(
        "compile",
        help=COMMANDS["compile"],
        description="Run each path of the package once on a small input, so that its compiled "
        "kernels are on disk before their first real use.",
    )
    parser.add_argument(
        "paths", nargs="*", metavar="PATH", help=f"paths to compile (default: all): {', '.join(PATHS)}"
    )
    parser.add_argument("--list", action="store_true", help="list the paths and exit")
    parser.add_argument("--verbose", action="store_true", help="also list each kernel compiled and its time")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--jobs",
        type=positive(int, "--jobs", upper=64),
        default=default_jobs(),
        metavar="N",
        help="processes compiling at once, 1-64 (default: the cores available, here %(default)s)",
    )
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    parser.set_defaults(run=cmd_compile)
