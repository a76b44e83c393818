"""The backward pass in blocks of lanes computes what the per-problem sweep computes, bit for bit.

A batch of ILQR problems sweeps in blocks of up to ``LANES`` problems laid out
problem-last (:mod:`posture_gym.kernels.riccati_blocks`); one problem sweeps alone
(:func:`posture_gym.kernels.riccati.sweep_each`), as does a thread's share of fewer than
``MIN_LANES``. Both take the same operations in the same
order, for either box rule, with and without limits, for a held start (one linearisation
for every step), and wherever the blocks and threads split the batch.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

from posture_gym.control.discretization import SemiImplicitEuler
from posture_gym.kernels import riccati, riccati_blocks
from posture_gym.model import FourLinkModel, PlanarChain

N, n, m = 40, 8, 4


def _problem(P, seed, mode, held=False, constant=False):
    """A random batch; ``held``: one step of dynamics for all; ``constant``: one running
    step of cost Hessians (and the terminal one), as the paper's cost has them."""
    rng = np.random.default_rng(seed)
    steps = 1 if held else N
    A = rng.normal(size=(P, steps, n, n)) * 0.3 + np.eye(n)
    B = rng.normal(size=(P, steps, n, m)) * 0.1
    M = rng.normal(size=(P, N + 1, n, n))
    R = rng.normal(size=(P, N, m, m))
    lb, ub = np.full(m, -1.5), np.array([1.5, 1.5, 1.5, np.inf])
    modes = rng.integers(0, 2, P) if mode == "mixed" else np.full(P, riccati.BOX_QP if mode == "qp" else 0)
    problem = dict(
        A=A, B=B, lx=rng.normal(size=(P, N + 1, n)), lu=rng.normal(size=(P, N, m)),
        lxx=0.1 * M @ M.transpose(0, 1, 3, 2), luu=R @ R.transpose(0, 1, 3, 2) + np.eye(m),
        lux=0.1 * rng.normal(size=(P, N, m, n)), gaps=0.01 * rng.normal(size=(P, N, n)),
        U=np.clip(rng.uniform(-2, 2, (P, N, m)), lb, ub), lb=lb, ub=ub,
        mu=10.0 ** rng.uniform(-8, -2, P), mode=modes.astype(np.int64),
        kff=0.1 * rng.normal(size=(P, N, m)),
    )  # fmt: skip
    if constant:
        problem.update(lxx=problem["lxx"][:, [0, N]], luu=problem["luu"][:, :1], lux=problem["lux"][:, :1])
    return problem


def _sweep(problem, limited, kernel=None, P=None):
    p = dict(problem)
    P = len(p["A"]) if P is None else P
    K, kff, qu, d1, d2 = (
        np.zeros((P, N, m, n)),
        p.pop("kff").copy(),
        np.zeros((P, N, m)),
        np.zeros(P),
        np.zeros(P),
    )
    args = [p[k] for k in ("A", "B", "lx", "lu", "lxx", "luu", "lux", "gaps", "U", "lb", "ub")]
    args += [limited, p["mu"], p["mode"], K, kff, qu, d1, d2]
    if kernel is None:
        for i in range(P):
            riccati.sweep_each(i, i + 1, *args)
    else:
        kernel(*args)
    return K, kff, qu, d1, d2


@pytest.mark.parametrize("mode", ["clamp", "qp", "mixed"])
@pytest.mark.parametrize("limited", [True, False])
@pytest.mark.parametrize("constant", [False, True], ids=["hessians-by-step", "constant-hessians"])
def test_blocks_sweep_as_the_per_problem_sweep_bit_for_bit(mode, limited, constant):
    problem = _problem(2 * riccati.LANES + 5, seed=3, mode=mode, constant=constant)
    one = _sweep(problem, limited)
    for threads in (1, 2, 3):
        kernel = functools.partial(riccati.backward, threads=threads)
        for a, b in zip(one, _sweep(problem, limited, kernel), strict=True):
            assert np.isfinite(a).all()
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("P", [1, 2, 7, 2 * riccati.MIN_LANES + 1])
def test_a_held_start_and_small_batches_sweep_as_one_problem(P):
    problem = _problem(P, seed=P, mode="mixed", held=True)
    for threads in (1, 2, 3):
        kernel = functools.partial(riccati.backward, threads=threads)
        for a, b in zip(_sweep(problem, True), _sweep(problem, True, kernel), strict=True):
            np.testing.assert_array_equal(a, b)


def test_the_batch_is_shared_among_threads_in_blocks_or_one_problem_at_a_time():
    lanes, least = riccati.LANES, riccati.MIN_LANES
    assert riccati.pieces(1, threads=2) == [[(0, 1, False)]]
    assert riccati.pieces(least - 1) == [[(0, least - 1, False)]]
    assert riccati.pieces(least) == [[(0, least, True)]]
    two = riccati.pieces(2 * least - 2, threads=2)  # each thread's share too small for a block
    assert two == [[(0, least - 1, False)], [(least - 1, 2 * least - 2, False)]]
    big = riccati.pieces(2 * lanes + 1, threads=2)
    covered = [(lo, hi) for share in big for lo, hi, _ in share]
    assert covered[0][0] == 0 and covered[-1][1] == 2 * lanes + 1
    assert all(a[1] == b[0] for a, b in itertools.pairwise(covered))  # contiguous, no overlap
    assert all(least <= hi - lo <= lanes for share in big for lo, hi, block in share if block)


def test_a_problems_gains_do_not_depend_on_its_batch():
    """Problem 0 alone, in a block of 3 and in the first of several blocks: the same gains."""
    assert [len(share) for share in riccati.pieces(3 * riccati.LANES)] == [3]
    big = _problem(3 * riccati.LANES, seed=5, mode="mixed")
    gains = []
    for size in (1, 3, len(big["A"])):
        small = {
            k: (v[:size] if isinstance(v, np.ndarray) and len(v) == len(big["A"]) else v)
            for k, v in big.items()
        }
        gains.append(_sweep(small, True, riccati.backward)[0][0])
    np.testing.assert_array_equal(gains[0], gains[1])
    np.testing.assert_array_equal(gains[0], gains[2])


def test_a_block_padded_to_whole_vectors_writes_its_own_problems_only():
    """A block of 17 lanes rounds up to 32 (``PAD``): the 15 idle lanes compute zeros and
    reach no problem; problems beyond the block keep what they held."""
    assert 17 % riccati_blocks.PAD != 0
    problem = _problem(40, seed=7, mode="mixed")
    one = _sweep(problem, True)
    p = dict(problem)
    P = len(p["A"])
    K, kff, qu, d1, d2 = (np.full((P, N, m, n), 7.0), p.pop("kff").copy(), np.full((P, N, m), 7.0),
                          np.full(P, 7.0), np.full(P, 7.0))  # fmt: skip
    untouched = kff.copy()
    args = [p[k] for k in ("A", "B", "lx", "lu", "lxx", "luu", "lux", "gaps", "U", "lb", "ub")]
    riccati_blocks.sweep_block(3, 17, *args, True, p["mu"], p["mode"], K, kff, qu, d1, d2, *riccati.NO_EULER)
    for a, b in zip(one, (K, kff, qu, d1, d2), strict=True):
        np.testing.assert_array_equal(a[3:20], b[3:20])
    for b in (K, qu, d1, d2):
        assert (b[:3] == 7.0).all() and (b[20:] == 7.0).all()
    np.testing.assert_array_equal(kff[:3], untouched[:3])
    np.testing.assert_array_equal(kff[20:], untouched[20:])


@pytest.mark.parametrize("held", [False, True], ids=["by-step", "held-start"])
@pytest.mark.parametrize("P", [3, riccati.LANES + 7])
def test_the_sweep_computes_the_euler_jacobians_as_the_linearisation_bit_for_bit(held, P):
    """Given ``euler``, the sweep computes each step's ``A, B`` itself (in its lanes, or one
    problem at a time) and gives the gains it gives reading the linearisation's."""
    model = FourLinkModel()
    rng = np.random.default_rng(P)
    problem = _problem(P, seed=P, mode="mixed")
    X = model.upright_state + rng.normal(0.0, 0.1, (P, N + 1, n))
    U = problem["U"]
    if held:
        X[:], U[:] = X[:, :1], 0.0
    F = np.column_stack([rng.normal(0.0, 10.0, P), rng.normal(0.0, 2.0, P)])
    steps = 1 if held else N
    problem["A"], problem["B"] = SemiImplicitEuler(model, 0.01).linearize(
        X[:, :steps], U[:, :steps], np.broadcast_to(F[:, None], (P, steps, 2))
    )
    read = _sweep(problem, True, functools.partial(riccati.backward, threads=2))
    for threads in (1, 2, 3):
        euler = (model.data, X, F, 0.01, held)
        computed = _sweep(
            {**problem, "A": np.zeros((0, 1, n, n)), "B": np.zeros((0, 1, n, m))},
            True,
            functools.partial(riccati.backward, threads=threads, euler=euler),
            P=P,
        )
        for a, b in zip(read, computed, strict=True):
            np.testing.assert_array_equal(a, b)


def test_an_euler_that_disagrees_with_the_problems_is_refused():
    model, P = FourLinkModel(), 20
    problem = _problem(P, seed=1, mode="clamp")
    X, F = np.zeros((P, N + 1, n)), np.zeros((P, 2))
    three_links = SemiImplicitEuler(PlanarChain([10.0] * 3, [0.5] * 3), 0.01).backward_linearization()[0]
    for bad, match in (
        ((model.data, X[:, :, :4], F, 0.01, False), "X must be"),
        ((model.data, X[:2], F, 0.01, False), "X must be"),
        ((model.data, X[:, :5], F, 0.01, False), "X must be"),
        ((model.data, X, F[:1], 0.01, False), "F must be"),
        ((three_links, X, F, 0.01, False), "chain must have 4 links"),
        ((model.data._replace(moments=np.ones(1)), X, F, 0.01, False), "chain must have 4 links"),
        ((model, X, F, 0.01, False), "chain must be a ChainData"),
    ):
        with pytest.raises(ValueError, match=match):
            _sweep(problem, True, functools.partial(riccati.backward, euler=bad), P=P)
    # a held start needs its first state alone
    _sweep(
        problem, True, functools.partial(riccati.backward, euler=(model.data, X[:, :1], F, 0.01, True)), P=P
    )
