"""Furo's sidebar from tables of contents cut to their titles once per build, not once a page.

Furo renders the whole site's navigation into every page, through Sphinx's ``toctree(
titles_only=True, maxdepth=-1, collapse=False, includehidden=True)``. Sphinx copies every
included page's whole table of contents (on an API page, an entry for every documented
function and class: 7,500 nodes for this site) before it cuts each to its title, and does
so for every page it writes: a third of a warm build's time went there (18 of 56 s).

Here each table of contents is cut to what ``titles_only`` keeps (its top-level titles and
the toctrees beneath them) once, after the pages are read, and Sphinx's ``toctree`` reads
the cut ones whenever ``titles_only`` is asked for. Cutting is what ``titles_only`` does
to each copy (``sphinx.environment.adapters.toctree._entries_from_toctree``), and cutting
a cut one changes nothing, so every page's sidebar is the same HTML; the cut is skipped
for a table of contents with an ``only`` directive or on a page that sets ``tocdepth``
(both of which Sphinx applies while copying).
The right-hand "on this page" contents and every other toctree use the full ones.
"""

from __future__ import annotations

from typing import Any

from docutils import nodes
from sphinx import addnodes
from sphinx.application import Sphinx
from sphinx.environment import BuildEnvironment

CUT = "_titles_navigation_tocs"


def titles_only(toc: nodes.bullet_list, tocdepth: int = 0) -> nodes.bullet_list:
    """A copy of a page's table of contents cut as ``titles_only`` cuts it; uncut if it
    has an ``only`` node or the page sets ``tocdepth``, which Sphinx applies while it
    copies, before it cuts (a toctree below that depth is dropped, not kept)."""
    cut = toc.deepcopy()
    if tocdepth or any(True for _ in cut.findall(addnodes.only)):
        return cut
    for top_level in cut.children:
        if len(top_level) > 1:
            if subtrees := list(top_level.findall(addnodes.toctree)):
                top_level[1][:] = subtrees
            else:
                top_level.pop(1)
    return cut


def _forget(app: Sphinx, env: BuildEnvironment) -> None:
    """The pages were read (again): cut their tables of contents anew when asked."""
    setattr(app, CUT, None)


def _cut_tocs(app: Sphinx) -> dict[str, nodes.bullet_list]:
    cut = getattr(app, CUT, None)
    if cut is None:
        env = app.env
        cut = {
            docname: titles_only(toc, env.metadata.get(docname, {}).get("tocdepth", 0))
            for docname, toc in env.tocs.items()
        }
        setattr(app, CUT, cut)
    return cut


def _page_context(
    app: Sphinx, pagename: str, templatename: str, context: dict[str, Any], doctree: Any
) -> None:
    toctree = context.get("toctree")
    if toctree is None:
        return

    def titles_toctree(**kwargs: Any) -> str:
        if not kwargs.get("titles_only"):
            return toctree(**kwargs)
        env = app.env
        full = env.tocs
        env.tocs = _cut_tocs(app)
        try:
            return toctree(**kwargs)
        finally:
            env.tocs = full

    context["toctree"] = titles_toctree


def setup(app: Sphinx) -> dict[str, Any]:
    app.connect("env-updated", _forget)
    app.connect("html-page-context", _page_context, priority=400)  # before furo's (500)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
