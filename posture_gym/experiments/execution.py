"""How an experiment runs: where it writes, whether it resumes, its progress bar, its cluster."""

from __future__ import annotations

from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from posture_gym._checks import flag, integer
from posture_gym.cluster.client import check_cluster, dask_client
from posture_gym.experiments.folders import output_dir


@dataclass(frozen=True)
class Execution:
    """The settings of a run that do not change its results.

    Args:
        out: the output folder (created on :meth:`folder`).
        resume: continue from the checkpoints in ``out``.
        force: start afresh over the checkpoints in ``out`` (a fresh start refuses to
            overwrite them otherwise).
        quiet: no progress bars.
        scheduler: a running Dask scheduler, ``tcp://HOST:PORT``.
        workers: worker processes of a local Dask cluster. ``reproduce`` runs in this
            process unless workers, a scheduler or the dashboard are asked for; the
            commands that always fan out start one worker per core by default.
        dashboard: serve the local cluster's Dask dashboard on :8787 (starts the cluster).
    """

    out: Path = Path("out")
    resume: bool = False
    force: bool = False
    quiet: bool = False
    scheduler: str | None = None
    workers: int | None = None
    dashboard: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.out, (str, Path)) or not str(self.out):
            raise ValueError(f"out must be a folder's path, got {self.out!r}")
        object.__setattr__(self, "out", Path(self.out))
        for name in ("resume", "force", "quiet", "dashboard"):
            flag(name, getattr(self, name))
        if self.resume and self.force:
            raise ValueError("resume continues a run and force starts afresh: ask for one of them")
        if self.workers is not None:
            integer("workers", self.workers, minimum=1)
        check_cluster(self.scheduler, self.workers)

    @property
    def uses_cluster(self) -> bool:
        """Whether these settings ask for a Dask cluster (a scheduler, a worker count or the
        dashboard); without one, ``reproduce`` runs in this process."""
        return self.scheduler is not None or self.workers is not None or self.dashboard

    def folder(self) -> Path:
        """The output folder, created if needed."""
        return output_dir(self.out)

    def client(self) -> AbstractContextManager[Any]:
        """The Dask client these settings ask for (see
        :func:`posture_gym.cluster.client.dask_client`)."""
        return dask_client(self.scheduler, self.workers, self.dashboard)
