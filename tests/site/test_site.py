"""The built documentation site: it builds with warnings as errors, every internal link
and image resolves, the tutorials ran and end in a figure, the environment pages follow
Gymnasium's format and the API reference covers every public object."""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest
from PIL import Image

import optimizers
import posture_gym
from posture_gym.experiments.docs_site import DOCS, build_site
from tests.site.conftest import Page

EXTERNAL = ("http:", "https:", "mailto:", "data:", "javascript:")
TUTORIALS = sorted(p.stem for p in (DOCS / "tutorials").glob("*.md") if p.stem != "index")
ENV_PAGES = ("four_link_impulse", "vector", "mujoco", "mo")
GYMNASIUM_SECTIONS = (
    "Description",
    "Action Space",
    "Observation Space",
    "Rewards",
    "Starting State",
    "Episode End",
    "Arguments",
    "Version History",
)


def _target(page: Path, site: Path, ref: str) -> tuple[Path, str]:
    """The file and fragment an internal link or image of ``page`` points at."""
    parts = urlsplit(ref)
    path = unquote(parts.path)
    target = page if not path else (page.parent / path).resolve()
    if target.is_dir():
        target = target / "index.html"
    return target, parts.fragment


def test_there_are_pages_of_each_kind(pages):
    assert "index.html" in pages and "api/index.html" in pages and "reproduction.html" in pages
    assert {f"environments/{slug}.html" for slug in ENV_PAGES} <= set(pages)
    assert {f"tutorials/{name}.html" for name in TUTORIALS} <= set(pages)
    assert len(TUTORIALS) >= 8
    assert "benchmarks.html" in pages


def test_every_internal_link_and_image_resolves(site, pages):
    broken = []
    for name, page in pages.items():
        for ref in page.links + page.images:
            if ref.startswith(EXTERNAL) or ref == "#":
                continue
            target, fragment = _target(page.path, site, ref)
            if not target.is_file() or target.stat().st_size == 0:
                broken.append(f"{name}: {ref} (no file)")
            elif fragment and target.suffix == ".html":
                ids = pages[str(target.relative_to(site))].ids
                if fragment not in ids:
                    broken.append(f"{name}: {ref} (no #{fragment})")
    assert not broken, f"{len(broken)} broken links or images, e.g.:\n" + "\n".join(broken[:25])


def test_the_link_check_finds_a_broken_link(site, tmp_path):
    """The check above is not vacuous: a page with a missing file and a missing anchor fails it."""
    page = tmp_path / "page.html"
    page.write_text(
        '<a href="nowhere.html">x</a><a href="#nothing">y</a><img src="gone.png">', encoding="utf-8"
    )
    parsed = Page(page)
    missing = [ref for ref in parsed.links + parsed.images if not _target(page, tmp_path, ref)[0].is_file()]
    assert missing == ["nowhere.html", "gone.png"]
    assert "nothing" not in parsed.ids


@pytest.mark.parametrize("name", TUTORIALS)
def test_each_tutorial_ran_and_ends_in_a_figure(pages, site, name):
    html = (site / "tutorials" / f"{name}.html").read_text(encoding="utf-8")
    assert "output traceback" not in html and "CellExecutionError" not in html
    outputs = re.findall(
        r'<div class="cell_output docutils container">(.*?)</div>\s*</div>\s*</div>', html, re.S
    )
    assert outputs, f"{name} shows no cell output"
    last_cell = html[html.rindex('<div class="cell docutils container">') :]
    assert re.search(r'<img[^>]+src="\.\./_images/[^"]+\.png"', last_cell), (
        f"{name}'s last cell is not a figure"
    )


def test_each_tutorial_ran_in_under_a_minute(pages):
    """MyST-NB's execution table: every tutorial executed, each within 60 s of a core to
    itself (the limit scales with the test workers sharing the machine: with ``-n 2`` the
    other worker runs the rest of the suite beside the build; the PPO tutorial took 82 s
    so in a fresh clone, 14 s alone)."""
    html = pages["tutorials/index.html"].path.read_text(encoding="utf-8")
    rows = {}
    for row in re.findall(r"<tr[^>]*>(.*?)</tr>", html[html.index("Run Time") :], re.S):
        cells = [
            " ".join(re.sub(r"<[^>]+>", " ", cell).split())
            for cell in re.findall(r"<td>(.*?)</td>", row, re.S)
        ]
        if cells and cells[0].startswith("tutorials/"):
            rows[cells[0].removeprefix("tutorials/")] = cells[3]
    assert set(rows) == set(TUTORIALS)
    limit = 60.0 * int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    slow = {name: float(seconds) for name, seconds in rows.items() if float(seconds) >= limit}
    assert not slow, f"tutorials over {limit:.0f} s: {slow}"


@pytest.mark.parametrize("slug", ENV_PAGES)
def test_environment_pages_follow_gymnasiums_format(pages, site, slug):
    page = pages[f"environments/{slug}.html"]
    missing = [s for s in GYMNASIUM_SECTIONS if s not in page.headings]
    assert not missing, f"{slug} lacks {missing}; it has {page.headings}"
    text = page.path.read_text(encoding="utf-8")
    first_table = text[text.index("<table") : text.index("</table>")]
    rows = [
        " ".join(re.sub(r"<[^>]+>", " ", row).split())
        for row in re.findall(r"<tr[^>]*>(.*?)</tr>", first_table, re.S)
    ]
    filled = [row for row in rows if row]
    spaces = ["Action", "Observation", *(["Reward"] if slug == "mo" else [])]
    assert [row.split(" ")[0] for row in filled] == [*spaces, "Make", "Class"], rows
    assert "Box(" in filled[0] and "Box(" in filled[1]
    gifs = [ref for ref in page.images if ref.endswith(".gif")]
    assert gifs, f"{slug} has no animation"
    with Image.open(_target(page.path, site, gifs[0])[0]) as gif:
        assert gif.n_frames >= 30  # an episode, not a still


def _public_objects():
    """(module, name) of every public class and function defined in the two packages,
    deprecated 0.1 aliases aside."""
    for package in (posture_gym, optimizers):
        for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}."):
            if any(part.startswith("_") for part in info.name.split(".")):
                continue
            source = Path(importlib.util.find_spec(info.name).origin).read_text(encoding="utf-8")
            if "warn_moved(__name__" in source:
                continue
            module = importlib.import_module(info.name)
            for name, obj in vars(module).items():
                if name.startswith("_") or not (inspect.isclass(obj) or inspect.isfunction(obj)):
                    continue
                if getattr(obj, "__module__", None) == module.__name__:
                    yield module.__name__, name


def test_the_api_reference_documents_every_public_object(pages):
    objects = list(_public_objects())
    assert len(objects) > 200
    undocumented = []
    for module, name in objects:
        page = pages.get(f"api/generated/{module}.html")
        if page is None or f"{module}.{name}" not in page.ids:
            undocumented.append(f"{module}.{name}")
    assert not undocumented, f"{len(undocumented)} not in the API reference, e.g. {undocumented[:15]}"


def test_the_reproduction_page_embeds_the_runs_report(pages, site):
    page = pages["reproduction.html"]
    assert "reproduction/index.html" in page.links
    report = site / "reproduction" / "index.html"
    assert report.is_file() and "<table" in report.read_text(encoding="utf-8")


def test_without_the_docs_extra_the_build_says_which_extra_in_one_line(tmp_path):
    for argv in (
        ["-m", "posture_gym", "docs", "--out", str(tmp_path)],
        ["-m", "sphinx", "-b", "html", str(DOCS), str(tmp_path)],
    ):
        hide = "import sys; sys.modules['myst_nb'] = None; import runpy; "
        code = (
            hide + f"sys.argv = ['prog', *{argv[2:]!r}]; runpy.run_module({argv[1]!r}, run_name='__main__')"
        )
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert run.returncode != 0
        lines = [line for line in (run.stdout + run.stderr).splitlines() if "docs extra" in line]
        assert len(lines) == 1 and 'pip install -e ".[docs]"' in lines[0] and "myst-nb" in lines[0], (
            run.stderr
        )


def test_readmes_links_into_the_built_site_resolve(site):
    readme = (DOCS.parent / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\((docs/_build/html/[^)#\s]+)", readme)
    assert len(links) >= 4
    missing = [link for link in links if not (DOCS.parent / link).is_file()]
    assert not missing


@pytest.mark.parametrize("out", ["docs", ".", "docs/tutorials"])
def test_a_site_folder_over_the_sources_is_refused(out):
    pytest.importorskip("myst_nb")
    with pytest.raises(ValueError, match="over its sources"):
        build_site(DOCS.parent / out)


def test_a_folder_without_conf_py_is_refused_as_a_docs_source(tmp_path):
    pytest.importorskip("myst_nb")
    with pytest.raises(ValueError, match=r"no conf\.py"):
        build_site(tmp_path / "html", source=tmp_path)


def test_the_deprecated_modules_of_0_1_get_no_page(site, pages):
    """No page links one (a page of an earlier build may linger in the folder)."""
    deprecated = {
        f"api/generated/posture_gym.{path.stem}.html"
        for path in (DOCS.parent / "posture_gym").glob("*.py")
        if "warn_moved(__name__" in path.read_text(encoding="utf-8")
    }
    assert "api/generated/posture_gym.env.html" in deprecated
    targets = {
        str(_target(page.path, site, link)[0].relative_to(site))
        for name, page in pages.items()
        if name not in deprecated  # a page of an earlier build
        for link in page.links
        if not link.startswith(EXTERNAL)
    }
    assert "api/generated/posture_gym.envs.env.html" in targets
    assert not targets & deprecated


def test_a_terminated_build_stops_sphinx_at_once_and_says_interrupted(tmp_path):
    """SIGTERM (or Ctrl-C) ends ``posture-gym docs`` as every command ends: one line, status
    143, and nothing it started left running."""
    pytest.importorskip("myst_nb")
    source = tmp_path / "src"
    source.mkdir()
    marker = tmp_path / "sphinx-started"
    (source / "conf.py").write_text(
        f"import pathlib, time\npathlib.Path({str(marker)!r}).touch()\ntime.sleep(60)\n"
    )
    build = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "posture_gym",
            "docs",
            "--source",
            str(source),
            "--out",
            str(tmp_path / "out"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not marker.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert marker.exists()
    build.send_signal(signal.SIGTERM)
    out, err = build.communicate(timeout=30)
    assert build.returncode == 143 and err.strip().splitlines() == ["posture-gym docs: interrupted"], err
    left = subprocess.run(["pgrep", "-f", str(source)], capture_output=True, text=True)
    assert left.stdout.strip() == ""
