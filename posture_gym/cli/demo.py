"""``posture-gym demo``: push the robot and watch it respond without a controller.

See :mod:`posture_gym.experiments.demo`.
"""

from __future__ import annotations

import argparse
from typing import Any

from posture_gym.cli.arguments import finite, positive
from posture_gym.cli.commands import COMMANDS
from posture_gym.experiments.demo import TORQUES, push_demo


def cmd_demo(args: argparse.Namespace) -> int:
    written = push_demo(
        args.out, args.torque, args.force, args.duration, args.seconds, args.dt, args.snapshot_every, args.fps
    )
    for r in written.responses:
        print(f"wrote {r.gif} ({r.frames} frames; {r.summary(args.duration)})")
    print(f"wrote {written.figure}")
    return 0


def add_parser(sub: Any) -> None:
    demo_parser = sub.add_parser("demo", help=COMMANDS["demo"])
    demo_parser.add_argument("--out", default="out", help="output directory (default: out)")
    demo_parser.add_argument("--torque", choices=TORQUES, default="both")
    demo_parser.add_argument(
        "--force", type=finite("--force"), default=20.0, help="push force at the shoulder, N"
    )
    demo_parser.add_argument(
        "--duration", type=positive(float, "--duration"), default=0.5, help="push duration, s"
    )
    demo_parser.add_argument(
        "--seconds",
        type=positive(float, "--seconds"),
        default=2.0,
        help="response time shown after the push, s (stops at a fall)",
    )
    demo_parser.add_argument("--dt", type=positive(float, "--dt"), default=0.01, help="time step, s")
    demo_parser.add_argument("--snapshot-every", type=positive(float, "--snapshot-every"), default=0.1)
    demo_parser.add_argument(
        "--fps",
        type=positive(float, "--fps", lower=0.5, upper=100.0),
        default=25.0,
        help="GIF frames per second, 0.5-100 (a GIF counts frame times in 1/100 s)",
    )
    demo_parser.set_defaults(run=cmd_demo)
