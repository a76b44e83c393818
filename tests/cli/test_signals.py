"""SIGTERM ends a command as Ctrl-C does: its cluster closed, its checkpoints kept."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.slow  # a sweep of two workers on a cold cache: one to three minutes
def test_sigterm_of_a_sweep_is_an_interrupt_with_no_leaked_semaphores(tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_text('seeds = [1, 2, 3, 4]\nalgorithms = ["mqea", "nsga2"]\nbudget = 400\npop_size = 10\n')
    out = tmp_path / "S"
    argv = [sys.executable, "-m", "posture_gym", "sweep", str(grid), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 300  # a cold numba cache compiles in every worker first
        while time.monotonic() < deadline and proc.poll() is None and not list((out / "tasks").glob("*.pkl")):
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1]
        assert list((out / "tasks").glob("*.pkl")), "no run finished within 300 s"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:  # a failed assertion must not leave the sweep and its workers running
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + signal.SIGTERM, err  # 143, the shell's convention
    assert err.strip().splitlines()[-1] == "posture-gym sweep: interrupted"
    assert "leaked semaphore" not in err and "Traceback" not in err
    kept = len(list((out / "tasks").glob("*.pkl")))
    assert kept >= 1
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    again = subprocess.run(
        [*argv, "--resume"], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300
    )
    assert again.returncode == 0, again.stderr
    assert len(list((out / "tasks").glob("*.pkl"))) == 8


def test_an_interrupt_during_a_deferred_block_waits_for_its_end():
    from posture_gym._signals import TermAsInterrupt, interrupts_deferred

    reached = []
    with TermAsInterrupt():
        try:
            with interrupts_deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)
                reached.append("end of block")  # the cluster start this guards completes
        except KeyboardInterrupt:
            reached.append("interrupted")
    assert reached == ["end of block", "interrupted"]


def test_a_deferred_signal_is_handled_as_it_would_have_been_ignored_ones_too():
    from posture_gym._signals import interrupts_deferred

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a background job's Ctrl-C
    try:
        with interrupts_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN  # ignored, and still ignored
        calls = []
        signal.signal(signal.SIGINT, lambda signum, frame: calls.append(signum))  # a handler that returns
        with interrupts_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        assert calls == [signal.SIGINT]  # called once, as the block ended, and nothing raised
    finally:
        signal.signal(signal.SIGINT, previous)


ROWS = "for i in range(100_000): print('a row', i)"


def _command_that_prints(argv: list[str], run_body: str = ROWS) -> str:
    """``python -c`` code that runs ``posture-gym argv`` with the compile command's body
    replaced by ``run_body`` (no kernel compiles)."""
    return (
        "import sys\n"
        "import posture_gym.cli as cli\n"
        "import posture_gym.cli.compile as command\n"
        "def run(args):\n"
        f"    {run_body}\n"
        "    return 0\n"
        "command.cmd_compile = run\n"
        f"sys.exit(cli.main({argv!r}))\n"
    )


def test_a_reader_that_goes_ends_the_command_silently_with_status_141():
    proc = subprocess.Popen(
        [sys.executable, "-c", _command_that_prints(["compile", "env"])],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # the reader (``| head -1``) is gone before the command prints
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGPIPE, err.decode()
    assert err.decode().strip() == ""  # no "Broken pipe" error, no "Exception ignored"


def _without_stdout(code: str, how: str) -> tuple[int, str]:
    """Run ``python -c code`` with no stdout (``how="closed"``: started with file
    descriptor 1 closed, as ``>&-`` does) or with its reader gone (``"gone"``)."""
    argv, pipe = [sys.executable, "-c", code], subprocess.PIPE
    if how == "closed":
        proc = subprocess.Popen(argv, stdout=None, stderr=pipe, preexec_fn=lambda: os.close(1))
    else:
        proc = subprocess.Popen(argv, stdout=pipe, stderr=pipe)
        proc.stdout.close()
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err.decode()


@pytest.mark.parametrize("how", ["closed", "gone"])
@pytest.mark.parametrize("argv", [["--help"], ["reproduce", "--help"], ["--version"], ["no-such-command"]])
def test_arguments_with_stdout_closed_or_its_reader_gone_give_no_traceback(argv, how):
    status, err = _without_stdout(_command_that_prints(argv), how)
    assert status == (2 if argv == ["no-such-command"] else 0), err
    assert "Traceback" not in err and "Exception ignored" not in err


def test_a_command_run_with_stdout_closed_gives_no_traceback():
    status, err = _without_stdout(_command_that_prints(["compile", "env"]), "closed")
    assert status == 0, err  # print() to no stdout writes nothing (Python's sys.stdout is None)
    assert err.strip() == ""


def test_a_broken_pipe_that_is_not_stdout_is_an_error_naming_it():
    body = "raise BrokenPipeError(32, 'Broken pipe to a helper process')"
    done = subprocess.run(
        [sys.executable, "-c", _command_that_prints(["compile", "env"], body)],
        capture_output=True,
        text=True,
        timeout=120,
    )  # stdout an open pipe, read to its end
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "posture-gym compile: error: [Errno 32] Broken pipe to a helper process"
    ]
