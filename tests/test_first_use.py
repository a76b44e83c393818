"""A kernel's first use on an empty cache: interpreted, bit-identical, while it compiles aside.

:class:`~posture_gym.kernels.first_use.FirstUse` runs a kernel's Python source until a
background ``posture-gym compile`` has put the compiled kernel on disk. That is only
right if the interpreted kernel computes what the compiled one computes, bit for bit,
and if the background path compiles the very signature the env calls.
"""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import posture_gym.envs  # noqa: F401
from posture_gym.experiments.compilation import compile_paths
from posture_gym.kernels import dynamics as kd
from posture_gym.kernels import first_use
from posture_gym.kernels import task as kt
from posture_gym.kernels.blocks import LANES
from posture_gym.kernels.first_use import FirstUse, interpreted
from posture_gym.task import FallLimits, build_model, task_data

MODEL = build_model(None, {})
N = MODEL.n
DATA = task_data(MODEL, FallLimits.of(MODEL, 25.0))


def _step_args(batch, seed, push, substeps):
    rng = np.random.default_rng(seed)
    x = np.tile(MODEL.upright_state, (batch, 1))
    x[:, :N] += rng.normal(0.0, 0.05, (batch, N))
    x[:, N:] += rng.normal(0.0, 0.3, (batch, N))
    tau = rng.uniform(-30.0, 30.0, (batch, N))
    fx = rng.uniform(-60.0, 60.0, batch)
    ft = rng.choice([0.0, 0.004, 0.01, 0.3], batch) if push else rng.choice([0.0, 0.004, 0.01], batch)
    outputs = (
        np.empty_like(x),
        np.empty(batch),
        np.empty(batch, np.bool_),
        np.empty(batch),
        np.empty((batch, 2)),
    )
    fell = rng.random(batch) < 0.2
    return (MODEL.data, DATA, x, tau, fx, ft, fell, 0.01 / substeps, substeps, push, *outputs)


def _outputs(args):
    return [a.copy() for a in args[-5:]]


@pytest.mark.parametrize(
    ("batch", "push", "substeps"), [(1, False, 1), (7, False, 3), (1, True, 1), (LANES + 1, True, 1)]
)
def test_the_interpreted_env_step_is_the_compiled_one_bit_for_bit(batch, push, substeps):
    args = _step_args(batch, seed=batch, push=push, substeps=substeps)
    kt.env_step_serial(*args)
    compiled = _outputs(args)
    for out in args[-5:]:
        out.fill(0)
    interpreted(kt.env_step_serial)(*args)
    for got, want in zip(_outputs(args), compiled, strict=True):
        np.testing.assert_array_equal(got, want)


def test_the_interpreted_kinematics_and_mass_matrix_are_the_compiled_ones():
    q = MODEL.upright_q + np.random.default_rng(3).normal(0.0, 0.3, (5, N))
    for kernel, shapes in (
        (kd.kinematics_batch, [(5, N + 1, 2), (5, N, 2), (5, 2), (5, 2), (5, 2, N)]),
        (kd.mass_matrix_batch, [(5, N, N)]),
    ):
        a, b = [np.empty(s) for s in shapes], [np.empty(s) for s in shapes]
        kernel(MODEL.data, q, *a)
        interpreted(kernel)(MODEL.data, q, *b)
        for got, want in zip(b, a, strict=True):
            np.testing.assert_array_equal(got, want)


def test_interpreted_replaces_every_kernel_it_calls_and_leaves_other_names():
    step = interpreted(kt.env_step_serial)
    assert step is interpreted(kt.env_step_serial)  # built once
    assert not hasattr(step, "overloads")  # a Python function
    assert step.__globals__["_schedule"] is interpreted(kt._schedule)
    assert step.__globals__["np"] is np
    assert interpreted(len) is len  # not a kernel: itself


@pytest.fixture
def fresh_path(monkeypatch):
    """A path name of this test alone, whose background job is a short sleep."""
    name = "test-first-use"
    monkeypatch.setitem(first_use._BACKGROUND, name, first_use.BackgroundCompile(name))
    monkeypatch.setattr(
        first_use.BackgroundCompile,
        "command",
        lambda self: [sys.executable, "-c", "import time; time.sleep(1.5)"],
    )
    monkeypatch.delenv(first_use.BACKGROUND_VARIABLE, raising=False)
    yield name
    first_use.background(name).wait(timeout=30)  # no process outlives its test


def test_a_cache_miss_runs_interpreted_until_the_background_job_ends(monkeypatch, fresh_path, capsys):
    monkeypatch.setattr(first_use, "cached", lambda kernel, args: False)
    monkeypatch.setenv("POSTURE_GYM_COMPILE_NOTICE", "1")
    kernel = FirstUse(kt.env_step_serial, fresh_path)
    calls = []
    interpreted(kt.env_step_serial)  # built (it builds its callees through the same name)
    monkeypatch.setattr(first_use, "interpreted", lambda k: (calls.append(k), interpreted(k))[1])
    args = _step_args(3, seed=5, push=False, substeps=1)
    kernel(*args)
    got = _outputs(args)
    job = first_use.background(fresh_path)
    assert calls == [kt.env_step_serial] and job.running and not kernel.compiled
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "in the background" in err and fresh_path in err
    kernel(*args)  # still running: interpreted again, nothing new started
    assert len(calls) == 2
    assert job.wait(timeout=30) == 0
    kernel(*args)
    assert kernel.compiled and len(calls) == 2
    kt.env_step_serial(*args)
    for a, b in zip(got, _outputs(args), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_cache_hit_or_background_off_compiles_in_the_process(monkeypatch, fresh_path):
    args = _step_args(2, seed=6, push=False, substeps=1)
    kt.env_step_serial(*args)  # in memory: a hit
    kernel = FirstUse(kt.env_step_serial, fresh_path)
    kernel(*args)
    assert kernel.compiled and not first_use.background(fresh_path).running
    monkeypatch.setattr(first_use, "cached", lambda kernel, args: False)
    for off in (lambda: monkeypatch.setenv(first_use.BACKGROUND_VARIABLE, "0"), first_use.in_process):
        kernel = FirstUse(kt.env_step_serial, fresh_path)
        context = off()
        with context if context is not None else first_use.contextlib.nullcontext():
            kernel(*args)
        assert kernel.compiled and first_use.background(fresh_path).wait() is None
        monkeypatch.delenv(first_use.BACKGROUND_VARIABLE, raising=False)


def test_an_interpreted_error_numba_would_not_raise_falls_back_to_the_compiled_kernel(
    monkeypatch, fresh_path
):
    monkeypatch.setattr(first_use, "cached", lambda kernel, args: False)
    monkeypatch.setattr(first_use, "interpreted", lambda k: lambda *a: __import__("math").sqrt(-1.0))
    q = np.zeros((1, N))
    out = np.empty((1, N, N))
    kernel = FirstUse(kd.mass_matrix_batch, fresh_path)
    kernel(MODEL.data, q, out)  # math.sqrt(-1) raises; numba's gives NaN: the compiled kernel answers
    assert kernel.compiled
    np.testing.assert_array_equal(out[0], MODEL.mass_matrix(q[0]))


def _signatures(monkeypatch, run):
    """The (kernel, argument types) of every FirstUse call ``run()`` makes."""
    seen = set()
    original = FirstUse.__call__

    def record(self, *args):
        seen.add((self.kernel.py_func.__name__, first_use.signature(self.kernel, args)))
        return original(self, *args)

    with monkeypatch.context() as patch:
        patch.setattr(FirstUse, "__call__", record)
        run()
    return seen


def test_the_background_path_compiles_the_signatures_single_envs_call(monkeypatch):
    def envs():
        linear = {"substeps": 3, "reward_weights": {"form": "linear"}, "terminate_on_zmp": True}
        for kwargs in ({}, linear, {"push_mode": "actuated"}):
            env = gym.make("FourLinkImpulse-v0", **kwargs)
            env.reset(seed=0)
            for _ in range(3):
                *_, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    env.reset()
            env.reset(seed=1, options={"push": {"impulse": 8.0}})
            env.unwrapped.task.model.com(env.unwrapped.task.model.upright_q)

    used = _signatures(monkeypatch, envs)
    assert {"env_step_serial", "kinematics_batch", "mass_matrix_batch", "standing_batch"} <= {
        k for k, _ in used
    }
    compiled = _signatures(monkeypatch, lambda: compile_paths(["env"], progress=False))
    assert used <= compiled, used - compiled


def test_a_background_job_that_dies_is_started_once_more_then_the_kernel_compiles_here(
    monkeypatch, fresh_path
):
    monkeypatch.setattr(first_use, "cached", lambda kernel, args: False)
    monkeypatch.setattr(
        first_use.BackgroundCompile, "command", lambda self: [sys.executable, "-c", "import sys; sys.exit(9)"]
    )
    kernel = FirstUse(kd.mass_matrix_batch, fresh_path)
    job = first_use.background(fresh_path)
    q, out = np.zeros((1, N)), np.empty((1, N, N))
    kernel(MODEL.data, q, out)  # first attempt starts: interpreted
    assert job.wait(timeout=30) == 9 and job.failed and not kernel.compiled
    kernel(MODEL.data, q, out)  # it died: a second attempt, still interpreted
    assert job._attempts == 2 and not kernel.compiled
    job.wait(timeout=30)
    kernel(MODEL.data, q, out)  # died twice: compiled here
    assert kernel.compiled and job._attempts == 2
    np.testing.assert_array_equal(out[0], MODEL.mass_matrix(q[0]))


def test_a_forked_process_does_not_wait_for_its_parents_job_nor_repeat_its_notice(
    monkeypatch, fresh_path, capsys
):
    monkeypatch.setenv("POSTURE_GYM_COMPILE_NOTICE", "1")
    job = first_use.background(fresh_path)
    job.start()
    assert job.started and job.running
    assert capsys.readouterr().err.count("in the background") == 1
    parent = job._process
    monkeypatch.setattr(first_use.os, "getpid", lambda: -1)  # as in a forked child
    assert not job.started and not job.running and job.wait() is None
    assert job.start() and job._process is not parent  # its own job ...
    assert capsys.readouterr().err == ""  # ... without a second notice line
    job.wait(timeout=30)
    parent.wait(timeout=30)
    monkeypatch.undo()


def test_a_big_batch_compiles_in_the_process_rather_than_run_interpreted(monkeypatch, fresh_path):
    monkeypatch.setattr(first_use, "cached", lambda kernel, args: False)
    kernel = FirstUse(kd.mass_matrix_batch, fresh_path)
    rows = first_use.INTERPRETED_ROWS + 1
    kernel(MODEL.data, np.zeros((rows, N)), np.empty((rows, N, N)))
    assert kernel.compiled and not first_use.background(fresh_path).started


def test_the_background_job_compiles_its_path_in_one_process():
    command = first_use.BackgroundCompile("env").command()
    assert command[-4:] == ["env", "--quiet", "--jobs", "1"] and command[1:4] == [
        "-m",
        "posture_gym",
        "compile",
    ]
