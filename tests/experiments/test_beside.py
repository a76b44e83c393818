"""Work beside the caller: its results in order, its writes in the caller's output set, and
stopped within a step, leaving no file, when the caller's block fails."""

from __future__ import annotations

import threading
import time

import pytest

from posture_gym.experiments.beside import beside
from posture_gym.experiments.optimize import run_to_budget
from posture_gym.experiments.outputs import output_set, write_text
from posture_gym.experiments.stopping import Stopped
from posture_gym.tuning.problem import PostureProblem


def test_the_steps_run_in_order_in_another_thread():
    caller = threading.get_ident()
    with beside([lambda: 1 + 1, threading.get_ident, lambda: "last"]) as work:
        results = work.result()
    assert results[0] == 2 and results[1] != caller and results[2] == "last"


def test_a_steps_error_reaches_the_caller_at_its_result():
    def broken():
        raise RuntimeError("a figure that cannot be drawn")

    with beside([broken]) as work, pytest.raises(RuntimeError, match="cannot be drawn"):
        work.result()


def test_its_writes_replace_their_files_with_the_callers_output_set(tmp_path):
    (tmp_path / "a.md").write_text("old")
    with output_set(), beside([lambda: write_text(tmp_path / "a.md", "new")]) as work:
        work.result()
        assert (tmp_path / "a.md").read_text() == "old"  # not before the set ends
    assert (tmp_path / "a.md").read_text() == "new"


def test_a_failing_block_stops_the_work_after_its_step_and_leaves_no_file(tmp_path):
    (tmp_path / "a.md").write_text("old")
    failed, ran = threading.Event(), []

    def first():  # still running when the block fails; its write then is refused
        failed.wait(5)
        time.sleep(0.05)
        try:
            write_text(tmp_path / "b.md", "new")
        except Stopped:
            ran.append("stopped")
            raise

    steps = [first, lambda: ran.append("second")]
    with pytest.raises(KeyboardInterrupt), output_set(), beside(steps):
        write_text(tmp_path / "a.md", "new")
        failed.set()
        raise KeyboardInterrupt  # a Ctrl-C in the caller
    assert ran == ["stopped"]  # waited for, and the step after it never ran
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md"]  # no temporary, no b.md
    assert (tmp_path / "a.md").read_text() == "old"


def test_an_optimization_beside_a_failing_block_stops_within_a_generation():
    """A long optimization beside the caller (the 1-iteration rerun of a reproduction) is
    not waited for to its end: it stops at its next generation."""
    problem = PostureProblem(horizon=50, record_history=False)
    started, stopped = threading.Event(), []

    def optimization():
        started.set()
        try:
            run_to_budget(problem, "mqea", 10, 1_000_000, seed=0)
        except Stopped:
            stopped.append(time.perf_counter())
            raise

    with pytest.raises(KeyboardInterrupt), beside([optimization]):
        started.wait(30)
        time.sleep(0.2)  # some generations in
        interrupted = time.perf_counter()
        raise KeyboardInterrupt
    assert stopped and stopped[0] - interrupted < 1.0


def test_a_failing_step_stops_the_block_at_its_next_generation_with_the_steps_error():
    """A reading that fails beside a long optimization ends the run then, with its error,
    not after the optimization."""
    problem = PostureProblem(horizon=50, record_history=False)

    def broken():
        time.sleep(0.2)
        raise RuntimeError("a reading that cannot be scored")

    start = time.perf_counter()
    with pytest.raises(RuntimeError, match="cannot be scored"), beside([broken]):
        run_to_budget(problem, "mqea", 10, 20_000, seed=0)  # about 10 s to its end
    assert time.perf_counter() - start < 3.0


def test_a_failure_the_block_never_asked_about_is_raised_as_it_ends():
    def broken():
        raise RuntimeError("a figure that cannot be drawn")

    with pytest.raises(RuntimeError, match="cannot be drawn"), beside([broken]) as work:
        while not work.done():
            time.sleep(0.01)  # a block without a check, that ends normally
