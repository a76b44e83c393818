"""A second process for independent work, which the caller takes back when it gets there first.

The MuJoCo validation of a reproduction spends most of its time in the push envelopes:
bisections of small batched ILQR solves and twin replays, one experiment's after the
other, on one core (between the short kernel calls Python holds the GIL, so a thread
beside them gains little). A :class:`HelperProcess` is one worker process
(:func:`serve` in a new Python), started when the work is known
so that its imports overlap what the caller does first. Tasks go to it one at a time, in
the order they were submitted; :meth:`Task.result` takes back a task the worker has not
started and computes it in the caller, so two tasks run at once and none waits behind a
busy worker. A task gives the same result bit for bit wherever it runs: the same code on
the same (pickled) inputs, the compiled kernels loaded from numba's disk cache.

The worker is a plain subprocess fed pickles over a pipe, not :mod:`multiprocessing`,
whose ``spawn`` runs the caller's ``__main__`` again (a script calling
:func:`~posture_gym.experiments.reproduction.reproduce` without an ``if __name__ ==
"__main__"`` guard would start itself). If the worker dies (killed, out of memory), its
task is computed in the caller: the run loses time, not work. It ignores Ctrl-C, which
the caller handles, and ends with its caller. ``POSTURE_GYM_HELPER_PROCESS=0``, one
core, or numba's threads set to one compute everything in the caller (:func:`wanted`).
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import subprocess
import sys
import threading
from collections import deque
from collections.abc import Callable, Iterator
from typing import IO, Any

from posture_gym.kernels.threads import cores, thread_count

VARIABLE = "POSTURE_GYM_HELPER_PROCESS"
"""Set to ``0`` to run every task in the calling process."""

_PENDING, _SENT, _DONE, _LOST = range(4)


class Task:
    """A submitted call ``fn(*args)``: :meth:`result` returns its value from the worker, or
    computes it here if the worker has not started it (or died running it)."""

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...], helper: HelperProcess | None) -> None:
        self.fn, self.args, self.helper = fn, args, helper
        self.state = _PENDING
        self.ran_in_helper = False
        self._done = threading.Event()
        self._outcome: tuple[bool, Any] = (False, None)

    def _finish(self, state: int, outcome: tuple[bool, Any] = (False, None)) -> None:
        self.state, self._outcome = state, outcome
        self._done.set()

    def result(self) -> Any:
        """The call's value (its exception raised here if it raised in the worker)."""
        if self.helper is None or self.helper.take_back(self):
            return self.fn(*self.args)
        self._done.wait()
        if self.state == _LOST:
            return self.fn(*self.args)
        ok, value = self._outcome
        self.ran_in_helper = True
        if not ok:
            raise value
        return value


class HelperProcess:
    """One worker process (see the module docstring); a context manager that ends it on
    leaving, however the block ends."""

    def __init__(self, warm_up: tuple[str, ...] = ()) -> None:
        code = f"import sys; from {__name__} import serve; serve(sys.argv[1:])"
        command = [sys.executable, "-c", code, *warm_up]
        self._process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self._queue: deque[Task] = deque()
        self._lock = threading.Condition()
        self._closed = False
        self._feeder = threading.Thread(target=self._feed, name="posture-gym-helper", daemon=True)
        self._feeder.start()

    def submit(self, fn: Callable[..., Any], *args: Any) -> Task:
        """Queue ``fn(*args)`` (a function importable by name, picklable arguments)."""
        task = Task(fn, args, self)
        with self._lock:
            if self._closed:
                task.helper = None
            else:
                self._queue.append(task)
                self._lock.notify()
        return task

    def take_back(self, task: Task) -> bool:
        """Whether ``task`` was still waiting (it is then the caller's to compute)."""
        with self._lock:
            if task.state == _PENDING:
                with contextlib.suppress(ValueError):
                    self._queue.remove(task)
                task.state = _LOST
                return True
        return False

    def _feed(self) -> None:
        """Send the tasks one at a time and collect their outcomes (a thread)."""
        while True:
            with self._lock:
                while not self._queue and not self._closed:
                    self._lock.wait()
                if self._closed:
                    return
                task = self._queue.popleft()
                task.state = _SENT
            try:
                payload = pickle.dumps((task.fn, task.args))
                assert self._process.stdin is not None and self._process.stdout is not None
                self._process.stdin.write(len(payload).to_bytes(8, "little") + payload)
                self._process.stdin.flush()
                outcome = _read(self._process.stdout)
            except Exception:  # the worker died, or a task would not pickle: done here
                task._finish(_LOST)
                self._lose_the_rest()
                return
            task._finish(_DONE, outcome)

    def _lose_the_rest(self) -> None:
        with self._lock:
            self._closed = True
            while self._queue:
                self._queue.popleft()._finish(_LOST)

    def close(self) -> None:
        """Drop the tasks not started and end the worker (killed if still busy)."""
        self._lose_the_rest()
        with self._lock:
            self._lock.notify_all()
        with contextlib.suppress(OSError):
            if self._process.stdin is not None:
                self._process.stdin.close()
        try:
            self._process.wait(timeout=0.5)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        if self._process.stdout is not None:
            self._process.stdout.close()

    def __enter__(self) -> HelperProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _read(stream: IO[bytes]) -> Any:
    """One length-prefixed pickle from ``stream`` (EOFError at its end)."""
    head = stream.read(8)
    if len(head) < 8:
        raise EOFError("the helper process ended")
    size = int.from_bytes(head, "little")
    body = stream.read(size)
    if len(body) < size:
        raise EOFError("the helper process ended mid-answer")
    return pickle.loads(body)


def wanted() -> bool:
    """Whether a helper process can gain anything here: not turned off, a second core, and
    the kernels of this thread allowed more than one (:func:`numba.set_num_threads` or
    ``NUMBA_NUM_THREADS`` at 1 ask for one core: a test worker beside others, say)."""
    return os.environ.get(VARIABLE, "1") != "0" and cores() > 1 and thread_count() > 1


@contextlib.contextmanager
def helper_process(use: bool, warm_up: tuple[str, ...] = ()) -> Iterator[HelperProcess | None]:
    """A :class:`HelperProcess` while the block runs if ``use`` and :func:`wanted`, else None
    (:func:`submit` then computes in the caller)."""
    if not (use and wanted()):
        yield None
        return
    with HelperProcess(warm_up) as helper:
        yield helper


def submit(helper: HelperProcess | None, fn: Callable[..., Any], *args: Any) -> Task:
    """``helper.submit(fn, *args)``, or a task computed in the caller without a helper."""
    return Task(fn, args, None) if helper is None else helper.submit(fn, *args)


def serve(modules: list[str]) -> None:
    """The worker: import ``modules``, then answer ``(fn, args)`` pickles on stdin with
    ``(ok, value or exception)`` pickles on stdout until stdin ends. Anything a task prints
    goes to stderr, so that it cannot corrupt the answers."""
    import importlib

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller handles Ctrl-C and ends this
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    requests = sys.stdin.buffer
    for name in modules:
        importlib.import_module(name)
    while True:
        try:
            fn, args = _read(requests)
        except EOFError:
            return
        try:
            outcome: tuple[bool, Any] = (True, fn(*args))
        except Exception as exc:
            outcome = (False, exc)
        try:
            payload = pickle.dumps(outcome)
        except Exception as exc:  # an unpicklable value or exception: say what it was
            payload = pickle.dumps((False, RuntimeError(f"the helper's answer would not pickle: {exc!r}")))
        answers.write(len(payload).to_bytes(8, "little") + payload)
        answers.flush()
