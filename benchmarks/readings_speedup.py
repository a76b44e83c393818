"""The readings search's stage 1 on one Dask worker and on two, in one run: its speed-up.

    python benchmarks/readings_speedup.py [--readings 48] [--samples 40] [--workers 2]

Scores the same ``--readings`` sampled readings (Latin hypercube, seed 1, the built-in
ones left out) on a local cluster of one worker process and then of ``--workers``, each
cluster warmed up first by one reading (its kernels compiled or loaded from the cache), and
checks that both give the same rows. Prints the wall times, the readings per second and the
ratio; the search itself (``posture-gym readings``) prints its own wall time.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from posture_gym.cluster import dask_client
from posture_gym.experiments.execution import Execution
from posture_gym.experiments.reading_search import SearchSpec, search, stage1_task


def timed_search(spec: SearchSpec, workers: int) -> tuple[float, list]:
    with dask_client(workers=workers) as client, tempfile.TemporaryDirectory() as folder:
        client.wait_for_workers(workers)
        warm = spec.candidates()[0]
        client.gather(
            client.map(stage1_task, [warm] * workers, [spec.seed] * workers, [2] * workers, pure=False)
        )
        started = time.perf_counter()
        result = search(spec, Execution(out=Path(folder), quiet=True), client=client)
        return time.perf_counter() - started, result.stage1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readings", type=int, default=48)
    parser.add_argument("--samples", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    spec = SearchSpec(readings=args.readings, samples=args.samples, finalists=0, built_in=False)
    one, rows_one = timed_search(spec, 1)
    many, rows_many = timed_search(spec, args.workers)
    assert rows_one == rows_many, "the worker count changed a result"
    n = len(rows_one)
    print("| workers | wall time (s) | readings/s |\n|---|---|---|")
    print(f"| 1 | {one:.1f} | {n / one:.2f} |")
    print(f"| {args.workers} | {many:.1f} | {n / many:.2f} |")
    print(
        f"\n{n} readings of {args.samples} controllers each: "
        f"speed-up {one / many:.2f}x on {args.workers} workers"
    )


if __name__ == "__main__":
    main()
