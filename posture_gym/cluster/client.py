"""Dask as the execution engine: one client, whole tasks gathered as they finish.

Everything in posture-gym that fans out (a sweep's runs, ``compare-optimizers``' runs,
the reruns of ``reproduce``, a population split into chunks) goes through a
:class:`dask.distributed.Client`. :func:`dask_client` gives one: an embedded
``LocalCluster`` (one single-threaded worker process per core, the dashboard off unless
asked) or an existing cluster at ``tcp://HOST:PORT``, started with ``dask scheduler`` and
``dask worker tcp://HOST:PORT`` on any number of machines that have posture-gym
installed. :func:`~posture_gym.cluster.tasks.run_tasks` submits whole tasks and yields their results as they
finish, with a progress bar over tasks. A worker that dies mid-task is replaced (the
nanny restarts it) and the scheduler runs its task again elsewhere, so a gathered
result never depends on which worker computed it.

    >>> with dask_client(workers=2) as client:  # doctest: +SKIP
    ...     for key, value in run_tasks(client, {"a": (pow, 2, 10)}):
    ...         print(key, value)
    a 1024
"""

from __future__ import annotations

import asyncio
import logging
import os
import re
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any
from urllib.parse import urlsplit

from posture_gym._checks import integer
from posture_gym._signals import interrupts_deferred

CONNECT_TIMEOUT_S = 6.0
"""How long to wait for a scheduler before giving up (a command that cannot reach one
ends within 10 s, its start-up included)."""

_ADDRESS = re.compile(r"tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.\-]*):([0-9]{1,5})")


def check_address(address: str) -> str:
    """A scheduler address ``tcp://HOST:PORT`` (a name, an IPv4 or a bracketed IPv6 host;
    port 1-65535); else ValueError. (TLS needs Dask's security settings: not offered.)"""
    match = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
    if match is None or not 1 <= int(match.group(2)) <= 65535:
        raise ValueError(f"the scheduler (--scheduler) must look like tcp://HOST:PORT, got {address!r}")
    return address


def check_cluster(scheduler: str | None, workers: int | None) -> None:
    """A scheduler address (if any) of the right form, and no worker count beside it."""
    if scheduler is None:
        return
    check_address(scheduler)
    if workers is not None:
        raise ValueError(
            "workers (--workers) size a local cluster; with a scheduler, start the workers there"
        )


def _scheduler_answers(address: str, timeout: float) -> None:
    """Raise ConnectionError unless a Dask scheduler answers at ``address`` within
    ``timeout`` s: a refused port fails at once, a silent or foreign service (an HTTP
    server, garbage bytes) at the deadline, never a hang or a traceback."""
    parts = urlsplit(address)
    hint = "is `dask scheduler` running there?"
    deadline = time.monotonic() + timeout
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=timeout).close()
    except OSError as exc:
        raise ConnectionError(
            f"cannot reach the Dask scheduler at {address} ({exc.strerror or type(exc).__name__}); {hint}"
        ) from None
    answer: list[Any] = []

    def ask() -> None:
        from distributed.core import rpc

        async def identity() -> Any:
            async with rpc(address, timeout=timeout) as scheduler:
                return await scheduler.identity()

        try:
            left = max(0.1, deadline - time.monotonic())
            answer.append(asyncio.run(asyncio.wait_for(identity(), left)))
        except BaseException as exc:  # whatever a foreign service makes the protocol raise
            answer.append(exc)

    asker = threading.Thread(target=ask, daemon=True)  # a hung handshake cannot block exit
    asker.start()
    asker.join(max(0.1, deadline - time.monotonic()) + 0.2)
    reply = answer[0] if answer else None
    if isinstance(reply, dict) and reply.get("type") == "Scheduler":
        return
    silent = reply is None or type(reply).__name__ == "TimeoutError"
    reason = "no answer" if silent else "not a Dask scheduler's answer"
    raise ConnectionError(
        f"cannot reach the Dask scheduler at {address} within {timeout:g} s ({reason}); {hint}"
    )


@contextmanager
def dask_client(
    scheduler: str | None = None,
    workers: int | None = None,
    dashboard: bool = False,
    timeout: float = CONNECT_TIMEOUT_S,
) -> Iterator[Any]:
    """A Dask client, closed (with its local cluster) on exit.

    Args:
        scheduler: address of an existing scheduler (``tcp://HOST:PORT``); ``None`` starts
            an embedded ``LocalCluster`` instead.
        workers: worker processes of the local cluster (default: one per core); with
            ``scheduler`` it must be ``None`` (the cluster is sized where it runs).
        dashboard: serve the local cluster's dashboard on port 8787 (needs bokeh, the
            ``dist`` extra); off by default.
        timeout: seconds to wait for the scheduler.

    Raises:
        ConnectionError: no Dask scheduler answered at ``scheduler`` within ``timeout``
            (the message names the address).
        ValueError: a malformed address, or a worker count with a scheduler.
    """
    check_cluster(scheduler, workers)
    if scheduler is not None:
        with _remote_client(scheduler, timeout) as client:
            yield client
        return
    n = integer("workers", (os.cpu_count() or 1) if workers is None else workers, minimum=1)
    with _local_client(n, dashboard) as client:
        yield client


@contextmanager
def _remote_client(scheduler: str, timeout: float) -> Iterator[Any]:
    """A client of the scheduler at ``scheduler`` once it answers and has a worker."""
    from dask.distributed import Client

    _scheduler_answers(scheduler, timeout)
    try:
        client = Client(scheduler, timeout=timeout, set_as_default=False)
    except Exception as exc:
        raise ConnectionError(
            f"cannot connect to the Dask scheduler at {scheduler} ({type(exc).__name__}: {exc})"
        ) from None
    try:
        client.wait_for_workers(1, timeout=timeout)
    except Exception:  # dask's TimeoutError, or the scheduler went away
        client.close()
        raise ConnectionError(
            f"the Dask scheduler at {scheduler} has no workers (waited {timeout:g} s); "
            f"start some with `dask worker {scheduler}`"
        ) from None
    try:
        yield client
    finally:
        client.close()


@contextmanager
def _local_client(n: int, dashboard: bool) -> Iterator[Any]:
    """A client of an embedded ``LocalCluster`` of ``n`` single-threaded worker processes."""
    import dask
    from dask.distributed import Client, LocalCluster

    from posture_gym.cluster.worker_plugin import OneKernelThread  # imports distributed

    # Dask's nanny sets its pre-spawn variables (OMP_NUM_THREADS=1, ...) in this process
    # too, for every worker it starts: put them back, after the start and after the close
    leaked = [*dask.config.get("distributed.nanny.pre-spawn-environ", {}), "PYTHONHASHSEED"]
    saved = {k: os.environ.get(k) for k in leaked}

    def restore() -> None:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

    cluster = client = None
    try:
        with interrupts_deferred():  # a Ctrl-C or SIGTERM now waits until the cluster is up
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=":8787" if dashboard else None,
                # without a dashboard the scheduler still serves its health routes, by default
                # on 8787: an ephemeral loopback port instead, so that two clusters never collide
                scheduler_kwargs=None if dashboard else {"dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.ERROR,
            )
            restore()
            client = Client(cluster, set_as_default=False)
            client.register_plugin(OneKernelThread())  # also on every worker that replaces one
        yield client
    finally:
        with interrupts_deferred():  # ... and until it is closed
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
            restore()


def n_workers(client: Any) -> int:
    """How many workers the cluster has now (at least 1)."""
    return max(1, len(client.scheduler_info(n_workers=-1)["workers"]))
