"""docs/_ext/titles_navigation.py: furo's sidebar from tables of contents cut once gives
every page the same HTML as Sphinx's own cut, page by page."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest

from posture_gym.experiments.docs_site import DOCS, missing_requirements

pytestmark = pytest.mark.skipif(bool(missing_requirements()), reason="needs the docs extra")

PAGES = {
    "index.rst": """
        Site
        ====

        .. toctree::
           :caption: Guides

           guide
           api
           shallow

        .. toctree::
           :hidden:

           conditional
        """,
    "guide.rst": """
        Guide
        =====

        Part one
        --------

        Detail
        ~~~~~~

        .. toctree::

           nested

        Part two
        --------
        """,
    "shallow.rst": """
        :tocdepth: 2

        Shallow
        =======

        Part
        ----

        Below the page's depth
        ~~~~~~~~~~~~~~~~~~~~~~

        .. toctree::

           deep
        """,
    "deep.rst": """
        Deep
        ====
        """,
    "nested.rst": """
        Nested
        ======

        Section
        -------
        """,
    "api.rst": """
        API
        ===

        .. py:function:: solve(x)

           Solve.

        .. py:class:: Solver

           .. py:method:: run()

        Helpers
        -------

        .. py:function:: helper()
        """,
    "conditional.rst": """
        Conditional
        ===========

        .. only:: html

           Shown
           -----

           Text.
        """,
}


def build(root: Path, extensions: list[str]) -> dict[str, str]:
    from sphinx.cmd.build import main

    source, out = root / "source", root / "html"
    source.mkdir(parents=True)
    for name, text in PAGES.items():
        (source / name).write_text(textwrap.dedent(text), encoding="utf-8")
    (source / "conf.py").write_text(
        f"import sys\nsys.path.insert(0, {str(DOCS / '_ext')!r})\n"
        f"extensions = {extensions!r}\nhtml_theme = 'furo'\nproject = 'nav'\n",
        encoding="utf-8",
    )
    assert main(["-q", "-W", "-b", "html", str(source), str(out)]) == 0
    return {p.name: p.read_text(encoding="utf-8") for p in sorted(out.glob("*.html"))}


def test_every_page_s_sidebar_is_the_one_sphinx_cuts(tmp_path):
    cut = build(tmp_path / "cut", ["titles_navigation"])
    sphinx = build(tmp_path / "sphinx", [])
    assert cut.keys() == sphinx.keys() and len(cut) == len(PAGES) + 2  # + genindex, search
    for name in cut:
        assert cut[name] == sphinx[name], name
    sidebar = cut["api.html"].split('class="sidebar-tree"')[1].split("</div>")[0]
    assert "nested.html" in sidebar and "conditional.html" in sidebar  # nested and hidden toctrees
    assert "#solve" not in sidebar and "#solve" in cut["api.html"]  # objects: on the page, not the sidebar


def test_the_cut_keeps_titles_and_toctrees_only():
    from docutils import nodes
    from sphinx import addnodes

    sys.path.insert(0, str(DOCS / "_ext"))
    from titles_navigation import titles_only

    def item(title: str, *children: nodes.Node) -> nodes.list_item:
        entry = nodes.list_item("", addnodes.compact_paragraph("", "", nodes.reference("", title)))
        if children:
            entry += nodes.bullet_list("", *children)
        return entry

    tree = addnodes.toctree()
    toc = nodes.bullet_list(
        "", item("Page", item("Section", item("Deep")), item("Other", tree)), item("Solo")
    )
    cut = titles_only(toc)
    assert [len(top) for top in cut.children] == [2, 1]
    assert [type(n) for n in cut.children[0][1].children] == [addnodes.toctree]
    assert len(list(toc.findall(nodes.list_item))) == 5  # the page's own contents are untouched
    with_only = nodes.bullet_list("", item("Page", addnodes.only("", item("Shown"), expr="html")))
    assert titles_only(with_only).astext() == with_only.astext()  # Sphinx resolves it first: kept
