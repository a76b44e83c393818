"""The benchmark scripts load: they import the installed package (never each other, the CLI,
or anything by path), and run only under ``__main__``."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("path", BENCHMARKS, ids=lambda p: p.name)
def test_benchmark_loads_without_running(path):
    text = path.read_text()
    assert 'if __name__ == "__main__":' in text
    assert (
        "sys.path" not in text and "from posture_gym.cli" not in text and "import posture_gym.cli" not in text
    )
    assert not any(f"import {other.stem}" in text for other in BENCHMARKS)
    names = runpy.run_path(str(path), run_name="benchmark_under_test")
    assert callable(names["main"])
