"""Build the documentation site (``posture-gym docs``): Sphinx over ``docs/`` of a checkout.

The site's pages are MyST Markdown, its tutorials MyST notebooks executed at build time
(cached in ``docs/_build/.jupyter_cache``), its API reference generated from the
docstrings; ``docs/conf.py`` is the configuration. What the build needs is the ``docs``
extra; without it the build stops at once with one line saying what to install.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

DOCS_EXTRA = 'pip install torch==2.13.0 && pip install -e ".[docs]"'
"""The install line of the ``docs`` extra (torch first: its CPU build, see README)."""

REQUIREMENTS = {
    "sphinx": "sphinx",
    "myst_nb": "myst-nb",
    "furo": "furo",
    "ipykernel": "ipykernel",
    "stable_baselines3": "stable-baselines3",
}
"""Module to import: the distribution that provides it (the tutorials execute, and one of
them trains PPO)."""

CHATTER = re.compile(
    r"\[IPKernelApp\] WARNING \| Kernel is running over TCP|INFO traitlets .*Executing notebook"
)
"""What the tutorials' kernels print on every start, shown only without ``quiet``."""

DOCS = Path(__file__).resolve().parents[2] / "docs"
"""``docs/`` of the checkout this package runs from (absent from a wheel install)."""


def missing_requirements() -> list[str]:
    """The distributions of :data:`REQUIREMENTS` that do not import here."""
    missing = []
    for module, distribution in REQUIREMENTS.items():
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(distribution)
    return missing


def requirements_message(missing: list[str]) -> str:
    """One line: what is missing and the command that installs it."""
    return f"building the docs needs the docs extra ({', '.join(missing)} missing): {DOCS_EXTRA}"


def check_requirements() -> None:
    """A ``ValueError`` of one line when the ``docs`` extra is not installed."""
    missing = missing_requirements()
    if missing:
        raise ValueError(requirements_message(missing))


def _check_out(out: Path, source: Path) -> None:
    """Refuse an HTML folder that would write over the sources: ``source`` itself, a folder
    above it, or one inside it other than ``_build``."""
    out, source = out.resolve(), source.resolve()
    inside = out.is_relative_to(source) and not out.is_relative_to(source / "_build")
    if out == source or source.is_relative_to(out) or inside:
        raise ValueError(
            f"--out {out} would write the site over its sources in {source}: "
            f"choose a folder outside it or under {source / '_build'}"
        )


def build_site(
    out: str | Path = DOCS / "_build" / "html",
    source: str | Path = DOCS,
    warnings_as_errors: bool = True,
    quiet: bool = False,
    fresh: bool = False,
) -> Path:
    """Build the site from ``source`` into ``out`` and return ``out/index.html``.

    Args:
        out: the HTML folder; the tutorials' execution cache lives beside ``source``, so a
            second build re-executes only the tutorials that changed.
        source: the ``docs/`` folder with ``conf.py``.
        warnings_as_errors: Sphinx's ``-W --keep-going``: every warning is reported and
            fails the build.
        quiet: only warnings and errors on the console.
        fresh: read every page again (Sphinx's ``-E``), as a build in a fresh clone does;
            the tutorials' results stay cached.

    Raises:
        ValueError: the ``docs`` extra is missing, ``source`` is not a docs folder, or
            the build failed (its warnings were printed).
    """
    check_requirements()
    source = Path(source)
    if not (source / "conf.py").is_file():
        raise ValueError(
            f"{source} has no conf.py: the docs are built from a checkout of the repository "
            "(git clone, then pip install -e '.[docs]')"
        )
    _check_out(Path(out), source)
    args = ["-b", "html", str(source), str(out)]
    if warnings_as_errors:
        args = ["-W", "--keep-going", *args]
    if quiet:
        args = ["-q", *args]
    if fresh:
        args = ["-E", *args]
    status = _run_sphinx(args, quiet)
    if status != 0:
        raise ValueError(f"the docs build failed (Sphinx exit status {status}); its messages are above")
    return Path(out) / "index.html"


def _run_sphinx(args: list[str], quiet: bool) -> int:
    """Sphinx in a process of its own session, its messages passed on (with ``quiet``,
    without the notebook kernels' chatter); Ctrl-C or SIGTERM here stops it and everything
    it started (the tutorials' kernels) at once, and ends as ``KeyboardInterrupt``."""
    env = {**os.environ, "POSTURE_GYM_COMPILE_NOTICE": os.environ.get("POSTURE_GYM_COMPILE_NOTICE", "0")}
    child = subprocess.Popen(
        [sys.executable, "-m", "sphinx", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
        start_new_session=True,  # the terminal's Ctrl-C reaches this process only
    )
    try:
        for line in child.stdout:  # type: ignore[union-attr]
            if not (quiet and CHATTER.search(line)):
                sys.stdout.write(line)
                sys.stdout.flush()
        return child.wait()
    except KeyboardInterrupt:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(child.pid, signal.SIGKILL)  # no half-written page is kept as done: a
        child.wait()  # rebuild redoes what this one had not finished
        raise
