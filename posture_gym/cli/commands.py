"""The ``posture-gym`` subcommands: each one's name and one-line help, in the order the
command line lists them.

A command's flags, defaults and choices come from the experiments it runs, and importing
those takes 0.2-0.4 s a command, so the command line builds the flags of the command it
runs alone (its module, :func:`module_of`), and lists the others from here.
"""

from __future__ import annotations

COMMANDS: dict[str, str] = {
    "reproduce": "the paper's experiment: MQEA over the ILQR weights, PSSA, tables, figures",
    "compare-optimizers": "MQEA against NSGA-II, NSGA-III, MOEA/D and random search",
    "sweep": "a grid of seeds x algorithms x pushes x readings, one Dask task per run",
    "readings": "search the paper's open choices for the reading that gives its Table III (Dask)",
    "train-rl": "train a stable-baselines3 agent on FourLinkImpulse-v0 (rl extra)",
    "compare-controllers": "RL agents beside the PSSA-selected ILQR controllers",
    "validate": "replay a run's selected controllers in the MuJoCo twin (real foot)",
    "robustness": "score a run's selected controllers on a scenario set",
    "demo": "push the robot and let it respond without a controller",
    "compile": "compile every kernel ahead of use (once per install; later runs load them from disk)",
    "docs": "build the documentation site (Sphinx; needs the docs extra and a checkout)",
}
"""Every subcommand and its help line."""


def module_of(command: str) -> str:
    """The module that builds ``command``'s flags (``add_parser``) and runs it."""
    return "posture_gym.cli." + command.replace("-", "_")
