"""Every script in ``examples/`` runs to the end (pymoo's ``tests/test_examples.py`` pattern)."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))
SLOW = {"rl_baseline.py"}
"""Examples that train an agent for minutes: run with ``-m slow``."""


def test_every_example_is_listed():
    assert len(EXAMPLES) >= 5 and all(p.read_text().startswith('"""') for p in EXAMPLES)


@pytest.mark.parametrize(
    "path",
    [pytest.param(p, marks=pytest.mark.slow) if p.name in SLOW else p for p in EXAMPLES],
    ids=lambda p: p.name,
)
def test_example_runs(path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # what an example writes stays in the test's folder
    runpy.run_path(str(path), run_name="__main__")
    assert capsys.readouterr().out.strip()  # every example reports what it did
