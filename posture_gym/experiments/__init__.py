"""What the commands compute and write, callable from Python: each experiment a module.

:func:`reproduce` (the paper's experiment), :func:`compare_optimizers`,
:func:`compare_controllers`, :func:`train_agent`, :func:`sweep`, :func:`validate_run`,
:func:`score_robustness` and :func:`push_demo`; each checks its arguments (``ValueError``), writes
into an output folder and returns what it wrote. :class:`Execution` says where and how an
experiment runs (its folder, resume, progress, Dask cluster).

Each is imported when first asked for (``from posture_gym.experiments import reproduce``),
so that importing one module of the package (a helper process's, a Dask worker's) does
not import every experiment, with Matplotlib, pymoo and stable-baselines3 behind them.
"""

from __future__ import annotations

import importlib
import os
import threading
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from posture_gym.experiments.controller_comparison import compare_controllers
    from posture_gym.experiments.demo import push_demo
    from posture_gym.experiments.execution import Execution
    from posture_gym.experiments.optimizer_comparison import ComparisonConfig, compare_optimizers
    from posture_gym.experiments.reproduction import ReproduceConfig, reproduce
    from posture_gym.experiments.robustness import score_robustness
    from posture_gym.experiments.sweeps import SweepSpec, sweep
    from posture_gym.experiments.train_rl import train_agent
    from posture_gym.experiments.validate import validate_run

_MODULE_OF = {
    "ComparisonConfig": "optimizer_comparison",
    "Execution": "execution",
    "ReproduceConfig": "reproduction",
    "SweepSpec": "sweeps",
    "compare_controllers": "controller_comparison",
    "compare_optimizers": "optimizer_comparison",
    "push_demo": "demo",
    "reproduce": "reproduction",
    "score_robustness": "robustness",
    "sweep": "sweeps",
    "train_agent": "train_rl",
    "validate_run": "validate",
}

__all__ = [
    "ComparisonConfig",
    "Execution",
    "ReproduceConfig",
    "SweepSpec",
    "compare_controllers",
    "compare_optimizers",
    "push_demo",
    "reproduce",
    "score_robustness",
    "sweep",
    "train_agent",
    "validate_run",
]


_IMPORTING = threading.RLock()
"""Held while an experiment's module is imported: two threads asking for two experiments
at once would otherwise import the modules they share (``control``, ``tuning``, which
import each other) at once, and one could see the other's half-imported module."""


def _new_lock_in_child() -> None:
    """A forked child gets a free lock: a thread of the parent that held it is not there."""
    global _IMPORTING
    _IMPORTING = threading.RLock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_new_lock_in_child)


def __getattr__(name: str) -> Any:
    """An experiment's function or class, imported from its module on first use."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    with _IMPORTING:  # one thread at a time, as the eager imports ran under the package's lock
        try:
            found = importlib.import_module(f"{__name__}.{module}")
        except AttributeError as error:  # raised inside the module: not "no such experiment"
            raise ImportError(f"importing {__name__}.{module} failed: {error}") from error
        value = getattr(found, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
