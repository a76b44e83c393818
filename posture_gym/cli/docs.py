"""``posture-gym docs``: build the documentation site of a checkout (the ``docs`` extra).

See :mod:`posture_gym.experiments.docs_site`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from posture_gym.cli.commands import COMMANDS
from posture_gym.experiments.docs_site import DOCS, build_site


def cmd_docs(args: argparse.Namespace) -> int:
    strict = not args.allow_warnings
    index = build_site(args.out, args.source, warnings_as_errors=strict, quiet=args.quiet, fresh=args.fresh)
    print(f"the site is built: {index}")
    return 0


def add_parser(sub: Any) -> None:
    parser = sub.add_parser(
        "docs",
        help=COMMANDS["docs"],
        description="Build the documentation site from docs/ with Sphinx, executing the tutorials "
        "(cached: a second build re-runs only those that changed). Warnings fail the build.",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=DOCS / "_build" / "html",
        help="the HTML folder (default: docs/_build/html)",
    )
    parser.add_argument(
        "--source", type=Path, default=DOCS, help="the docs folder with conf.py (default: docs/)"
    )
    parser.add_argument("--allow-warnings", action="store_true", help="report warnings without failing")
    parser.add_argument("--quiet", action="store_true", help="only warnings and errors")
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="read every page again, as in a fresh clone (tutorials stay cached)",
    )
    parser.set_defaults(run=cmd_docs)
