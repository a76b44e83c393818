"""run_tasks on a cluster that loses its workers: one line, what finished kept, no hang."""

from __future__ import annotations

import os
import time

import dask
import pytest

from posture_gym.cluster import run_tasks

distributed = pytest.importorskip("distributed")


def _die() -> None:
    os._exit(1)  # as the OOM killer ends a worker


def _nap(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


@pytest.fixture
def cluster():
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        lc = distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
        )
        client = distributed.Client(lc, set_as_default=False)
        try:
            yield lc, client
        finally:
            client.close()
            lc.close()


def test_a_task_that_kills_its_worker_ends_the_run_in_one_line(cluster):
    _, client = cluster
    results = {}
    killed = r"task (boom|ok) killed its Dask worker .* run again with --resume"
    with pytest.raises(ConnectionError, match=killed) as info:
        for key, value in run_tasks(client, {"ok": (_nap, 0.0), "boom": (_die,)}, quiet=True):
            results[key] = value
    assert results in ({}, {"ok": 0.0})  # what finished first was handed over, not lost
    kept = "the 1 task finished before it is kept" if results else "no task had finished"
    assert kept in str(info.value)
    # (a task queued on the dying worker dies with it: either key may be named)


def test_a_cluster_without_workers_ends_the_run_at_the_deadline(cluster):
    _, client = cluster  # its worker is retired once the task runs (the fixture below)
    started = time.monotonic()
    with pytest.raises(ConnectionError, match="has had no workers for 2 s, with 1 of 1 tasks unfinished"):
        list(run_tasks(client, {"slow": (_nap, 60.0)}, quiet=True, workerless_deadline=2.0))
    assert time.monotonic() - started < 30


@pytest.fixture(autouse=True)
def _scale_down_while_waiting(request, monkeypatch):
    """In the deadline test, take the workers away once the task is running."""
    if request.node.name != "test_a_cluster_without_workers_ends_the_run_at_the_deadline":
        return
    from posture_gym.cluster import tasks

    real = tasks._check_workers
    state = {"scaled": False}

    def check(client, since, deadline, finished, futures):
        if not state["scaled"]:
            state["scaled"] = True
            for address in list(client.scheduler_info()["workers"]):
                client.retire_workers([address], close_workers=True, remove=True)
        return real(client, since, deadline, finished, futures)

    monkeypatch.setattr(tasks, "_check_workers", check)
