"""The site and a run's report as a reader sees them: opened in a real headless Chromium
(Debian's, driven by Playwright without a browser download), each page renders, every
image loads and the console shows no error. Screenshots go to ``docs/_build/screenshots``.
"""

from __future__ import annotations

import functools
import shutil
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

import pytest

from tests.site.conftest import ARTIFACTS

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = [  # without the networking ones Chromium calls home at start, refused on a closed network
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
PAGES = {
    "index": "index.html",
    "tutorial": "tutorials/first_steps.html",
    "environment": "environments/four_link_impulse.html",
    "run_report": "reproduction/index.html",
}

playwright = pytest.importorskip(
    "playwright.sync_api", reason="the browser checks need playwright (test extra)"
)
if CHROMIUM is None:
    pytest.skip("the browser checks need Chromium: apt-get install chromium", allow_module_level=True)


class _Quiet(SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def server(site):
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(site)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture(scope="module")
def browser():
    with playwright.sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        yield chromium
        chromium.close()


def _open(browser, url):
    """Load ``url``; return the page, its console errors and its failed requests."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors, failed = [], []
    page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("requestfailed", lambda request: failed.append(request.url))
    page.on(
        "response",
        lambda response: (
            failed.append(f"{response.status} {response.url}") if response.status >= 400 else None
        ),
    )
    page.goto(url, wait_until="load")
    page.wait_for_load_state("networkidle")
    return page, errors, failed


@pytest.mark.parametrize("name", list(PAGES))
def test_the_page_renders_with_every_image_and_no_console_error(browser, server, name):
    page, errors, failed = _open(browser, f"{server}/{PAGES[name]}")
    try:
        assert page.title().strip()
        assert len(page.inner_text("body")) > 300
        images = page.evaluate(
            "Array.from(document.images).map(i => [i.src.slice(0, 80), i.complete && i.naturalWidth > 0])"
        )
        assert images, f"{name} shows no image"
        assert all(ok for _, ok in images), [src for src, ok in images if not ok]
        assert not errors and not failed, (errors, failed)
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / f"{name}.png"))
    finally:
        page.close()


def test_a_missing_image_is_caught(browser, server, site):
    """The checks above can fail: a page whose image is missing shows it."""
    broken = site / "_broken_image_probe.html"
    broken.write_text('<html><head><title>x</title></head><body><img src="nowhere.png"></body></html>')
    try:
        page, errors, failed = _open(browser, f"{server}/{broken.name}")
        images = page.evaluate("Array.from(document.images).map(i => i.complete && i.naturalWidth > 0)")
        page.close()
        assert images == [False] and failed
    finally:
        broken.unlink()
