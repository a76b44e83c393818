"""Sphinx configuration of posture-gym's documentation site.

Build it with the ``docs`` extra (``pip install -e ".[docs]"``)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

Pages are MyST Markdown; the tutorials are MyST notebooks executed at build time and
cached (``docs/_build/.jupyter_cache``), so a warm build re-runs only the tutorials that
changed. The run folders the commands wrote (``reproduction/``, ``baselines/`` ...) are
pages for their Markdown tables and are also copied as they are into the built site, so
that each run's self-contained ``index.html`` report opens from the site beside its raw
files.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # `optimizers` and `posture_gym` from this checkout
os.environ.setdefault("POSTURE_GYM_COMPILE_NOTICE", "0")  # no compile notices in pages

from posture_gym._version import __version__  # noqa: E402
from posture_gym.experiments.docs_site import missing_requirements, requirements_message  # noqa: E402

if missing := missing_requirements():  # one line that names the extra, not Sphinx's crash report
    print(requirements_message(missing), file=sys.stderr, flush=True)
    os._exit(2)  # Sphinx turns any exception or SystemExit of conf.py into a page of report

project = "posture-gym"
author = "the posture-gym developers"
copyright = "2026, the posture-gym developers"
release = __version__
version = ".".join(__version__.split(".")[:2])

sys.path.insert(0, str(DOCS / "_ext"))
extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "env_pages",  # environments/*.md from the env classes' docstrings (Gymnasium's format)
    "api_reference",  # public import paths resolve; tutorials re-run when the sources change
    "titles_navigation",  # furo's sidebar without copying every page's contents for every page
]

# every cross-reference must resolve (-W makes a dangling one an error), except to the
# libraries posture-gym builds on, whose documentation is not part of this site
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|gymnasium|gym|pymoo|scipy|matplotlib|mujoco|dask|distributed|numba|torch)(\..*)?"),
    (r"py:.*", r"(stable_baselines3|mo_gymnasium|crocoddyl|tqdm|PIL|sphinx)(\..*)?"),
    (
        r"py:.*",
        r"(typing|collections|pathlib|contextlib|contextvars|argparse|concurrent|threading|types|enum|dataclasses|abc)(\..*)?",
    ),
    (
        r"py:.*",
        r"'?(NDArray|ArrayLike|DTypeLike|Array|Path|Any|Callable|Iterator|Iterable|Mapping|Sequence|Literal)'?",
    ),
    # the libraries' types as the annotations name them, imported by their short names
    (r"py:class", r"(Population|Figure|Axes|Client|Future|Problem|Algorithm|Survival|Result|BaseAlgorithm)"),
    (
        r"py:class",
        r"(VecEnv|VecMonitor|BaseCallback|Space|Box|Env|VectorEnv|AutoresetMode|TypeAliasForwardRef)",
    ),
    (r"py:class", r"(.*\.)?T"),  # a TypeVar
    (r"py:class", r"Bits"),  # optimizers.qbits.Bits, NDArray[bool]: autodoc takes it for numpy's and skips it
]

# the run folders: Markdown tables become pages, every file is copied as it is
RUN_FOLDERS = (
    "reproduction",
    "readings_closest",
    "readings_search",
    "baselines",
    "mpc_run",
)

exclude_patterns = ["_build", "**/.ipynb_checkpoints", "README.md"]
templates_path = ["_templates"]
html_static_path = ["_static"]

# -- MyST and MyST-NB ------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3
nb_execution_mode = "cache"
nb_execution_cache_path = str(DOCS / "_build" / ".jupyter_cache")
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_merge_streams = True
nb_output_stderr = "remove"  # progress bars, Dask's and the kernel's logging
nb_execution_show_tb = True

# -- API reference: Google-style docstrings, one page per module ------------------------
autosummary_generate = True
# the modules of posture-gym 0.1 that moved are aliases that warn; they get no page
DEPRECATED_MODULES = sorted(
    f"posture_gym.{path.stem}"
    for path in (ROOT / "posture_gym").glob("*.py")
    if "warn_moved(__name__" in path.read_text(encoding="utf-8")
)
autosummary_context = {"deprecated_modules": DEPRECATED_MODULES}
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
# signatures show the aliases as written, not numpy's expansion of ArrayLike
autodoc_type_aliases = {name: name for name in ("ArrayLike", "NDArray", "DTypeLike", "Array")}

# -- HTML --------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"posture-gym {release}"
html_last_updated_fmt = None
html_favicon = "_static/favicon.svg"
html_copy_source = False
html_show_sourcelink = False


def _copy_run_folders(app, exception) -> None:
    """Copy every run folder as it is into the built site (reports, GIFs, JSON)."""
    if exception is not None or app.builder.format != "html":
        return
    for name in RUN_FOLDERS:
        source = DOCS / name
        if source.is_dir():
            shutil.copytree(source, Path(app.outdir) / name, dirs_exist_ok=True)


def _site_links(app, relative_path, parent_docname, content) -> None:
    """README links the built pages (``docs/_build/html/X.html``); where the site includes
    README, those links are to its own pages (``X.md``)."""
    if Path(relative_path).name == "README.md":
        content[0] = re.sub(r"\]\(docs/_build/html/([^)#\s]+)\.html", r"](docs/\1.md", content[0])


def setup(app):
    app.connect("build-finished", _copy_run_folders)
    app.connect("include-read", _site_links)
