"""A batched ILQR solve split over the threads, one independent solve a share, gives the
whole batch's result bit for bit; what cannot split is solved whole."""

import sys
import threading
import time

import gymnasium as gym
import numba
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.control.cost import Cost, CostTerm, DiagonalQuadratic
from posture_gym.control.discretization import discretize
from posture_gym.control.feasibility import Feasibility, FeasibilityPenalty
from posture_gym.control.ilqr import CONVERGED, DIVERGED, ILQR, SHARE_MIN_PROBLEMS, ILQRResult, joined
from posture_gym.kernels import threads
from posture_gym.model import FourLinkModel

FIELDS = ("x", "u", "K", "k", "cost", "iterations", "status", "grad_u")
P = 2 * SHARE_MIN_PROBLEMS + 3  # two uneven shares on two threads


@pytest.fixture(scope="module")
def starts():
    """The first share's problems spin at 100 rad/s (they diverge in the first iteration),
    the second's start from pushed states (they iterate on)."""
    pushed = gym.make("FourLinkImpulse-v0").reset(seed=0)[0]
    rng = np.random.default_rng(7)
    x0 = pushed + rng.normal(0, 0.01, (P, 8))
    x0[: P // 2, 4:] = 100.0
    weights = np.column_stack(
        [rng.uniform(0, 3000, (P, 4)), rng.uniform(0, 5, (P, 4)), rng.uniform(0, 1e-5, (P, 4))]
    )
    return x0, weights


@pytest.fixture
def two_threads(threads):
    if threads < 2:
        pytest.skip("one thread here: nothing splits")
    return threads


def solver(**kwargs):
    return ILQR(discretize(FourLinkModel(), 0.01), horizon=kwargs.pop("horizon", 250), **kwargs)


def whole(ilqr, *args, **kwargs):
    """The batch solved whole: on one kernel thread nothing splits."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return ilqr.solve(*args, **kwargs)
    finally:
        numba.set_num_threads(before)


def assert_same(split: ILQRResult, together: ILQRResult) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(split, name), getattr(together, name), err_msg=name)
    assert len(split.cost_history) == len(together.cost_history)
    for a, b in zip(split.cost_history, together.cost_history, strict=True):
        np.testing.assert_array_equal(a, b)


def counting_shares(monkeypatch):
    calls = []
    original = ILQR._solve_in_shares

    def spy(self, shares, *args):
        calls.append(shares)
        return original(self, shares, *args)

    monkeypatch.setattr(ILQR, "_solve_in_shares", spy)
    return calls


def test_with_tol_a_share_that_ends_first_hands_its_thread_to_the_other(starts, two_threads, monkeypatch):
    """The first share diverges at once; the second converges over several iterations,
    its kernels on both threads once the first has ended."""
    x0, weights = starts
    ilqr = solver()
    counts = []
    linearize = ILQR._linearize

    def counting(self, s, act):
        counts.append(threads.thread_count())
        return linearize(self, s, act)

    monkeypatch.setattr(ILQR, "_linearize", counting)
    split = ilqr.solve(x0, weights, max_iter=12, tol=1e-4)
    assert counts[0] == 1 and counts[-1] == two_threads  # one thread a share, then both
    assert_same(split, whole(ilqr, x0, weights, max_iter=12, tol=1e-4))
    assert np.all(split.status[: P // 2] == DIVERGED) and split.iterations[P // 2 :].max() > 2


def test_split_threads_are_divided_among_the_shares_still_running():
    split = threads.SplitThreads(4, 3)
    seen = []
    with threads.sharing(split):
        seen.append(threads.thread_count())  # 3 running: 1 each
        split.leave()
        seen.append(threads.thread_count())  # 2 running: 2 each
    assert seen == [1, 2] and split.running == 1  # leaving the block left the split
    assert split.count() == 4


def test_a_split_solve_is_the_whole_batch_bit_for_bit(starts, two_threads, monkeypatch):
    x0, weights = starts
    ilqr = solver()
    calls = counting_shares(monkeypatch)
    split = ilqr.solve(x0, weights, max_iter=4)
    assert calls == [threads.shares(P, 2)]
    together = whole(ilqr, x0, weights, max_iter=4)
    assert len(calls) == 1  # capped to one thread: solved whole
    assert_same(split, together)
    # the spinning share stopped first: its final costs fill the history's later entries
    assert np.all(split.status[: P // 2] == DIVERGED) and np.all(split.iterations[P // 2 :] == 4)
    assert len(split.cost_history) == 4


def test_the_split_keeps_every_input_of_each_problem(starts, two_threads, monkeypatch):
    """Cost terms shared by every problem, controls, nominal states and forces per problem
    or shared, the box QP: each share gets its problems' rows."""
    x0, weights = starts
    rng = np.random.default_rng(8)
    model = FourLinkModel()
    ilqr = solver(box="qp", cost_terms=[FeasibilityPenalty(model, Feasibility())])
    u_init = rng.normal(0, 5, (P, 250, 4))
    x_init = np.tile(model.upright_state, (251, 1))
    force = rng.normal(0, 20, (P, 2))
    calls = counting_shares(monkeypatch)
    kwargs = dict(max_iter=2, u_init=u_init, x_init=x_init, external_force=force)
    split = ilqr.solve(x0, weights, **kwargs)
    assert len(calls) == 1
    assert_same(split, whole(ilqr, x0, weights, **kwargs))
    shared_weights = ilqr.solve(x0, weights[0], max_iter=2, init="rollout")  # one weight row for all
    assert len(calls) == 2
    assert_same(shared_weights, whole(ilqr, x0, weights[0], max_iter=2, init="rollout"))


class NumpyEuler:
    """The semi-implicit Euler dynamics through numpy, whose products round a row
    differently in batches of other sizes: never split."""

    def __init__(self):
        self.inner = discretize(FourLinkModel(), 0.01)
        for name in ("state_dim", "control_dim", "target", "control_limits"):
            setattr(self, name, getattr(self.inner, name))

    def step(self, x, u):
        return self.inner.step(x, u)

    def linearize(self, x, u):
        return self.inner.linearize(x, u)


class Rows(CostTerm):
    """A user's term (no ``splits_by_problem``): never split."""

    def value(self, X, U, rows):
        return np.zeros(len(rows))

    def add_derivatives(self, X, U, rows, d):
        pass


def test_what_cannot_split_or_would_not_pay_is_solved_whole(starts, two_threads, monkeypatch):
    x0, weights = starts
    ilqr = solver()
    calls = counting_shares(monkeypatch)
    target = ilqr.target
    cost = Cost([DiagonalQuadratic(target, weights[:, :8], weights[:, 8:], None, None, 1.0, 2.0)])
    ilqr.solve(x0, cost=cost, max_iter=1)  # a cost the caller built: one object over the batch
    small = 2 * SHARE_MIN_PROBLEMS - 1
    ilqr.solve(x0[:small], weights[:small], max_iter=1)  # too few problems for two shares
    solver(horizon=100).solve(x0, weights, max_iter=1)  # too few problem-steps a share
    own_rows = DiagonalQuadratic(target, weights[:, :8], np.zeros((P, 4)))
    solver(cost_terms=[own_rows]).solve(x0, weights, max_iter=1)  # a cost term with rows of its own
    solver(cost_terms=[Rows()]).solve(x0, weights, max_iter=1)
    ILQR(NumpyEuler(), horizon=250).solve(x0, weights, max_iter=1)
    assert calls == []
    ilqr.solve(x0[: small + 1], weights[: small + 1], max_iter=1)
    assert len(calls) == 1


@pytest.mark.parametrize("failing", ["caller", "pool"])
@pytest.mark.parametrize("error", [ValueError, KeyboardInterrupt])
def test_a_failing_share_stops_the_others_and_its_error_is_raised(
    starts, two_threads, monkeypatch, failing, error
):
    """A share that raises (Ctrl-C reaches the caller's thread) stops the other at its
    next iteration; the solve raises once no share runs, with the failing share's error."""
    x0, weights = starts
    caller = threading.get_ident()
    iterations = {"caller": 0, "pool": 0}
    backward = ILQR._backward

    def counted(self, s, act):
        who = "caller" if threading.get_ident() == caller else "pool"
        iterations[who] += 1
        if who == failing and iterations[who] == 2:
            raise error("in a share")
        return backward(self, s, act)

    monkeypatch.setattr(ILQR, "_backward", counted)
    pushed = np.repeat(x0[P // 2 :][:1], P, axis=0)  # every problem iterates
    with pytest.raises(error, match="in a share"):
        solver().solve(pushed, weights, max_iter=50)
    after = dict(iterations)
    time.sleep(0.2)
    assert iterations == after  # nothing runs on once the solve has raised
    assert 1 <= iterations["pool" if failing == "caller" else "caller"] <= 4  # of the 50 asked


@pytest.mark.skipif(sys.version_info < (3, 11), reason="exception notes are Python 3.11's")
def test_when_both_shares_fail_the_first_error_carries_the_other_as_a_note(starts, two_threads, monkeypatch):
    x0, weights = starts
    caller = threading.get_ident()
    both_in = threading.Barrier(2, timeout=30)  # both shares inside their first backward pass

    def failing(self, s, act):
        both_in.wait()
        who = "caller" if threading.get_ident() == caller else "pool"
        raise ValueError(f"in the {who}'s share")

    monkeypatch.setattr(ILQR, "_backward", failing)
    with pytest.raises(ValueError, match="share") as raised:
        solver().solve(x0, weights, max_iter=3)
    notes = getattr(raised.value, "__notes__", [])
    assert len(notes) == 1
    head = "another share of the batch failed too: ValueError: "
    assert notes[0].startswith(head)
    assert {str(raised.value), notes[0][len(head) :]} == {"in the caller's share", "in the pool's share"}


def test_bad_input_names_the_whole_batch(starts, two_threads):
    x0, weights = starts
    with pytest.raises(ValueError, match=rf"\({P}, 251, 8\)"):
        solver().solve(x0, weights, x_init=np.zeros((3, 251, 8)))
    for name, value in [("weights", weights * 1j), ("u_init", np.zeros((P, 250, 4), complex))]:
        with pytest.raises(ValueError, match=f"{name} must be real"):  # not a ComplexWarning
            solver().solve(x0, **{"weights": weights, name: value})
    with pytest.raises(ValueError) as error:  # the message names the input, not every entry
        solver().solve(x0, weights * 1j)
    assert "complex128 values of shape (19, 12)" in str(error.value) and len(str(error.value)) < 200


def test_a_subclass_s_solve_runs_once_for_a_split_batch(starts, two_threads):
    """The shares run ILQR's own solve: an override that changes its input is applied once."""
    x0, weights = starts
    calls = []

    class Doubled(ILQR):
        def solve(self, x0, weights=None, *args, **kwargs):
            calls.append(len(x0))
            return super().solve(x0, 2.0 * np.asarray(weights), *args, **kwargs)

    ilqr = Doubled(discretize(FourLinkModel(), 0.01), horizon=250)
    split = ilqr.solve(x0, weights, max_iter=2)
    assert calls == [P]
    assert_same(split, whole(solver(), x0, 2.0 * weights, max_iter=2))


def test_joined_results_repeat_a_finished_share_s_final_cost():
    def result(costs, history):
        count = len(costs)
        return ILQRResult(
            np.zeros((count, 3, 1)), np.zeros((count, 2, 1)), np.zeros((count, 2, 1, 1)),
            np.zeros((count, 2, 1)), np.asarray(costs, float), np.full(count, len(history)),
            np.full(count, CONVERGED), [np.asarray(h, float) for h in history], None,
        )  # fmt: skip

    both = joined([result([1.0], [[3.0], [1.0]]), result([5.0, 6.0], [[9.0, 9.0], [7.0, 8.0], [5.0, 6.0]])])
    np.testing.assert_array_equal(np.array(both.cost_history), [[3, 9, 9], [1, 7, 8], [1, 5, 6]])
    np.testing.assert_array_equal(both.cost, [1, 5, 6])
    assert both.grad_u is None and both.x.shape == (3, 3, 1)
    unsolved = joined([result([2.0], []), result([4.0], [[4.0]])])  # a share that never iterated
    np.testing.assert_array_equal(np.array(unsolved.cost_history), [[2, 4]])


def test_a_share_s_count_holds_in_its_thread_only_and_is_restored():
    before = threads.thread_count()
    split = threads.SplitThreads(2, 2)
    with threads.sharing(split):
        inside = threads.thread_count(), threads.current_split()
        other = threads.run_returning([threads.thread_count, threads.thread_count])
    assert inside == (1, split)
    assert other == [1, numba.config.NUMBA_NUM_THREADS]  # a pool thread has a count of its own
    assert threads.thread_count() == before and threads.current_split() is None
    with pytest.raises(RuntimeError), threads.sharing(threads.SplitThreads(2, 2)):
        raise RuntimeError
    assert threads.current_split() is None
