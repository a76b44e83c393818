"""``posture-gym robustness RUN.json``: the selected controllers of a run on a scenario set.

See :mod:`posture_gym.experiments.robustness`.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from posture_gym.cli.arguments import dpi_type, positive, print_file
from posture_gym.cli.commands import COMMANDS
from posture_gym.control.policy import LOOPS
from posture_gym.experiments.robustness import score_robustness
from posture_gym.push import PUSH_MODES
from posture_gym.tuning.problem import SIMULATORS
from posture_gym.tuning.scenarios import SCENARIO_SETS


def cmd_robustness(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    rows, written = score_robustness(
        args.record, args.scenarios, tuple(args.loops), tuple(args.simulators), tuple(args.models),
        args.trials, args.out, args.dpi, tuple(args.push_modes), tuple(args.mpc),
    )  # fmt: skip
    print_file(written[0])
    print(f"{len(rows)} rows in {time.perf_counter() - started:.1f} s; wrote " + ", ".join(map(str, written)))
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser("robustness", help=COMMANDS["robustness"])
    p.add_argument("record", metavar="RUN.json", help="a run record (run.json of posture-gym reproduce)")
    p.add_argument(
        "--scenarios", default="held-out", help=f"a named set ({', '.join(SCENARIO_SETS)}); default held-out"
    )
    p.add_argument("--loops", nargs="+", choices=LOOPS, default=list(LOOPS))
    p.add_argument("--simulators", nargs="+", choices=SIMULATORS, default=["model"])
    p.add_argument(
        "--models",
        nargs="*",
        default=[],
        help="trained agents (ppo*.zip, sac*.zip of posture-gym train-rl) scored beside the controllers",
    )
    p.add_argument("--trials", type=positive(int, "--trials"), default=1, help="seeds of each noisy scenario")
    p.add_argument(
        "--push-modes",
        nargs="+",
        choices=PUSH_MODES,
        default=["unactuated"],
        help="readings of a force push: joints limp during it (the paper's, default) or the "
        "controller acting in it",
    )
    p.add_argument(
        "--mpc",
        nargs="*",
        default=[],
        metavar="EXPERIMENT",
        help="also score receding-horizon controllers: 'default' (MPCPolicy()) and/or an "
        "experiment of the run (its picks' weights, replanning every step)",
    )
    p.add_argument("--out", default="out/robustness", help="output directory (default: out/robustness)")
    p.add_argument("--dpi", type=dpi_type(), default=110)
    p.set_defaults(run=cmd_robustness)
