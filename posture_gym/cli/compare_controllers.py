"""``posture-gym compare-controllers``: RL agents beside the PSSA-selected ILQR controllers.

See :mod:`posture_gym.experiments.controller_comparison`.
"""

from __future__ import annotations

import argparse
from typing import Any

from posture_gym._checks import distinct, same_file
from posture_gym.cli.arguments import dpi_type, print_file
from posture_gym.cli.commands import COMMANDS
from posture_gym.experiments.controller_comparison import SIMULATORS, compare_controllers


def cmd_compare_controllers(args: argparse.Namespace) -> int:
    models = list(distinct(args.models, key=same_file))  # one file given twice is one agent
    written = compare_controllers(models, args.ilqr_run, args.out, args.simulator, args.dpi)
    print_file(written[0])
    print("wrote " + ", ".join(map(str, written)))
    return 0


def add_parser(sub: Any) -> None:
    c = sub.add_parser("compare-controllers", help=COMMANDS["compare-controllers"])
    c.add_argument("--models", nargs="*", default=["out/rl/ppo.zip", "out/rl/sac.zip"])
    c.add_argument("--ilqr-run", default="out/run.json", help="the run.json of posture-gym reproduce")
    c.add_argument("--out", default="out/compare-controllers")
    c.add_argument("--dpi", type=dpi_type(), default=110)
    c.add_argument(
        "--simulator",
        choices=SIMULATORS,
        default="both",
        help="score in the chain model, in the MuJoCo twin (a tipped or slid foot is a fall), or "
        "both (the model's columns and the twin's falls beside them; default)",
    )
    c.set_defaults(run=cmd_compare_controllers)
