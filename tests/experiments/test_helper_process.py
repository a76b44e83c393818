"""The helper process: work runs in it or is taken back, errors come back, a death loses nothing."""

import operator
import os
import subprocess
import sys
import time

import pytest

from posture_gym.experiments import helper_process as hp


def _wait_until_sent(task, timeout=30.0):
    deadline = time.monotonic() + timeout
    while task.state == hp._PENDING and time.monotonic() < deadline:
        time.sleep(0.01)
    assert task.state != hp._PENDING, "the helper never took the task"


def test_a_task_the_helper_took_runs_there_and_one_still_waiting_is_taken_back():
    with hp.HelperProcess() as helper:
        there = helper.submit(os.getpid)
        _wait_until_sent(there)
        busy = helper.submit(time.sleep, 2.0)
        _wait_until_sent(busy)
        waiting = helper.submit(os.getpid)  # behind the sleep: the caller takes it back
        assert waiting.result() == os.getpid() and not waiting.ran_in_helper
        assert there.result() != os.getpid() and there.ran_in_helper
        assert busy.result() is None and busy.ran_in_helper


def test_an_error_in_the_helper_is_raised_in_the_caller():
    with hp.HelperProcess() as helper:
        task = helper.submit(operator.truediv, 1, 0)
        _wait_until_sent(task)
        with pytest.raises(ZeroDivisionError):
            task.result()
        again = helper.submit(operator.add, 2, 3)  # and the helper goes on
        _wait_until_sent(again)
        assert again.result() == 5 and again.ran_in_helper


def _warm(helper):
    """A first task answered: the helper is up and importing nothing any more."""
    first = helper.submit(operator.add, 0, 0)
    _wait_until_sent(first)
    assert first.result() == 0 and first.ran_in_helper


def test_a_helper_that_dies_mid_task_loses_no_work():
    with hp.HelperProcess() as helper:
        _warm(helper)
        task = helper.submit(time.sleep, 1.0)
        _wait_until_sent(task)
        behind = helper.submit(operator.mul, 6, 7)  # never sent
        time.sleep(0.3)  # inside the sleep
        helper._process.kill()
        assert task.result() is None and not task.ran_in_helper  # done here instead
        assert behind.result() == 42 and not behind.ran_in_helper
        assert helper.submit(operator.add, 1, 1).result() == 2


def test_closing_a_busy_helper_ends_its_process_at_once():
    helper = hp.HelperProcess()
    _warm(helper)
    task = helper.submit(time.sleep, 60.0)
    _wait_until_sent(task)
    time.sleep(0.3)
    started = time.monotonic()
    helper.close()
    assert time.monotonic() - started < 5
    assert helper._process.poll() is not None
    assert helper.submit(operator.add, 1, 2).result() == 3  # after closing: computed here


def test_a_taken_back_task_gives_its_result_again():
    with hp.HelperProcess() as helper:
        _warm(helper)
        busy = helper.submit(time.sleep, 1.0)
        _wait_until_sent(busy)
        waiting = helper.submit(operator.add, 2, 2)
        assert waiting.result() == 4 and waiting.result() == 4 and not waiting.ran_in_helper


def test_a_task_the_helper_cannot_take_is_computed_here(monkeypatch):
    """A function of a module only the caller has (a class of the caller's script, say)."""
    import types

    only_here = types.ModuleType("only_here")
    exec("def triple(x):\n    return 3 * x\n", only_here.__dict__)
    only_here.triple.__module__ = "only_here"
    monkeypatch.setitem(sys.modules, "only_here", only_here)
    with hp.HelperProcess() as helper:
        task = helper.submit(only_here.triple, 5)
        _wait_until_sent(task)
        assert task.result() == 15 and not task.ran_in_helper
        _warm(helper)  # the helper goes on


def test_an_error_in_the_helper_carries_its_traceback():
    with hp.HelperProcess() as helper:
        task = helper.submit(operator.truediv, 1, 0)
        _wait_until_sent(task)
        with pytest.raises(ZeroDivisionError) as info:
            task.result()
        assert any("raised in the posture-gym helper process" in note for note in info.value.__notes__)


def test_a_helper_that_cannot_start_leaves_the_work_here(monkeypatch, threads):
    if hp.cores() < 2:
        pytest.skip("one core: no helper process")
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    with hp.helper_process(True) as helper:
        assert helper is None
        assert hp.submit(helper, operator.add, 1, 2).result() == 3


def test_the_variable_or_one_thread_turns_the_helper_off(monkeypatch, threads):
    if hp.cores() < 2:
        pytest.skip("one core: no helper process")
    assert hp.wanted()
    monkeypatch.setenv(hp.VARIABLE, "0")
    with hp.helper_process(True) as helper:
        assert helper is None
        assert hp.submit(helper, operator.add, 1, 2).result() == 3
    monkeypatch.delenv(hp.VARIABLE)
    import numba

    numba.set_num_threads(1)  # one core asked for (the fixture puts it back)
    assert not hp.wanted()


def test_a_script_without_a_main_guard_does_not_start_itself(tmp_path):
    """multiprocessing's spawn would run the script again in its child; the helper does not."""
    marker = tmp_path / "runs"
    script = tmp_path / "script.py"
    script.write_text(
        "import operator\n"
        "from posture_gym.experiments.helper_process import HelperProcess\n"
        f"open({str(marker)!r}, 'a').write('x')\n"
        "with HelperProcess() as h:\n"
        "    t = h.submit(operator.add, 2, 2)\n"
        "    while t.state == 0:\n"
        "        pass\n"
        "    print(t.result(), t.ran_in_helper)\n"
    )
    command = [sys.executable, str(script)]
    out = subprocess.run(command, capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["4", "True"]
    assert marker.read_text() == "x"


def test_the_helpers_kernels_run_on_one_thread():
    """The helper is the second core: its kernels' threads would fight the caller's for it."""
    from posture_gym.kernels.threads import thread_count

    with hp.HelperProcess() as helper:
        task = helper.submit(thread_count)
        _wait_until_sent(task)
        assert task.result() == 1 and task.ran_in_helper


def test_the_helper_s_module_imports_no_experiment():
    """A helper process imports its own module first: not every experiment behind the
    package (Matplotlib, pymoo, stable-baselines3), which ``posture_gym.experiments``
    imports only when one is asked for."""
    code = (
        "import sys, posture_gym.experiments.helper_process as h, posture_gym.experiments as e\n"
        "heavy = [m for m in ('matplotlib', 'pymoo', 'stable_baselines3', 'torch') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert e.reproduce.__module__ == 'posture_gym.experiments.reproduction'\n"
        "assert 'pymoo' in sys.modules and sorted(e.__all__) == sorted(e._MODULE_OF)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=120)


def test_threads_asking_for_experiments_at_once_each_get_theirs():
    """Five threads' first use of five experiments at once (their modules import shared,
    mutually importing ones) gives each its object, as the eager imports did."""
    code = (
        "import threading, posture_gym.experiments as e\n"
        "names = ['reproduce', 'score_robustness', 'validate_run', 'compare_controllers', 'Execution']\n"
        "gate, got, errors = threading.Barrier(len(names)), {}, []\n"
        "def ask(name):\n"
        "    gate.wait()\n"
        "    try:\n"
        "        got[name] = getattr(e, name)\n"
        "    except BaseException as error:\n"
        "        errors.append(repr(error))\n"
        "threads = [threading.Thread(target=ask, args=(n,)) for n in names]\n"
        "[t.start() for t in threads]; [t.join() for t in threads]\n"
        "assert not errors, errors\n"
        "assert all(got[n].__name__ == n for n in names)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=120)


def test_an_attribute_error_inside_an_experiment_s_module_is_raised_as_its_import_error(monkeypatch):
    import posture_gym.experiments as experiments

    def broken(name, *args):
        raise AttributeError("module 'numpy' has no attribute 'float'")

    monkeypatch.delitem(experiments.__dict__, "reproduce", raising=False)
    monkeypatch.setattr(experiments.importlib, "import_module", broken)
    with pytest.raises(ImportError, match="reproduction failed: module 'numpy'") as error:
        experiments.reproduce  # noqa: B018
    assert isinstance(error.value.__cause__, AttributeError)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_forked_child_imports_experiments_while_a_parent_thread_holds_the_lock():
    import threading

    import posture_gym.experiments as experiments

    held, release = threading.Event(), threading.Event()

    def holder():
        with experiments._IMPORTING:
            held.set()
            release.wait(10)

    thread = threading.Thread(target=holder)
    thread.start()
    held.wait(10)
    try:
        pid = os.fork()
        if pid == 0:  # the child: the parent's holder thread is not here
            try:
                experiments.__getattr__("Execution")
                os._exit(0)
            except BaseException:
                os._exit(1)
        deadline = time.monotonic() + 30
        while (done := os.waitpid(pid, os.WNOHANG))[0] == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        if done[0] == 0:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
        assert done[0] == pid and os.waitstatus_to_exitcode(done[1]) == 0, "the child hung or failed"
    finally:
        release.set()
        thread.join()
