"""``posture-gym compile`` and the line a first compilation writes."""

from __future__ import annotations

import dataclasses
import io
import os
import signal
import sys
import time

import numpy as np
import pytest
from numba import njit
from numba.core import event

import posture_gym.cli as cli
from posture_gym.experiments import compilation
from posture_gym.experiments.compilation import PATHS, compile_paths
from posture_gym.kernels.compile_log import NOTICE_VARIABLE, CompileLog


def _kernel(module):
    """A fresh numba function that looks defined in ``module`` (never compiled yet)."""
    namespace = {"__name__": module}
    exec("def fake(x):\n    return x + 1\n", namespace)
    return njit(cache=False)(namespace["fake"])


@pytest.fixture
def log():
    listening = CompileLog(stream=io.StringIO())
    event.register("numba:compile", listening)
    yield listening
    event.unregister("numba:compile", listening)


def test_the_first_compilation_says_so_in_one_line_with_its_time_and_quick_later_ones_not(log, monkeypatch):
    monkeypatch.delenv(NOTICE_VARIABLE, raising=False)  # the test session silences it
    fake = _kernel("posture_gym._fake")
    assert fake(1) == 2 and fake(2) == 3  # one compilation: int
    assert fake(1.5) == 2.5  # a second (float), well under a second
    lines = log._stream.getvalue().splitlines()
    assert len(lines) == 1  # said as the first one starts; neither took a second
    assert lines[0].startswith("posture-gym: compiling kernels for their first use")
    assert "posture-gym compile" in lines[0]
    assert [r.kernel for r in log.records] == ["posture_gym._fake.fake"] * 2
    assert all(r.seconds > 0 for r in log.records)


def test_a_slow_compilation_reports_its_time_in_a_line_of_its_own(log, monkeypatch):
    monkeypatch.delenv(NOTICE_VARIABLE, raising=False)
    monkeypatch.setattr("posture_gym.kernels.compile_log.SLOW_SECONDS", 0.0)
    _kernel("posture_gym._fake")(1)
    first, timed = log._stream.getvalue().splitlines()
    assert first.startswith("posture-gym: compiling kernels")
    assert timed.startswith("posture-gym: compiled fake in ") and timed.endswith(" s")
    with log.muted():
        _kernel("posture_gym._fake")(1)
    assert len(log._stream.getvalue().splitlines()) == 2 and len(log.records) == 2


def test_the_notice_can_be_silenced_and_other_packages_kernels_are_not_ours(log, monkeypatch):
    monkeypatch.setenv(NOTICE_VARIABLE, "0")
    _kernel("posture_gym._fake")(1)
    _kernel("someone_else")(1)
    assert log._stream.getvalue() == ""
    assert [r.kernel for r in log.records] == ["posture_gym._fake.fake"]


def test_compile_lists_its_paths_and_refuses_an_unknown_one_in_one_line(capsys):
    assert cli.main(["compile", "--list"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in listed] == list(PATHS)
    assert cli.main(["compile", "--list", "env"]) == 2
    assert "leave out the path names" in capsys.readouterr().err
    assert cli.main(["compile", "env", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown compile path 'nope'" in err and "vector-env" in err
    with pytest.raises(ValueError, match="unknown compile path"):
        compile_paths(["nope"], progress=False)


def test_compile_runs_a_path_and_reports_it(capsys):
    assert cli.main(["compile", "env", "--quiet", "--verbose"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[0] == "env" and out[-1].split()[0] == "total"
    done = compile_paths(["env"], progress=False)  # now cached: nothing compiles again
    assert done[0].path == "env" and done[0].compiled == () and np.isfinite(done[0].seconds)


def test_parallel_compilation_splits_the_paths_by_their_expected_time():
    names = list(PATHS)
    assert compilation._split(names, 1) == [names]
    assert compilation._split(["feasible", "env", "paper"], 1) == [["env", "paper", "feasible"]]
    two = compilation._split(names, 2)
    assert sorted(n for group in two for n in group) == sorted(names) and len(two) == 2
    solver = next(group for group in two if "paper" in group)
    assert {"feasible", "mpc"} <= set(solver)  # the solver's paths share its kernels: one process
    assert solver.index("paper") < solver.index("feasible")
    loads = sorted(sum(PATHS[n].seconds for n in group) for group in two)
    assert loads[0] >= 0.5 * loads[1]  # about balanced
    assert compilation._split(["env", "mpc"], 8) == [["env"], ["mpc"]]  # mpc alone: its after is absent
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="jobs must be"):
            compile_paths(["env"], progress=False, jobs=bad)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["compile", "env", "--jobs", "0"])
    assert exit_.value.code == 2


def test_a_second_process_compiles_its_share_and_reports_it(capsys):
    done = compile_paths(["env", "mpc"], progress=False, jobs=2)  # mpc: a helper process
    assert [d.path for d in done] == ["env", "mpc"]
    assert all(np.isfinite(d.seconds) and d.seconds > 0 for d in done)
    assert compilation.uncompiled(["env", "mpc"]) == []


def test_a_failed_helper_process_is_an_error_that_names_its_paths(monkeypatch):
    def failing(group):
        code = "import sys; sys.stderr.write('boom: the helper broke\\n'); sys.exit(3)"
        return compilation.subprocess.Popen(
            [sys.executable, "-c", code],
            stdout=compilation.subprocess.PIPE,
            stderr=compilation.subprocess.PIPE,
            text=True,
        )

    monkeypatch.setattr(compilation, "_start_helper", failing)
    with pytest.raises(
        RuntimeError, match="compiling mpc in a second process failed: boom: the helper broke"
    ):
        compile_paths(["env", "mpc"], progress=False, jobs=2)


def test_a_compiled_path_leaves_a_stamp_that_goes_with_the_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(compilation, "_stamp_folder", lambda: tmp_path)
    assert compilation.uncompiled(["mpc", "env"]) == ["mpc", "env"]
    compile_paths(["mpc"], progress=False)
    assert compilation.uncompiled(["mpc", "env"]) == ["env"]
    for stamp in tmp_path.iterdir():  # the cache deleted
        stamp.unlink()
    assert compilation.uncompiled(["mpc"]) == ["mpc"]


def test_ctrl_c_that_numba_swallows_is_still_ctrl_c(monkeypatch):
    def swallowed():  # what numba does: llvmlite's callback eats the interrupt, numba raises after
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
        except KeyboardInterrupt:
            pass
        raise RuntimeError("no compiled object yet for <Library '_advance_block'>")

    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (not a worker)
    try:
        monkeypatch.setitem(PATHS, "env", dataclasses.replace(PATHS["env"], run=swallowed))
        with pytest.raises(KeyboardInterrupt):
            compile_paths(["env"], progress=False)
        monkeypatch.setitem(PATHS, "env", dataclasses.replace(PATHS["env"], run=lambda: 1 / 0))
        with pytest.raises(ZeroDivisionError):  # an error without Ctrl-C stays that error
            compile_paths(["env"], progress=False)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)


def test_helpers_compile_their_share_in_one_process_each(monkeypatch):
    started = []

    def record(command, **kwargs):
        started.append(command)
        raise OSError("not started")

    monkeypatch.setattr(compilation.subprocess, "Popen", record)
    with pytest.raises(OSError):
        compilation._start_helper(["env", "mpc"])
    assert started[0][-2:] == ["--jobs", "1"] and "--json" in started[0]
