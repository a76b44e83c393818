"""Heavy checks, deselected by default: run with ``python -m pytest -m slow``."""

import subprocess
import sys
import time

import numpy as np
import pytest

from posture_gym.tuning.problem import PostureProblem

pytestmark = pytest.mark.slow


def test_default_reproduction_finishes_within_a_minute(tmp_path):
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "posture_gym.cli", "reproduce", "--out", str(tmp_path), "--quiet"],
        check=True,
        capture_output=True,
    )
    assert time.perf_counter() - start < 60.0
    assert (tmp_path / "readings.md").is_file() and len(list(tmp_path.glob("anim_*.gif"))) == 4
    assert "1 ILQR iteration" in (tmp_path / "table3_one_iteration.md").read_text()


def test_converged_ilqr_stands_for_most_random_weights():
    problem = PostureProblem(max_iter=40, tol=1e-8, record_history=False)
    weights = np.random.default_rng(5).uniform(problem.xl, problem.xu, (50, 12))
    objectives, result, _ = problem.simulate(weights)
    assert (result.status == "converged").mean() > 0.9
    assert objectives.fell.sum() <= 5
