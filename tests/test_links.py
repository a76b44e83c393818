"""Every relative link in README.md and in docs/ points at a file (or a heading) that exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILT = ("docs/_build/", "docs/environments/", "docs/api/generated/")
"""What ``posture-gym docs`` writes (the site, the pages it generates): links into the
built site are checked once it is built (``tests/site``), not here."""
PAGES = [
    ROOT / "README.md",
    *sorted(p for p in (ROOT / "docs").rglob("*.md") if not str(p.relative_to(ROOT)).startswith(BUILT)),
]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def anchors(page: Path) -> set[str]:
    """GitHub's anchors of a page's headings (with a MyST ``{include}``, the included page's)."""
    out = set()
    text = page.read_text()
    for included in re.findall(r"^```\{include\} (\S+)", text, flags=re.MULTILINE):
        out |= anchors((page.parent / included).resolve())
    for line in text.splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            out.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return out


def relative_links(page: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.DOTALL)  # code blocks hold no links
    links = [m for m in LINK.findall(text) if not re.match(r"[a-z]+:", m)]
    built = tuple(str(ROOT / folder) for folder in BUILT)
    return [m for m in links if not str((page.parent / m.partition("#")[0]).resolve()).startswith(built)]


def test_the_pages_have_links_to_check():
    assert sum(len(relative_links(p)) for p in PAGES) >= 20


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    broken = []
    for link in relative_links(page):
        target, _, anchor = link.partition("#")
        path = (page.parent / target).resolve() if target else page
        if not path.exists():
            broken.append(link)
        elif anchor and path.suffix == ".md" and anchor not in anchors(path):
            broken.append(link)
    assert not broken


def test_every_test_the_reliability_page_cites_exists():
    """docs/reliability.md lists guarantees with the tests that hold them: each must be real."""
    text = (ROOT / "docs" / "reliability.md").read_text()
    cited = re.findall(r"`(tests/[\w/]+\.py)((?:::\w+)?)`", text)
    assert len(cited) >= 15
    for path, name in cited:
        source = (ROOT / path).read_text()
        if name:
            assert re.search(rf"^def {name[2:]}\(", source, flags=re.M), f"{path}{name} does not exist"
    # the `::name` shorthand after a first citation refers to the same file
    for name in re.findall(r"`::(\w+)`", text):
        assert any(
            re.search(rf"^def {name}\(", (ROOT / path).read_text(), flags=re.M) for path, _ in cited
        ), f"::{name} is no test of the files cited"
