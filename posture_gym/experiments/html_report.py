"""``index.html``: one self-contained page of a run's outputs.

A run folder holds many files (Markdown tables, PNG figures, GIF animations, a JSON
record); :func:`write_index` gathers them into one page that opens in any browser with no
network: the settings and command, every table (rendered from its Markdown), every figure
and animation (embedded as ``data:`` URIs) and relative links to the raw files. It is
written atomically like every other output (and inside the run's
:func:`~posture_gym.experiments.outputs.output_set`, so it never describes a set of files
that was not written).
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any
from urllib.parse import quote

from posture_gym._version import __version__
from posture_gym.experiments.outputs import clean, staged, staged_files, write_text, written_files

INDEX = "index.html"
SUMMARY_LINK = '<a href="#summary">Summary</a>'

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2rem auto; max-width: 75rem; padding: 0 1rem;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6rem; } h2 { font-size: 1.3rem; border-bottom: 1px solid #ddd; margin-top: 2.2rem; }
h3 { font-size: 1.1rem; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.85rem; display: block; overflow-x: auto; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: left; vertical-align: top; }
th { background: #f3f3f3; } tr:nth-child(even) td { background: #fafafa; }
code { background: #f3f3f3; padding: 0 0.2rem; border-radius: 3px; }
pre { background: #f6f6f6; padding: 0.8rem; overflow-x: auto; font-size: 0.8rem; }
figure { margin: 1rem 0; } figcaption { font-size: 0.85rem; color: #555; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
.gifs { display: flex; flex-wrap: wrap; gap: 1rem; } .gifs figure { width: 22rem; }
nav a { margin-right: 1rem; }
"""

_TABLE_ORDER = (
    "table3",
    "table4",
    "validation",
    "readings",
    "robustness",
    "sweep",
    "optimizers",
    "controllers",
)


def _inline(text: str) -> str:
    """Markdown's inline code and bold as HTML (the rest escaped)."""
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def markdown_to_html(text: str) -> str:
    """The Markdown the experiments write (headings, paragraphs, pipe tables, lists) as
    HTML. Not a general Markdown renderer: what posture-gym's tables use, escaped."""
    blocks: list[str] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
        elif line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")) + 2, 6)  # below the page's h1 and its h2 sections
            blocks.append(f"<h{level}>{_inline(line.lstrip('#').strip())}</h{level}>")
            i += 1
        elif line.lstrip().startswith("|"):
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            body = [r for r in rows[1:] if not all(re.fullmatch(r":?-+:?", c) for c in r if c)]
            head = "".join(f"<th>{_inline(c)}</th>" for c in rows[0])
            cells = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body)
            blocks.append(f"<table><thead><tr>{head}</tr></thead><tbody>{cells}</tbody></table>")
        elif re.match(r"\s*([-*]|\d+\.)\s", line):
            items = []
            while i < len(lines) and re.match(r"\s*([-*]|\d+\.)\s", lines[i]):
                items.append(re.sub(r"^\s*([-*]|\d+\.)\s+", "", lines[i]))
                i += 1
            blocks.append("<ul>" + "".join(f"<li>{_inline(t)}</li>" for t in items) + "</ul>")
        else:
            para = []
            while i < len(lines) and lines[i].strip() and not re.match(r"\s*(#|\||[-*]\s|\d+\.\s)", lines[i]):
                para.append(lines[i].strip())
                i += 1
            blocks.append(f"<p>{_inline(' '.join(para))}</p>")
    return "\n".join(blocks)


def _data_uri(path: Path) -> str:
    kind = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".svg": "image/svg+xml"}[
        path.suffix
    ]
    return f"data:{kind};base64,{base64.b64encode(staged(path).read_bytes()).decode('ascii')}"


def _order(path: Path) -> tuple[int, str]:
    name = path.stem
    rank = next((k for k, prefix in enumerate(_TABLE_ORDER) if name.startswith(prefix)), len(_TABLE_ORDER))
    return rank, str(path)


def _files(folder: Path, written: Iterable[Path] | None) -> list[Path]:
    """The run's files: ``written`` if given (relative to ``folder`` or absolute); inside an
    output set, the files the set writes in ``folder``; else every file in ``folder`` (a
    subfolder is another command's, with its own page); never hidden or temporary ones or
    the page itself."""
    if written is None:  # inside a run's output set: the files it writes, not others beside them
        inside = written_files(folder)  # directly in folder, by their final paths
        written = None if inside is None else [p.name for p in inside]
    if written is not None:
        root = folder.resolve()
        paths = [
            folder / (Path(p).resolve().relative_to(root) if Path(p).is_absolute() else p) for p in written
        ]
    else:
        paths = staged_files(folder)
    return sorted(
        {
            p
            for p in paths
            if staged(p).is_file()
            and p.name != INDEX
            and not any(part.startswith(".") for part in p.relative_to(folder).parts)
        }
    )


def _summary_table(name: str, values: Mapping[str, Any]) -> str:
    """One verdict table: each name with its value (True: holds, False: fails)."""

    def shown(v: Any) -> str:
        if isinstance(v, bool):
            return "holds" if v else "fails"
        return "n/a" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v)

    rows = "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(shown(v))}</td></tr>" for k, v in values.items()
    )
    return f"<section><h3>{html.escape(name)}</h3><table><tbody>{rows}</tbody></table></section>"


def render_index(
    folder: str | Path,
    title: str,
    settings: Mapping[str, Any] | None = None,
    command: list[str] | None = None,
    written: Iterable[Path] | None = None,
    summary: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """The page :func:`write_index` writes, as a string."""
    folder = Path(folder)
    files = _files(folder, written)
    rel = lambda p: p.relative_to(folder).as_posix()  # noqa: E731
    link = lambda p: f'<a href="{html.escape(quote(rel(p)))}">{html.escape(rel(p))}</a>'  # noqa: E731
    tables = sorted((p for p in files if p.suffix == ".md"), key=_order)
    figures = [p for p in files if p.suffix in (".png", ".jpg", ".svg")]
    animations = [p for p in files if p.suffix == ".gif"]

    def figure(p: Path) -> str:
        image = f'<img src="{_data_uri(p)}" alt="{html.escape(p.stem)}">'
        return f"<figure>{image}<figcaption>{link(p)}</figcaption></figure>"

    where = html.escape(str(folder))
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        '<link rel="icon" href="data:,">',  # no favicon request: the page needs nothing but itself
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f"<p>Written by posture-gym {html.escape(__version__)} into <code>{where}</code>. Every table, "
        "figure and animation of the folder is on this page; the raw files are linked at the end.</p>",
        f'<nav>{SUMMARY_LINK if summary else ""}<a href="#tables">Tables</a><a href="#figures">Figures</a>'
        '<a href="#animations">Animations</a><a href="#files">Files</a></nav>',
    ]
    if command:
        parts.append(f"<h2>Command</h2><pre>{html.escape(' '.join(map(str, command)))}</pre>")
    if settings:
        text = html.escape(json.dumps(clean(dict(settings)), indent=1, sort_keys=True), quote=False)
        parts.append(
            f"<h2>Settings</h2><details><summary>the run's settings</summary><pre>{text}</pre></details>"
        )
    if summary:
        parts.append('<h2 id="summary">Summary</h2>')
        parts += [_summary_table(name, values) for name, values in summary.items()]
    parts.append('<h2 id="tables">Tables</h2>')
    for p in tables:
        body = markdown_to_html(staged(p).read_text(encoding="utf-8", errors="replace"))
        parts.append(f"<section><p>{link(p)}</p>{body}</section>")
    parts.append('<h2 id="figures">Figures</h2>')
    parts += [figure(p) for p in figures]
    parts.append('<h2 id="animations">Animations</h2><div class="gifs">')
    parts += [figure(p) for p in animations]
    parts.append('</div><h2 id="files">Files</h2><ul>')
    parts += [f"<li>{link(p)} ({staged(p).stat().st_size:,} bytes)</li>" for p in files]
    parts.append("</ul></body></html>")
    return "\n".join(parts) + "\n"


def write_index(
    folder: str | Path,
    title: str,
    settings: Mapping[str, Any] | None = None,
    command: list[str] | None = None,
    written: Iterable[Path] | None = None,
    summary: Mapping[str, Mapping[str, Any]] | None = None,
) -> Path:
    """Write ``FOLDER/index.html``: a self-contained page of the run's settings, command,
    verdicts, tables, figures and animations, with links to the raw files.

    Args:
        folder: the run's output folder.
        title: the page's title.
        settings: the run's settings (shown as JSON).
        command: the command line that made the run.
        written: the files to show (default: every file in ``folder``, not in its
            subfolders, as it will be
            when the current :func:`~posture_gym.experiments.outputs.output_set` ends:
            files it is writing are read from their temporaries).
        summary: the run's verdicts, shown first: tables by title of name to value
            (True reads "holds", False "fails").

    Returns:
        The page's path.
    """
    folder = Path(folder)
    return write_text(folder / INDEX, render_index(folder, title, settings, command, written, summary))
