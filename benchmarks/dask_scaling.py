"""Dask scaling on this machine: a sweep of short optimisation runs serial versus on a
local cluster, the per-task overhead, and the overhead of a chunked population.

    python benchmarks/dask_scaling.py [--runs 16] [--workers 2] [--budget 200]

1. The sweep: ``--runs`` runs of ``posture-gym sweep`` (MQEA and NSGA-II, seeds 1..,
   population 20, ``--budget`` evaluations each, the paper's push), first one after the
   other in this process (its compiled kernels on one thread, as a Dask worker's, and
   on all cores), then as Dask tasks on ``--workers`` worker processes. The gathered
   results must equal the serial ones bit for bit (checked).
2. Per-task overhead: the round trip of a task that does nothing, and what the sweep
   on the cluster took beyond its ideal (serial time / workers), per task.
3. A chunked population: one generation of 50 solutions evaluated here as one batch,
   then split into one chunk per worker; the overhead is the chunked time minus the
   ideal (batch time / workers).
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from posture_gym.cluster import dask_client
from posture_gym.experiments.sweeps import SweepSpec, run_sweep, run_sweep_task
from posture_gym.tuning.problem import PostureProblem


def best_of(repeats: int, fn) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--budget", type=int, default=200)
    args = parser.parse_args()

    spec = SweepSpec.from_mapping(
        {
            "seeds": list(range(1, args.runs // 2 + 1)),
            "algorithms": ["mqea", "nsga2"],
            "budget": args.budget,
            "pop_size": 20,
        }
    )
    tasks = list(spec.tasks().values())
    run_sweep_task(tasks[0])  # compile and warm up here
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    t = time.perf_counter()
    serial = [run_sweep_task(task) for task in tasks]
    t_serial = time.perf_counter() - t
    numba.set_num_threads(threads)
    t = time.perf_counter()
    serial_all = [run_sweep_task(task) for task in tasks]
    t_serial_all = time.perf_counter() - t
    assert serial_all == serial, "the thread count changed a result"

    problem = PostureProblem(record_history=False)
    X = np.random.default_rng(0).uniform(problem.xl, problem.xu, (50, problem.n_var))
    t_batch = best_of(7, lambda: problem.evaluate(X))
    numba.set_num_threads(1)
    t_batch1 = best_of(7, lambda: problem.evaluate(X))
    numba.set_num_threads(threads)

    import tempfile
    from pathlib import Path

    t = time.perf_counter()
    with dask_client(workers=args.workers) as client:
        client.wait_for_workers(args.workers)
        t_start = time.perf_counter() - t
        client.submit(run_sweep_task, tasks[0], pure=False).result()  # each worker loads the kernels
        client.run(lambda: PostureProblem(record_history=False, horizon=20).evaluate(X[:2]))
        trip = best_of(
            5, lambda: [f.result() for f in [client.submit(int, k, pure=False) for k in range(20)]]
        )
        with tempfile.TemporaryDirectory() as out:
            t = time.perf_counter()
            gathered = run_sweep(spec, client, Path(out), quiet=True)
            t_dask = time.perf_counter() - t
        chunked = PostureProblem(record_history=False, executor=client)
        t_chunked = best_of(7, lambda: chunked.evaluate(X))
        np.testing.assert_array_equal(chunked.evaluate(X), problem.evaluate(X))
    assert gathered == serial, "the cluster's results differ from the serial ones"

    ideal = t_serial / args.workers
    print(f"{len(tasks)} runs of {args.budget} evaluations; local cluster of {args.workers} workers")
    print()
    print("| measure | serial (this process) | Dask | ratio |")
    print("|---|---|---|---|")
    for label, ref in (("kernels on 1 thread", t_serial), (f"kernels on {threads} threads", t_serial_all)):
        print(
            f"| sweep of {len(tasks)} runs, serial {label} | {ref:.2f} s | {t_dask:.2f} s "
            f"| {ref / t_dask:.2f}x speed-up |"
        )
    print(
        f"| per task, beyond serial (1 thread) / {args.workers} | - "
        f"| {(t_dask - ideal) / len(tasks) * 1e3:.0f} ms | {t_dask / ideal:.2f}x the ideal |"
    )
    print(f"| empty task round trip | - | {trip / 20 * 1e3:.1f} ms | - |")
    for label, ref in (("1 thread", t_batch1), (f"{threads} threads", t_batch)):
        print(
            f"| generation of 50 in {args.workers} chunks, serial on {label} | {ref * 1e3:.0f} ms "
            f"| {t_chunked * 1e3:.0f} ms | {ref / t_chunked:.2f}x speed-up; overhead "
            f"{(t_chunked - ref / args.workers) * 1e3:.0f} ms per generation beyond serial / {args.workers} |"
        )
    print(f"| cluster start-up | - | {t_start:.2f} s | - |")
    print()
    print("results equal bit for bit: sweep and chunked generation")


if __name__ == "__main__":
    main()
