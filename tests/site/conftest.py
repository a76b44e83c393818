"""The documentation site, built once per test session as a reader gets it.

``posture-gym docs`` builds ``docs/`` into ``docs/_build/html`` with warnings as errors,
executing the tutorials (their cache beside it makes a second session's build warm). The
tests read the built HTML; the browser tests open it in the system's Chromium.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from posture_gym.experiments.docs_site import DOCS, missing_requirements, requirements_message

SITE = DOCS / "_build" / "html"
ARTIFACTS = DOCS / "_build" / "screenshots"
"""Where the browser tests keep their screenshots (a test artifact, not committed)."""


class Page(HTMLParser):
    """The links, images, ids and text of one built page."""

    def __init__(self, path: Path) -> None:
        super().__init__(convert_charrefs=True)
        self.path, self.links, self.images, self.ids, self.headings = path, [], [], set(), []
        self._heading: list[str] | None = None
        self.feed(path.read_text(encoding="utf-8"))

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(a["id"])
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])
        if tag in ("img", "iframe", "script") and a.get("src"):
            (self.images if tag == "img" else self.links).append(a["src"])
        if tag == "link" and a.get("href"):
            self.links.append(a["href"])
        if tag in ("h1", "h2", "h3"):
            self._heading = []

    def handle_data(self, data: str) -> None:
        if self._heading is not None:
            self._heading.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag in ("h1", "h2", "h3") and self._heading is not None:
            self.headings.append(" ".join("".join(self._heading).replace("¶", "").split()))
            self._heading = None


@functools.cache
def _build() -> tuple[int, str]:
    """Build the site once per session (a failed build is not retried by every test)."""
    env = {**os.environ, "POSTURE_GYM_COMPILE_NOTICE": "0", "PYTHONWARNINGS": "ignore"}
    build = subprocess.run(
        [sys.executable, "-m", "posture_gym", "docs", "--quiet", "--fresh", "--out", str(SITE)],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    return build.returncode, f"{build.stdout[-4000:]}\n{build.stderr[-8000:]}"


@pytest.fixture(scope="session")
def site() -> Path:
    """The built site's folder (the build's messages in the failure when it fails)."""
    missing = missing_requirements()
    if missing:
        pytest.skip(requirements_message(missing))
    status, messages = _build()
    assert status == 0, f"the docs build failed:\n{messages}"
    return SITE


@pytest.fixture(scope="session")
def pages(site: Path) -> dict[str, Page]:
    """Every built HTML page, parsed, by its path relative to the site."""
    return {str(p.relative_to(site)): Page(p) for p in sorted(site.rglob("*.html"))}
