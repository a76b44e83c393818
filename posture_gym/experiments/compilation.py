"""Compile the kernels ahead of use: every path of the package run once on a small input.

numba compiles a kernel at its first call with each new set of argument types and
keeps it on disk, so the first use of each path after an install pays its
compilation. :func:`compile_paths` runs each path of :data:`PATHS` once, with the
argument types and batch sizes its real use has (a population of 50 takes the
parallel builds the experiment takes), so that nothing compiles later; ``posture-gym
compile`` is its command. A path whose kernels are on disk already loads them in a
fraction of a second.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from llvmlite import binding as llvm
from tqdm.auto import tqdm

import posture_gym.envs  # noqa: F401 (registers the envs)
from posture_gym.control.cost import CostDerivatives
from posture_gym.control.discretization import discretize
from posture_gym.control.feasibility import Feasibility, FeasibilityPenalty, contact_constraints
from posture_gym.control.mpc import MPCPolicy
from posture_gym.experiments.readings import readings_sweep
from posture_gym.experiments.reproduction import ReproduceConfig
from posture_gym.kernels import task as kt
from posture_gym.kernels import threads
from posture_gym.kernels.compile_log import LOG, Compilation
from posture_gym.kernels.first_use import in_process
from posture_gym.kernels.shared_compile import cache_folder, file_lock, one_compiler_per_kernel
from posture_gym.model import FourLinkModel


def _env() -> None:
    env = gym.make("FourLinkImpulse-v0")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.reset(seed=0, options={"push": {"impulse": 8.0}})  # the impulse map
    task = env.unwrapped.task
    x, tau, standing = task.model.upright_state[None], np.zeros((1, task.model.n)), np.ones(1, bool)
    task.reward(x, tau, standing)  # a diverged step's reward, and the MO env's terms
    task.reward_terms(x, tau, standing)
    env.close()


def _vector_env() -> None:
    for robots in (2, 512):  # the serial and the parallel builds
        envs = gym.make_vec("FourLinkImpulse-v0", num_envs=robots, vectorization_mode="vector_entry_point")
        envs.reset(seed=0)
        envs.step(np.zeros((robots, 4), np.float32))
        envs.close()


def _population(problem_name: str) -> Callable[[], None]:
    def run() -> None:
        config = ReproduceConfig()
        problem = config.problem() if problem_name == "paper" else config.feasible_problem()
        weights = np.random.default_rng(0).uniform(problem.xl, problem.xu, (config.pop_size, problem.n_var))
        problem.evaluate(weights)

    return run


def _mpc() -> None:
    env = gym.make("FourLinkImpulse-v0")
    obs, _ = env.reset(seed=0)
    policy = MPCPolicy()
    action, state = policy.predict(obs, episode_start=np.array([True]))  # a cold plan
    obs, *_ = env.step(action)
    policy.predict(obs, state, episode_start=np.array([False]))  # a warm replanning step
    env.close()


def _solver_parts() -> None:
    """The solver's kernels that the paper's path does not reach (the RK4 scheme's, the
    contact constraints, their penalty and its derivatives), called through the Python
    functions the paths call them through, which choose the same argument types: a parallel
    compilation's second process compiles them while the first runs the paper's path."""
    model = FourLinkModel()
    rk4 = discretize(model, 0.02, "rk4")
    x, u = np.tile(model.upright_state, (20, 1)), np.zeros((20, model.n))
    rk4.linearize(x, u)
    rk4.step(x, u)
    contact_constraints(model, Feasibility(), x, u)
    X, U = np.tile(model.upright_state, (2, 3, 1)), np.zeros((2, 2, model.n))
    penalty = FeasibilityPenalty(model, Feasibility())
    penalty.add_derivatives(X, U, np.arange(2), CostDerivatives.zeros(2, 2, 2 * model.n, model.n))
    penalty.value(X, U, np.arange(2))


def _readings() -> None:
    readings_sweep(0, samples=8)  # every built-in reading's kernels, on a few controllers


@dataclass(frozen=True)
class CompilePath:
    """A path of the package, the call that runs it once, and about how long its
    compilation takes on an empty cache (s; it balances parallel compilations).

    ``seconds`` counts what the path compiles after the paths before it (in the order of
    :data:`PATHS`; most kernels are shared, and a kernel that another process is
    compiling is waited for and loaded, :mod:`posture_gym.kernels.shared_compile`). A
    path with an ``after`` runs in that path's process, after it (the solver's paths:
    their kernels come in the same order, so a second process would only wait)."""

    name: str
    description: str
    run: Callable[[], None]
    seconds: float
    after: str | None = None


PATHS = {
    p.name: p
    for p in (
        CompilePath("solver-parts", "the solver's RK4 and contact kernels, alone", _solver_parts, 15),
        CompilePath("env", "FourLinkImpulse-v0: make, reset, step", _env, 3),
        CompilePath("vector-env", "the native vector env, serial and parallel builds", _vector_env, 7),
        CompilePath("paper", "the paper's experiment: a population's ILQR solves", _population("paper"), 33),
        CompilePath(
            "feasible",
            "the feasible experiment: converged ILQR, contact penalty",
            _population("feasible"),
            3,
            after="paper",
        ),
        CompilePath("mpc", "MPCPolicy: one replanning step", _mpc, 0.5, after="paper"),
        CompilePath("readings", "the built-in readings (RK4 ILQR among them)", _readings, 3),
    )
}
"""The paths ``posture-gym compile`` compiles, by name, in the order it runs them."""

CHILD_VARIABLE = "_POSTURE_GYM_COMPILE_CHILD"
"""Set in a compilation's helper processes: their parent holds the compile lock."""


@dataclass(frozen=True)
class PathCompiled:
    """What running one path compiled, and its wall time (s, compiling included)."""

    path: str
    seconds: float
    compiled: tuple[Compilation, ...]

    def to_json(self) -> dict[str, Any]:
        """The record as JSON data (a helper process's report)."""
        return {
            "path": self.path,
            "seconds": self.seconds,
            "compiled": [[c.kernel, c.seconds] for c in self.compiled],
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PathCompiled:
        """The record :meth:`to_json` wrote."""
        compiled = tuple(Compilation(kernel, seconds) for kernel, seconds in data["compiled"])
        return cls(data["path"], data["seconds"], compiled)


def compile_paths(
    names: Iterable[str] | None = None, progress: bool = True, jobs: int = 1
) -> list[PathCompiled]:
    """Run each named path of :data:`PATHS` once (all by default), so that its kernels are
    compiled and cached on disk; returns what each compiled, in the order of ``names``.

    Args:
        names: path names (default: all).
        progress: show a progress bar.
        jobs: processes that compile at once (numba compiles in one thread: a second
            process uses a second core); the paths are split between them by their
            expected compile times, this process taking the first share.

    Raises:
        ValueError: an unknown path name, or ``jobs`` under 1.
        RuntimeError: a helper process failed.
    """
    names = list(PATHS) if names is None else list(dict.fromkeys(names))
    unknown = [n for n in names if n not in PATHS]
    if unknown:
        raise ValueError(f"unknown compile path {unknown[0]!r}; the paths are {', '.join(PATHS)}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a whole number of processes, at least 1, got {jobs!r}")
    groups = _split(names, jobs)
    bar = tqdm(total=len(names), desc="compiling", unit="path", disable=not progress)
    done: dict[str, PathCompiled] = {}
    # this reports what compiled: no notice inside the bar
    with _one_at_a_time(), one_compiler_per_kernel(), in_process(), LOG.muted():
        helpers = [_start_helper(group) for group in groups[1:]]
        try:
            for name in groups[0]:
                bar.set_postfix_str(name)
                mark, start = len(LOG.records), time.perf_counter()
                _run(PATHS[name])
                done[name] = PathCompiled(name, time.perf_counter() - start, tuple(LOG.since(mark)))
                bar.update()
            for helper, group in zip(helpers, groups[1:], strict=True):
                bar.set_postfix_str(", ".join(group))
                for record in _finish_helper(helper, group):
                    done[record.path] = record
                    bar.update()
        finally:
            for helper in helpers:
                if helper.poll() is None:
                    helper.kill()
    bar.close()
    for name in names:
        with contextlib.suppress(OSError):  # an unwritable cache: no stamp, nothing cached either
            _stamp(name).touch()
    return [done[name] for name in names]


def compile_ahead(names: Iterable[str], progress: bool = True) -> list[PathCompiled]:
    """Compile the paths among ``names`` not yet compiled (:func:`uncompiled`), in
    :func:`default_jobs` processes, saying so in one line: what a command that needs them
    all does first on a fresh install, instead of compiling one kernel after another as
    it reaches them."""
    ahead = uncompiled(names)
    if not ahead or numba.config.DISABLE_JIT:
        return []
    jobs = min(default_jobs(), len(ahead))
    LOG.notice(
        f"posture-gym: compiling the kernels of {', '.join(ahead)} for their first use (once per "
        f"install, cached on disk) in {jobs} process{'es' * (jobs > 1)}\n"
    )
    return compile_paths(ahead, progress=progress, jobs=jobs)


def default_jobs() -> int:
    """The processes a compilation uses by default: the cores this process may run on."""
    return threads.cores()


def _run(path: CompilePath) -> None:
    """Run ``path``; Ctrl-C inside numba's compilation stays Ctrl-C (llvmlite's callbacks
    swallow the ``KeyboardInterrupt``, and numba raises a ``RuntimeError`` after it)."""
    interrupted: list[int] = []
    previous = signal.getsignal(signal.SIGINT)
    noted = callable(previous) and threading.current_thread() is threading.main_thread()

    def note(signum: int, frame: Any) -> None:
        interrupted.append(signum)
        previous(signum, frame)  # Python's own handler raises KeyboardInterrupt

    if noted:
        signal.signal(signal.SIGINT, note)
    try:
        path.run()
    except Exception:
        if interrupted:
            raise KeyboardInterrupt from None
        raise
    finally:
        if noted:
            signal.signal(signal.SIGINT, previous)


def _split(names: list[str], jobs: int) -> list[list[str]]:
    """The paths in at most ``jobs`` groups of about equal expected time, each group in
    the order of :data:`PATHS`: a path with an ``after`` among ``names`` goes with it, and
    then the units go longest first, each to the lightest group."""
    units: dict[str, list[str]] = {}
    for name in names:
        after = PATHS[name].after
        units.setdefault(after if after in names else name, []).append(name)
    seconds = {head: sum(PATHS[n].seconds for n in unit) for head, unit in units.items()}
    groups: list[list[str]] = [[] for _ in range(min(jobs, len(units)))] or [[]]
    load = [0.0] * len(groups)
    for head in sorted(units, key=lambda h: -seconds[h]):
        lightest = load.index(min(load))
        groups[lightest] += units[head]
        load[lightest] += seconds[head]
    order = list(PATHS)
    return [sorted(group, key=order.index) for group in groups if group] or [[]]


def _start_helper(group: list[str]) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "posture_gym", "compile", *group, "--quiet", "--json", "--jobs", "1"]
    env = dict(os.environ, **{CHILD_VARIABLE: "1"})
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish_helper(helper: subprocess.Popen[str], group: list[str]) -> list[PathCompiled]:
    out, err = helper.communicate()
    if helper.returncode:
        last = (err.strip().splitlines() or [f"exit status {helper.returncode}"])[-1]
        raise RuntimeError(f"compiling {', '.join(group)} in a second process failed: {last}")
    return [PathCompiled.from_json(record) for record in json.loads(out.strip().splitlines()[-1])]


def uncompiled(names: Iterable[str]) -> list[str]:
    """The paths among ``names`` that :func:`compile_paths` has not compiled into this
    numba cache for these package sources, this numba and this CPU (a stamp file beside the
    cached kernels says it has; deleting the cache deletes the stamps)."""
    return [name for name in names if not _stamp(name).exists()]


def _stamp(name: str) -> Path:
    return _stamp_folder() / f"posture-gym-compiled-{name}-{_sources_key()}.stamp"


@functools.cache
def _stamp_folder() -> Path:
    """Where numba caches the kernels (the stamps and the compile lock live there)."""
    return cache_folder(kt.env_step_serial)


@functools.cache
def _sources_key() -> str:
    """A hash of the package's sources (the kernels' and their callers', which choose the
    argument types), numba's and Python's versions and the CPU."""
    digest = hashlib.sha256()
    for source in sorted(Path(kt.__file__).parents[1].rglob("*.py")):
        digest.update(source.read_bytes())
    digest.update(f"{numba.__version__} {sys.version} {llvm.get_host_cpu_name()}".encode())
    return digest.hexdigest()[:16]


@contextlib.contextmanager
def _one_at_a_time() -> Iterator[None]:
    """Hold the cache's compile lock (a ``flock`` beside numba's cache, released when the
    process ends however it ends): two compiling processes into one cache (a user's
    ``posture-gym compile`` beside a background compilation, several env processes
    starting at once) take turns, and the second finds the first one's kernels on disk."""
    if os.environ.get(CHILD_VARIABLE):  # the parent holds it
        yield
        return
    with file_lock(_stamp_folder() / "posture-gym-compile.lock"):
        yield
