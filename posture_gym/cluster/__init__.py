"""Dask as the execution engine: a client (local or remote) and whole tasks gathered as they finish."""

from posture_gym.cluster.client import check_address, dask_client, n_workers
from posture_gym.cluster.tasks import run_tasks

__all__ = ["check_address", "dask_client", "n_workers", "run_tasks"]
