"""What the commands compute and write, callable from Python: each experiment a module.

:func:`reproduce` (the paper's experiment), :func:`compare_optimizers`,
:func:`compare_controllers`, :func:`train_agent`, :func:`sweep`, :func:`validate_run`,
:func:`score_robustness` and :func:`push_demo`; each checks its arguments (``ValueError``), writes
into an output folder and returns what it wrote. :class:`Execution` says where and how an
experiment runs (its folder, resume, progress, Dask cluster).
"""

from posture_gym.experiments.controller_comparison import compare_controllers
from posture_gym.experiments.demo import push_demo
from posture_gym.experiments.execution import Execution
from posture_gym.experiments.optimizer_comparison import ComparisonConfig, compare_optimizers
from posture_gym.experiments.reproduction import ReproduceConfig, reproduce
from posture_gym.experiments.robustness import score_robustness
from posture_gym.experiments.sweeps import SweepSpec, sweep
from posture_gym.experiments.train_rl import train_agent
from posture_gym.experiments.validate import validate_run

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
