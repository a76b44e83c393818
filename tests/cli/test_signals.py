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


def _closed_stdout_run(code: str) -> subprocess.CompletedProcess:
    """``python -c code`` with its stdout a pipe whose reader closed it before anything came."""
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader (``| head -1``) is gone before the command prints
    _, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, b"", err)


@pytest.mark.parametrize(
    "argv, statuses",
    [
        (["reproduce", "--help"], (0, 128 + signal.SIGPIPE)),  # argparse prints (ignoring errors) and exits
        (["compile", "env"], (128 + signal.SIGPIPE,)),  # the command prints as it runs
    ],
)
def test_a_reader_that_goes_ends_the_command_silently_with_status_141(argv, statuses):
    code = (
        "import sys\n"
        "import posture_gym.cli as cli\n"
        "import posture_gym.cli.compile as command\n"
        "def run(args):\n"
        "    for i in range(100_000):\n"
        "        print('a line of a table', i)\n"
        "    return 0\n"
        "command.cmd_compile = run\n"
        f"sys.exit(cli.main({argv!r}))\n"
    )
    done = _closed_stdout_run(code)
    assert done.returncode in statuses, done.stderr.decode()
    assert done.stderr.decode().strip() == ""  # no "Broken pipe" error, no "Exception ignored"


def test_a_broken_pipe_that_is_not_stdout_is_an_error_naming_it(monkeypatch, capsys):
    import posture_gym.cli as cli
    import posture_gym.cli.compile as command

    def run(args):
        raise BrokenPipeError(32, "Broken pipe to a helper process")

    monkeypatch.setattr(command, "cmd_compile", run)
    assert cli.main(["compile", "env"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["posture-gym compile: error: [Errno 32] Broken pipe to a helper process"]
