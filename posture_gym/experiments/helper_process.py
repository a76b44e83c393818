"""A second process for independent work, which the caller takes back when it gets there first.

The MuJoCo validation of a reproduction spends most of its time in the push envelopes:
bisections of small batched ILQR solves and twin replays, one experiment's after the
other, on one core (between the short kernel calls Python holds the GIL, so a thread
beside them gains little). A :class:`HelperProcess` is one worker process (:func:`serve`
in a new Python with the caller's ``sys.path`` and interpreter flags, so that it runs the
caller's code), started when the work is known so that its imports overlap what the
caller does first. Tasks go to it one at a time, in the order they were submitted;
:meth:`Task.result` takes back a task the worker has not started and computes it in the
caller, so two tasks run at once and none waits behind a busy worker. A task gives the
same result bit for bit wherever it runs: the same code on the same (pickled) inputs,
the compiled kernels loaded from numba's disk cache (or compiled once, under
:func:`~posture_gym.kernels.shared_compile.one_compiler_per_kernel`, on an empty one).

The worker is a plain subprocess fed pickles over a pipe, not ``multiprocessing``,
whose ``spawn`` runs the caller's ``__main__`` again (a script calling
:func:`~posture_gym.experiments.reproduction.reproduce` without an ``if __name__ ==
"__main__"`` guard would start itself). A worker that cannot start, dies (killed, out of
memory) or cannot take a task (an argument of a class defined in the caller's script)
loses no work: its tasks are computed in the caller. It runs in a session of its own
(Ctrl-C is the caller's to handle), and ends when its caller does, however the caller
ends. ``POSTURE_GYM_HELPER_PROCESS=0``, one core, or numba's threads set to one compute
everything in the caller (:func:`wanted`).
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import pickle
import subprocess
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator
from typing import IO, Any

from posture_gym.kernels.shared_compile import one_compiler_per_kernel
from posture_gym.kernels.threads import cores, thread_count

VARIABLE = "POSTURE_GYM_HELPER_PROCESS"
"""Set to ``0`` to run every task in the calling process."""

_PENDING, _SENT, _DONE, _LOST = range(4)
MAGIC = b"PGH1"
"""The start of every message: a stray write to the pipe is not read as an answer."""
OK, RAISED, REFUSED = "ok", "raised", "refused"
"""An answer's status: a value, the task's exception, or a task the worker could not take."""
MAX_MESSAGE = 1 << 34
"""A larger length is not one this module wrote."""


class Task:
    """A submitted call ``fn(*args)``: :meth:`Task.result` returns its value from the worker, or
    computes it here if the worker has not started it (or could not run it)."""

    def __init__(self, fn: Callable[..., Any], args: tuple[Any, ...], helper: HelperProcess | None) -> None:
        self.fn, self.args, self.helper = fn, args, helper
        self.state = _PENDING
        self.ran_in_helper = False
        self._done = threading.Event()
        self._answer: tuple[str, Any] = (REFUSED, None)
        self._result: tuple[bool, Any] | None = None  # (raised, value), once known

    def _finish(self, state: int, answer: tuple[str, Any] = (REFUSED, None)) -> None:
        self.state, self._answer = state, answer
        self._done.set()

    def result(self) -> Any:
        """The call's value (its exception raised here if it raised in the worker)."""
        if self._result is None:
            self._result = self._outcome()
        raised, value = self._result
        if raised:
            raise value
        return value

    def _outcome(self) -> tuple[bool, Any]:
        if self.helper is not None and not self.helper.take_back(self):
            self._done.wait()
            status, value = self._answer
            if self.state == _DONE and status in (OK, RAISED):
                self.ran_in_helper = True
                return status == RAISED, value
        try:  # not started, lost or refused there: computed here
            return False, self.fn(*self.args)
        except Exception as exc:
            return True, exc


class HelperProcess:
    """One worker process (see the module docstring); a context manager that ends it on
    leaving, however the block ends. ``OSError`` if it cannot be started."""

    def __init__(self, warm_up: tuple[str, ...] = ()) -> None:
        setup = json.dumps({"path": sys.path, "modules": list(warm_up), "parent": os.getpid()})
        code = (  # the caller's sys.path before anything is imported (-c would put the cwd first)
            "import sys; sys.path[:] = [p for p in sys.path if p]; import json; "
            "setup = json.loads(sys.argv[1]); sys.path[:] = setup['path']; "
            f"from {__name__} import serve; serve(setup)"
        )
        flags = subprocess._args_from_interpreter_flags()  # -W, -X and the like, as multiprocessing does
        command = [sys.executable, *flags, "-c", code, setup]
        env = {**os.environ, "NUMBA_NUM_THREADS": "1"}  # the second core: its kernels on one thread
        self._process = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, start_new_session=True, env=env
        )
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
                task._finish(_LOST)
                return True
        return False

    def _feed(self) -> None:
        """Send the tasks one at a time and collect their answers (a thread)."""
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
            except Exception:  # not to be sent: computed in the caller; the worker goes on
                task._finish(_LOST)
                continue
            try:
                assert self._process.stdin is not None and self._process.stdout is not None
                _write(self._process.stdin, payload)
                answer = pickle.loads(_read(self._process.stdout))
            except Exception:  # the worker died, or its answer is not one: done here
                task._finish(_LOST)
                self._lose_the_rest()
                return
            task._finish(_DONE, answer)

    def _lose_the_rest(self) -> None:
        with self._lock:
            self._closed = True
            while self._queue:
                self._queue.popleft()._finish(_LOST)
            self._lock.notify_all()

    def close(self) -> None:
        """Drop the tasks not started and end the worker (it holds nothing to keep)."""
        self._lose_the_rest()
        with contextlib.suppress(OSError):
            self._process.kill()  # first: a feeder blocked on the pipe then fails at once
        self._process.wait()
        for stream in (self._process.stdin, self._process.stdout):
            with contextlib.suppress(OSError, ValueError):
                if stream is not None:
                    stream.close()

    def __enter__(self) -> HelperProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _write(stream: IO[bytes], payload: bytes) -> None:
    stream.write(MAGIC + len(payload).to_bytes(8, "little") + payload)
    stream.flush()


def _read(stream: IO[bytes]) -> bytes:
    """One message's payload from ``stream`` (EOFError at its end, ValueError if what comes
    is not a message)."""
    head = stream.read(12)
    if len(head) < 12:
        raise EOFError("the helper process ended")
    size = int.from_bytes(head[4:], "little")
    if head[:4] != MAGIC or size > MAX_MESSAGE:
        raise ValueError("not a message of the helper process")
    body = stream.read(size)
    if len(body) < size:
        raise EOFError("the helper process ended mid-message")
    return body


def wanted() -> bool:
    """Whether a helper process can gain anything here: not turned off, a second core, and
    the kernels of this thread allowed more than one (:func:`numba.set_num_threads` or
    ``NUMBA_NUM_THREADS`` at 1 ask for one core: a test worker beside others, say)."""
    return os.environ.get(VARIABLE, "1") != "0" and cores() > 1 and thread_count() > 1


@contextlib.contextmanager
def helper_process(use: bool, warm_up: tuple[str, ...] = ()) -> Iterator[HelperProcess | None]:
    """A :class:`HelperProcess` while the block runs if ``use`` and :func:`wanted` (and it
    starts), else None (:func:`submit` then computes in the caller). Inside, a kernel that
    is not on disk compiles once, in whichever process needs it first."""
    helper = None
    if use and wanted():
        with contextlib.suppress(OSError):  # no worker: the caller does it all
            helper = HelperProcess(warm_up)
    if helper is None:
        yield None
        return
    with one_compiler_per_kernel(), helper:
        yield helper


def submit(helper: HelperProcess | None, fn: Callable[..., Any], *args: Any) -> Task:
    """``helper.submit(fn, *args)``, or a task computed in the caller without a helper."""
    return Task(fn, args, None) if helper is None else helper.submit(fn, *args)


def _watch_parent(parent: int) -> None:
    """End this worker when its caller has ended (a thread): nothing it computes is wanted."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(0)


def serve(setup: dict[str, Any]) -> None:
    """The worker (started with the caller's ``sys.path``): import the warm-up modules, then answer
    ``(fn, args)`` messages on stdin with ``(status, value)`` messages on stdout until
    stdin ends or the caller does. Anything a task prints goes to stderr, so that it
    cannot corrupt the answers; a task it cannot unpickle is refused (the caller runs it)."""
    try:
        threading.Thread(target=_watch_parent, args=(setup["parent"],), daemon=True).start()
        answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
        os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
        requests = sys.stdin.buffer
        for name in setup["modules"]:
            importlib.import_module(name)
    except Exception:  # cannot start: the caller computes everything
        os._exit(1)
    with one_compiler_per_kernel():
        while True:
            try:
                message = _read(requests)
            except (EOFError, ValueError, OSError):
                return
            try:
                fn, args = pickle.loads(message)
            except Exception:  # say so: the caller runs it
                answer: tuple[str, Any] = (REFUSED, None)
            else:
                answer = _run(fn, args)
            try:
                _write(answers, _pickled(answer))
            except OSError:  # the caller is gone
                os._exit(0)


def _run(fn: Callable[..., Any], args: tuple[Any, ...]) -> tuple[str, Any]:
    try:
        return OK, fn(*args)
    except Exception as exc:
        exc.add_note("raised in the posture-gym helper process:\n" + traceback.format_exc().rstrip())
        return RAISED, exc


def _pickled(answer: tuple[str, Any]) -> bytes:
    try:
        return pickle.dumps(answer)
    except Exception:  # an unpicklable value or exception: the caller computes it
        return pickle.dumps((REFUSED, None))
