"""Running an optimizer to a budget of evaluations: checkpointed, resumable, with a progress bar."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from pymoo.core.algorithm import Algorithm
from pymoo.core.problem import Problem
from pymoo.indicators.hv import HV
from pymoo.termination import get_termination
from tqdm import tqdm

from posture_gym.experiments.algorithms import make_algorithm
from posture_gym.experiments.checkpoint import Checkpoint
from posture_gym.experiments.stopping import check_stopping


def reference_point(problem: Any) -> np.ndarray:
    """The fall penalties bound every objective: a common hypervolume reference (180 deg,
    the summed torque limits, twice the horizon)."""
    horizon = problem.horizon * problem.dt
    return np.array([180.0, float(problem.model.torque_limits.sum()), 2.0 * horizon])


def run_to_budget(problem: Problem, algorithm: str, pop_size: int, budget: int, seed: int) -> Algorithm:
    """The named optimizer run on ``problem`` for ``budget`` evaluations (no checkpoint)."""
    optimizer = make_algorithm(algorithm, pop_size)
    optimizer.setup(problem, termination=("n_eval", budget), seed=seed, verbose=False)
    while optimizer.has_next():
        check_stopping()  # work beside a caller that failed ends within a generation
        optimizer.next()
    return optimizer


def resumed(checkpoint: Checkpoint, budget: int) -> Algorithm:
    """The optimizer saved in ``checkpoint``, set to stop at ``budget`` evaluations."""
    optimizer = checkpoint.load(ignore=("generations",), kind=Algorithm)
    if optimizer.evaluator.n_eval > budget:
        raise ValueError(
            f"--resume: {checkpoint.path} holds {optimizer.evaluator.n_eval} evaluations, more than "
            f"the {budget} asked for; resume with at least as many generations, or start afresh in "
            "another --out"
        )
    optimizer.termination = get_termination("n_eval", budget)
    # a fresh criterion starts at 0 % progress: read the restored run's, or a finished
    # run would evaluate one more generation
    optimizer.termination.update(optimizer)
    return optimizer


def optimize(
    problem: Problem,
    algorithm: str,
    pop_size: int,
    budget: int,
    seed: int,
    checkpoint: Checkpoint,
    resume: bool = False,
    executor: Any = None,
    quiet: bool = False,
    desc: str = "",
    position: int = 0,
) -> Algorithm:
    """Run the optimizer generation by generation with a progress bar, saving ``checkpoint``
    after every generation (here, wherever the evaluations run).

    With ``resume`` an existing checkpoint is continued (it must fit: the same settings,
    and no more evaluations than ``budget``). With a Dask client or an executor as
    ``executor``, each generation is evaluated in chunks there (the problem's
    ``executor``; a checkpoint holds none).
    """
    if resume and checkpoint.path.exists():
        optimizer = resumed(checkpoint, budget)
    else:
        optimizer = make_algorithm(algorithm, pop_size)
        optimizer.setup(problem, termination=("n_eval", budget), seed=seed, verbose=False)
    optimizer.problem.executor = executor
    hv = HV(ref_point=reference_point(optimizer.problem))
    with tqdm(
        total=budget,
        initial=optimizer.evaluator.n_eval,
        unit="eval",
        disable=quiet,
        desc=desc or algorithm.upper(),
        file=sys.stderr,
        position=position,
    ) as bar:
        while optimizer.has_next():
            check_stopping()  # a failing step beside the run ends it within a generation
            optimizer.next()
            bar.update(optimizer.evaluator.n_eval - bar.n)
            front = optimizer.opt.get("F")
            bar.set_postfix(
                gen=optimizer.n_gen - 1, front=len(front), hv=f"{hv(front) / np.prod(hv.ref_point):.4f}"
            )
            checkpoint.save(optimizer)
    optimizer.problem.executor = None
    return optimizer
