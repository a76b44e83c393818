"""The solver's extension points and inputs: overrides honoured, bad buffers and terms refused
with a ValueError, the thread count read without starting numba's threading layer."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.control.cost import Cost, CostDerivatives, DiagonalQuadratic, TerminalQuadratic
from posture_gym.control.discretization import SemiImplicitEuler, discretize
from posture_gym.control.ilqr import ILQR
from posture_gym.model import FourLinkModel

MODEL = FourLinkModel()
UP = MODEL.upright_state + np.r_[0.0, 0.0, 0.0, 0.0, 0.3, -0.2, 0.1, 0.0]
WEIGHTS = np.r_[np.full(4, 100.0), np.full(4, 1.0), np.full(4, 1e-4)]


def _run(code: str) -> str:
    env = {"POSTURE_GYM_COMPILE_NOTICE": "0", "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env={**os.environ, **env}
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_a_solve_and_the_ground_reaction_do_not_start_numbas_threading_layer():
    """A started OpenMP layer makes a later fork that runs a prange kernel abort; the
    solves and the contact forces of many points run on Python threads."""
    code = (
        "import numpy as np, numba.np.ufunc.parallel as p\n"
        "from posture_gym.control.discretization import discretize\n"
        "from posture_gym.control.ilqr import ILQR\n"
        "from posture_gym.model import FourLinkModel\n"
        "m = FourLinkModel()\n"
        "x = np.tile(m.upright_state, (40, 1)); x[:, 4] += 0.3\n"
        "ILQR(discretize(m, 0.01), 30).solve(x, np.ones((40, 12)))\n"
        "m.ground_reaction(np.zeros((5000, 4)), np.zeros((5000, 4)), np.zeros((5000, 4)))\n"
        "print(p._is_initialized)\n"
    )
    assert _run(code) == "False"


def test_the_vector_envs_threads_leave_torchs_thread_count_as_it_was():
    """Numba's OpenMP calls bind to the runtime torch loaded: starting its layer (the
    vector env's step of many robots, its pool of pushed starts) set torch's count to
    numba's, and an agent asked for one thread ran on two."""
    pytest.importorskip("torch")
    code = (
        "import torch, numpy as np, gymnasium as gym, posture_gym, numba.np.ufunc.parallel as p\n"
        "torch.set_num_threads(1)\n"
        "assert torch.get_num_threads() == 1\n"  # torch's threads set up before the env's
        "env = gym.make_vec('FourLinkImpulse-v0', num_envs=300, vectorization_mode='vector_entry_point',\n"
        "                   push={'force': (10.0, 30.0), 'duration': (0.2, 0.6)})\n"
        "env.reset(seed=0); env.step(np.zeros((300, 4)))\n"
        "print(p._is_initialized, torch.get_num_threads())\n"
    )
    assert _run(code) == "True 1"


def test_a_subclass_overriding_linearize_is_linearised_by_its_override():
    calls = []

    class Noted(SemiImplicitEuler):
        def linearize(self, x, u):
            calls.append(np.shape(x))
            return super().linearize(x, u)

    ILQR(Noted(MODEL, 0.01), 20).solve(UP, WEIGHTS, max_iter=2)
    assert calls


def test_a_term_overriding_add_derivatives_gets_it_called_every_iteration():
    calls = []

    class Noted(DiagonalQuadratic):
        def add_derivatives(self, X, U, rows, d):
            calls.append(1)
            super().add_derivatives(X, U, rows, d)

    term = Noted(MODEL.upright_state, WEIGHTS[:8], WEIGHTS[8:])
    ILQR(discretize(MODEL, 0.01), 20).solve(UP, cost=Cost([term]), max_iter=3)
    assert len(calls) == 3


def test_derivative_and_jacobian_buffers_of_the_wrong_kind_are_refused():
    X, U = np.tile(MODEL.upright_state, (2, 11, 1)), np.zeros((2, 10, 4))
    cost = Cost([DiagonalQuadratic(MODEL.upright_state, WEIGHTS[:8], WEIGHTS[8:])])
    for out in (CostDerivatives.zeros(2, 4, 8, 4, constant=True), CostDerivatives.zeros(3, 10, 8, 4)):
        with pytest.raises(ValueError, match="out must hold"):
            cost.derivatives(X, U, np.arange(2), out=out)
    assert cost.derivatives(X, U, np.arange(2), out=CostDerivatives.zeros(2, 10, 8, 4)).lx.shape == (2, 11, 8)
    dyn = discretize(MODEL, 0.01)
    x, u = np.tile(MODEL.upright_state, (3, 1)), np.zeros((3, 4))
    good_b = np.empty((3, 8, 4))
    read_only = np.empty((3, 8, 8))
    read_only.flags.writeable = False
    for A in (np.empty((3, 8, 8), dtype=np.int64), np.empty((3, 8, 8), dtype=np.float32), read_only):
        with pytest.raises(ValueError, match="A must"):
            dyn.linearize_into(x, u, A, good_b)


def test_terminal_terms_must_be_real_symmetric_and_positive_semidefinite():
    P = np.eye(8)
    for bad_P, bad_x in ((P, np.full(8, np.nan)), (np.triu(np.ones((8, 8))), np.zeros(8)), (-P, np.zeros(8))):
        with pytest.raises(ValueError):
            TerminalQuadratic(bad_P, bad_x)
    with pytest.raises(ValueError, match="real"):
        TerminalQuadratic(P + 0j, np.zeros(8))


def test_per_problem_cost_terms_make_a_batched_result_and_complex_inputs_are_refused():
    terms = [TerminalQuadratic(np.stack([np.eye(8) * s for s in (1.0, 2.0, 3.0)]), MODEL.upright_state)]
    result = ILQR(discretize(MODEL, 0.01), 20, cost_terms=terms).solve(UP, WEIGHTS, max_iter=1)
    assert result.u.shape == (3, 20, 4)
    with pytest.raises(ValueError, match="real"):
        ILQR(discretize(MODEL, 0.01), 20).solve(UP + 0j, WEIGHTS)
    env = gym.make("FourLinkImpulse-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real"):
        env.step(np.zeros(4) + 0j)
