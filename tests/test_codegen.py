"""Our kernels compile without LLVM's Loop Strength Reduction; a user's numba functions keep it."""

from __future__ import annotations

import types

import numpy as np
import pytest
from numba import njit

import posture_gym.kernels.codegen as codegen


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
