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
import os
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

try:
    import fcntl
except ImportError:  # not POSIX
    fcntl = None

import posture_gym.envs  # noqa: F401 (registers the envs)
from posture_gym.control.mpc import MPCPolicy
from posture_gym.experiments.reproduction import ReproduceConfig
from posture_gym.kernels.compile_log import LOG, Compilation
from posture_gym.kernels.first_use import in_process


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


@dataclass(frozen=True)
class CompilePath:
    """A path of the package and the call that runs it once."""

    name: str
    description: str
    run: Callable[[], None]


PATHS = {
    p.name: p
    for p in (
        CompilePath("env", "FourLinkImpulse-v0: make, reset, step", _env),
        CompilePath("vector-env", "the native vector env, serial and parallel builds", _vector_env),
        CompilePath("paper", "the paper's experiment: a population's ILQR solves", _population("paper")),
        CompilePath(
            "feasible", "the feasible experiment: converged ILQR, contact penalty", _population("feasible")
        ),
        CompilePath("mpc", "MPCPolicy: one replanning step", _mpc),
    )
}
"""The paths ``posture-gym compile`` compiles, by name, in the order it runs them."""


@dataclass(frozen=True)
class PathCompiled:
    """What running one path compiled, and its wall time (s, compiling included)."""

    path: str
    seconds: float
    compiled: tuple[Compilation, ...]


def compile_paths(names: Iterable[str] | None = None, progress: bool = True) -> list[PathCompiled]:
    """Run each named path of :data:`PATHS` once (all by default), so that its kernels are
    compiled and cached on disk; returns what each compiled.

    Raises:
        ValueError: an unknown path name.
    """
    names = list(PATHS) if names is None else list(names)
    unknown = [n for n in names if n not in PATHS]
    if unknown:
        raise ValueError(f"unknown compile path {unknown[0]!r}; the paths are {', '.join(PATHS)}")
    done = []
    bar = tqdm(names, desc="compiling", unit="path", disable=not progress)
    with _one_at_a_time(), in_process(), LOG.muted():  # this reports what compiled; no notice inside the bar
        for name in bar:
            bar.set_postfix_str(name)
            mark, start = len(LOG.records), time.perf_counter()
            PATHS[name].run()
            done.append(PathCompiled(name, time.perf_counter() - start, tuple(LOG.since(mark))))
    return done


@contextlib.contextmanager
def _one_at_a_time() -> Iterator[None]:
    """Hold the machine's compile lock (a ``flock`` in the temporary directory, released
    when the process ends however it ends): two compiling processes (a user's ``posture-gym
    compile`` beside a background compilation, several env processes starting at once)
    take turns, and the second finds the first one's kernels on disk."""
    if fcntl is None:  # not a POSIX system: no lock
        yield
        return
    path = os.path.join(tempfile.gettempdir(), f"posture-gym-compile-{os.getuid()}.lock")
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
