"""Our kernels compile without LLVM's Loop Strength Reduction; a user's numba functions keep it."""

from __future__ import annotations

import inspect
import subprocess
import sys
import types

import numpy as np
import pytest
from numba import njit
from numba.core import event

import posture_gym.kernels.codegen as codegen
from posture_gym.kernels import compile_log


def _loops(x):
    s = 0.0
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            s += x[i, j] * x[j, i]
    return s


def _calls_inner(x):
    return inner(x) + 1.0  # noqa: F821 (``inner`` is in the scope _function gives it)


def _function(name: str, module: str, code=_loops.__code__, scope=None):
    """A fresh, uncompiled function (numba compiles each dispatcher once) as if defined in
    ``module``."""
    func = types.FunctionType(code, {"__builtins__": __builtins__, **(scope or {})}, name)
    func.__module__ = module
    return func


@pytest.fixture
def options(monkeypatch):
    """The LLVM options the listener sets, in order (LLVM itself left alone)."""
    calls: list[str] = []
    monkeypatch.setattr(
        codegen, "llvm", types.SimpleNamespace(set_option=lambda name, opt: calls.append(opt))
    )
    return calls


def test_one_of_our_kernels_compiles_without_lsr_and_turns_it_back_on(options):
    njit(_function("ours", "posture_gym.probe"))(np.eye(3))
    assert options == ["-disable-lsr", "-disable-lsr=false"]


def test_a_users_function_keeps_llvms_defaults(options):
    njit(_function("mine", "user_code"))(np.eye(3))
    assert options == []


def test_ours_compiled_inside_a_users_function_turns_lsr_off_for_itself_only(options):
    inner = njit(_function("inner", "posture_gym.probe"))

    njit(_function("outer", "user_code", _calls_inner.__code__, {"inner": inner}))(np.eye(3))
    assert options == ["-disable-lsr", "-disable-lsr=false"]  # around the inner compilation only


def test_a_users_function_compiled_inside_ours_keeps_lsr(options):
    callback = njit(_function("callback", "user_code"))  # compiled when ours is typed
    njit(_function("outer", "posture_gym.probe", _calls_inner.__code__, {"inner": callback}))(np.eye(3))
    assert options == ["-disable-lsr", "-disable-lsr=false", "-disable-lsr", "-disable-lsr=false"]


def test_another_listeners_error_at_the_end_leaves_lsr_on(options, monkeypatch):
    def interrupted(line):  # Ctrl-C while the compile log writes its "compiled ... in" line
        raise KeyboardInterrupt

    monkeypatch.setenv(compile_log.NOTICE_VARIABLE, "1")
    monkeypatch.setattr(compile_log, "SLOW_SECONDS", 0.0)
    monkeypatch.setattr(compile_log.LOG, "_write", interrupted)
    monkeypatch.setattr(compile_log.LOG, "_told", True)
    with pytest.raises(KeyboardInterrupt):
        njit(_function("ours", "posture_gym.probe"))(np.eye(3))
    assert options == ["-disable-lsr", "-disable-lsr=false"]


def test_our_listener_comes_before_the_compile_logs():
    listeners = event._registered["numba:compile"]
    assert listeners.index(codegen.LISTENER) < listeners.index(compile_log.LOG)


def test_a_function_without_a_module_compiles(options):
    scope: dict = {}
    exec("def made(x):\n    return x.sum()\n", scope)
    assert scope["made"].__module__ is None or scope["made"].__module__ == "builtins"
    assert njit(scope["made"])(np.eye(3)) == 3.0
    assert options == []


def test_a_function_without_a_module_compiles_beside_another_compiler():
    """The compile locks of processes compiling side by side use the same test of ours."""
    from posture_gym.kernels.shared_compile import one_compiler_per_kernel

    scope: dict = {}
    exec("def made(x):\n    return x.sum() + 1.0\n", scope)
    with one_compiler_per_kernel():
        assert njit(scope["made"])(np.eye(3)) == 4.0


def test_a_helper_of_ours_inside_ours_is_one_span(options):
    inner = njit(_function("inner", "posture_gym.probe"))

    njit(_function("outer", "posture_gym.probe", _calls_inner.__code__, {"inner": inner}))(np.eye(3))
    assert options == ["-disable-lsr", "-disable-lsr=false"]


def test_a_failed_compilation_of_ours_turns_lsr_back_on(options):
    def broken(x):
        return x.no_such_attribute

    with pytest.raises(Exception, match="no_such_attribute"):
        njit(_function("broken", "posture_gym.probe", broken.__code__))(np.eye(3))
    assert options == ["-disable-lsr", "-disable-lsr=false"]


def test_posture_gym_lsr_1_keeps_llvms_defaults_for_ours_too(options, monkeypatch):
    monkeypatch.setenv(codegen.KEEP_VARIABLE, "1")
    njit(_function("ours", "posture_gym.probe"))(np.eye(3))
    assert options == []


LLVM_PROBE = r"""
import os, sys, tempfile, types
import numpy as np
from numba import njit
from llvmlite import binding as llvm
import posture_gym.kernels  # the listener

LOOPS

def function(name, module):
    f = types.FunctionType(_loops.__code__, {"__builtins__": __builtins__}, name)
    f.__module__ = module
    return njit(f)

def lsr_passes(kernel):
    # LLVM prints each pass pipeline it builds to file descriptor 2
    llvm.set_option("", "-debug-pass=Structure")
    saved, log = os.dup(2), tempfile.TemporaryFile()
    os.dup2(log.fileno(), 2)
    try:
        kernel(np.eye(3))
    finally:
        os.dup2(saved, 2)
        llvm.set_option("", "-debug-pass=Disabled")
    log.seek(0)
    return log.read().decode(errors="replace").count("Loop Strength Reduction")

print(lsr_passes(function("mine_before", "user_code")), lsr_passes(function("ours", "posture_gym.probe")),
      lsr_passes(function("mine_after", "user_code")))
"""


def test_llvm_builds_our_kernels_without_lsr_and_a_users_with_it():
    probe = LLVM_PROBE.replace("LOOPS", inspect.getsource(_loops))
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    before, ours, after = map(int, done.stdout.split())
    assert before > 0 and after > 0
    assert ours == 0
