"""The documentation build with and without ``docs/_ext/titles_navigation.py``, side by side.

Each build is a fresh Sphinx process reading every page again (``-E``) into a folder of its
own, with the tutorials' execution cache as it is (run ``posture-gym docs`` once first, so
that no tutorial executes in the timing); without the extension, its ``setup`` is replaced
by one that connects nothing, which is furo's own sidebar. Rounds alternate the order; the
median counts. The built HTML of the two must be the same, page for page.

    python benchmarks/docs_build.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import filecmp
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

CHILD = """
if {without!r}:  # docs/_ext is on PYTHONPATH, as conf.py puts it
    import titles_navigation
    titles_navigation.setup = lambda app: {{"parallel_read_safe": True, "parallel_write_safe": True}}
from sphinx.cmd.build import main
raise SystemExit(main(["-E", "-q", "-b", "html", {docs!r}, {out!r}]))
"""


def build(out: Path, without: bool) -> float:
    code = CHILD.format(without=without, docs=str(DOCS), out=str(out))
    path = os.pathsep.join([str(DOCS / "_ext"), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path, "POSTURE_GYM_COMPILE_NOTICE": "0"}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    return time.perf_counter() - start


def same_html(a: Path, b: Path) -> bool:
    pages = sorted(p.relative_to(a) for p in a.rglob("*.html"))
    return pages == sorted(p.relative_to(b) for p in b.rglob("*.html")) and all(
        filecmp.cmp(a / p, b / p, shallow=False) for p in pages
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    times: dict[bool, list[float]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        outs = {False: Path(tmp) / "with", True: Path(tmp) / "without"}
        for r in range(args.rounds):
            for without in (False, True) if r % 2 == 0 else (True, False):
                times[without].append(build(outs[without], without))
                name = "furo alone" if without else "titles_navigation"
                print(f"round {r + 1}: {name} {times[without][-1]:.1f} s")
        same = same_html(outs[False], outs[True])
    ours, furo = statistics.median(times[False]), statistics.median(times[True])
    print(f"\nmedian of {args.rounds} rounds (each round's order the last one's reversed)\n")
    print("| docs build (warm tutorials, -E) | seconds | ratio |")
    print("|---|---|---|")
    print(f"| with titles_navigation | {ours:.1f} | {ours / furo:.2f} |")
    print(f"| furo's sidebar alone | {furo:.1f} | 1.00 |")
    print(f"\nevery page's HTML the same: {same}")
    if not same:
        raise SystemExit("the two builds differ")


if __name__ == "__main__":
    main()
