"""index.html: one self-contained page of a run's settings, tables, figures and animations."""

import base64
import json
from html.parser import HTMLParser
from pathlib import Path

import pytest

from posture_gym.cli import main
from posture_gym.experiments.html_report import markdown_to_html, write_index
from posture_gym.experiments.outputs import output_set, staged, write_text

TINY = ["--generations", "0", "--pop-size", "10", "--no-readings", "--dpi", "30", "--quiet"]
TINY += ["--no-feasible", "--no-validate"]
SIGNATURES = {"image/png": b"\x89PNG\r\n\x1a\n", "image/gif": b"GIF8"}


class Page(HTMLParser):
    """The images, links, table cells and title of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.images, self.links, self.cells, self.title, self._in = [], [], [], "", None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs["src"])
        elif tag == "a":
            self.links.append(attrs["href"])
        self._in = tag

    def handle_data(self, data):
        if self._in in ("td", "th"):
            self.cells.append(data.strip())
        elif self._in == "title":
            self.title += data


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "run"
    assert main(["reproduce", "--out", str(out), *TINY]) == 0
    page = Page()
    page.feed((out / "index.html").read_text(encoding="utf-8"))
    return out, page


def test_a_reproduction_writes_one_page_of_every_table_figure_and_animation(run):
    out, page = run
    assert page.title == "posture-gym reproduce"
    pngs, gifs = sorted(out.glob("*.png")), sorted(out.glob("*.gif"))
    assert pngs and gifs and len(page.images) == len(pngs) + len(gifs)
    for src in page.images:  # embedded: the page opens with no network and no other file
        kind, _, data = src.removeprefix("data:").partition(";base64,")
        assert base64.b64decode(data).startswith(SIGNATURES[kind])
    assert "Case 1 (belief)" in page.cells and "f1 (deg)" in page.cells  # Table III, as a table
    rows = [
        line
        for line in (out / "table3.md").read_text(encoding="utf-8").splitlines()
        if line.startswith("| Case")
    ]
    assert len(rows) == 4 and all(row.split("|")[2].strip() in page.cells for row in rows)  # each f1 cell
    for link in page.links:  # every link is a file of the folder or an anchor of the page
        assert link.startswith("#") or (out / link).is_file(), link
    assert {"run.json", "table3.md", "fig2_front.png"} <= set(page.links)
    text = (out / "index.html").read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text
    record = json.loads((out / "run.json").read_text())
    assert f'"horizon": {record["settings"]["horizon"]}' in text  # the run's settings are on the page
    for check, held in record["qualitative_checks"].items():  # the verdicts too, first
        assert check in page.cells and ("holds" if held else "fails") in page.cells
    assert text.index('id="summary"') < text.index('id="tables"')


def test_the_page_is_rewritten_with_the_run_and_lists_only_the_folders_own_files(run, tmp_path):
    out, _ = run
    (out / "notes").mkdir(exist_ok=True)
    (out / "notes" / "mine.md").write_text("# not of this run\n")
    write_index(out, "again")
    page = Page()
    page.feed((out / "index.html").read_text(encoding="utf-8"))
    assert page.title == "again" and "notes/mine.md" not in page.links


def test_a_page_written_inside_an_output_set_shows_the_new_files_not_the_old(tmp_path):
    write_text(tmp_path / "table3.md", "| a |\n|---|\n| old |\n")
    with output_set():
        write_text(tmp_path / "table3.md", "| a |\n|---|\n| new |\n")
        assert staged(tmp_path / "table3.md") != tmp_path / "table3.md"
        write_index(tmp_path, "run")
        assert not (tmp_path / "index.html").exists()  # renamed into place with the rest
    page = Page()
    page.feed((tmp_path / "index.html").read_text(encoding="utf-8"))
    assert "new" in page.cells and "old" not in page.cells
    assert staged(tmp_path / "table3.md") == tmp_path / "table3.md"


def test_a_page_of_a_relative_folder_shows_its_files(tmp_path, monkeypatch):
    """``--out out`` (a relative folder) once gave a page with no table, figure or file."""
    monkeypatch.chdir(tmp_path)
    Path("out").mkdir()
    with output_set():
        write_text(Path("out") / "table3.md", "| a |\n|---|\n| new |\n")
        write_index("out", "run")
    page = Page()
    page.feed((tmp_path / "out" / "index.html").read_text(encoding="utf-8"))
    assert "new" in page.cells
    assert 'href="table3.md"' in (tmp_path / "out" / "index.html").read_text(encoding="utf-8")


def test_markdown_tables_headings_lists_and_code_become_escaped_html():
    text = "# Title\n\nSome `code` and **bold** <b>.\n\n| a | b |\n|---|:-:|\n| 1 < 2 | x |\n\n- one\n- two\n"
    out = markdown_to_html(text)
    assert "<h3>Title</h3>" in out  # below the page's own h2 sections
    assert "<p>Some <code>code</code> and <strong>bold</strong> &lt;b&gt;.</p>" in out
    assert (
        "<thead><tr><th>a</th><th>b</th></tr></thead><tbody><tr><td>1 &lt; 2</td><td>x</td></tr></tbody>"
        in out
    )
    assert "<ul><li>one</li><li>two</li></ul>" in out


def test_other_commands_write_their_page_too(tmp_path):
    sweep = tmp_path / "sweep"
    args = ["--seeds", "2", "--algorithms", "random", "--budget", "20", "--pop-size", "10", "--quiet"]
    assert main(["sweep", "--out", str(sweep), *args, "--workers", "1"]) == 0
    page = Page()
    page.feed((sweep / "index.html").read_text(encoding="utf-8"))
    assert page.title == "posture-gym sweep" and "sweep.md" in page.links and "sweep.json" in page.links
    assert Path(sweep / "sweep.md").is_file()


def test_a_runs_page_shows_its_own_files_not_others_beside_them(tmp_path):
    (tmp_path / "latin.md").write_bytes(b"\xff\xfe not UTF-8")  # someone else's, undecodable
    (tmp_path / "keep.md").write_text("| mine |\n|---|\n| x |\n")
    with output_set(tmp_path, ("table*.md",)):
        write_text(tmp_path / "table3.md", "| a |\n|---|\n| new |\n")
        write_text(tmp_path / "x#y 100%.md", "| b |\n|---|\n| odd name |\n")
        write_index(tmp_path, "run")
    page = Page()
    page.feed((tmp_path / "index.html").read_text(encoding="utf-8"))
    assert "new" in page.cells and "mine" not in page.cells  # keep.md is not this run's
    assert "x%23y%20100%25.md" in page.links  # a name with # and % still links to its file
    assert (tmp_path / "latin.md").exists() and (tmp_path / "keep.md").exists()
