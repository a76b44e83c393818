"""The ILQR's work arrays kept between solves: reused by shape, separate in nested solves and
threads, bounded, and invisible in the results."""

from __future__ import annotations

import threading

import numpy as np

from posture_gym.control import workspace as ws
from posture_gym.control.discretization import discretize
from posture_gym.control.ilqr import ILQR
from posture_gym.kernels import threads
from posture_gym.model import FourLinkModel


def test_arrays_are_kept_by_shape_and_nested_or_other_threads_get_their_own(monkeypatch):
    with ws.workspace() as outer:
        a = outer.array("A", (3, 4))
        assert outer.array("A", (3, 4)) is a and outer.array("A", (2, 4)) is not a
        assert outer.array("A", (3, 4)) is a  # a second shape does not evict the first
        with ws.workspace() as inner:
            assert inner is not outer and inner.array("A", (3, 4)) is not a
        seen = []
        thread = threading.Thread(target=lambda: seen.append(ws.workspace().__enter__()))
        thread.start()
        thread.join()
        assert seen[0] is not outer
        zeros = outer.array("z", (5,), zeros=True)
        assert not zeros.any()
    monkeypatch.setattr(ws, "KEEP_BYTES", 100)
    small = ws.Workspace()
    first = small.array("x", (10,))  # 80 bytes: kept
    assert small.array("x", (10,)) is first
    small.array("y", (10,))  # over the budget: the least recently used goes
    assert ("x", (10,)) not in small.arrays and small.array("big", (100,)) is not small.array("big", (100,))


def test_solves_that_reuse_work_arrays_give_the_results_of_fresh_ones(monkeypatch):
    rng = np.random.default_rng(0)
    model = FourLinkModel()
    solver = ILQR(discretize(model, 0.01), horizon=80)
    x0 = np.tile(model.upright_state, (6, 1))
    x0[:, 4:] += rng.normal(0.0, 0.3, (6, 4))
    weights = rng.uniform(0.1, 10.0, (6, 12))
    first = solver.solve(x0, weights, max_iter=3)
    solver.solve(x0[:2], weights[:2], max_iter=2)  # another size in between
    again = solver.solve(x0, weights, max_iter=3)
    monkeypatch.setattr(ws, "KEEP_BYTES", 0)  # nothing kept: every array fresh
    fresh = solver.solve(x0, weights, max_iter=3)
    for r in (again, fresh):
        np.testing.assert_array_equal(r.u, first.u)
        np.testing.assert_array_equal(r.K, first.K)
    assert again.u is not first.u and again.K is not first.K


def test_threads_running_kernels_at_once_each_have_their_own_helper_threads():
    """Two callers splitting their work at once: four shares run together (one shared
    helper thread would leave one share waiting, and the barrier would break)."""
    barrier = threading.Barrier(4, timeout=5)
    errors = []

    def caller():
        try:
            threads.run([barrier.wait, barrier.wait])
        except threading.BrokenBarrierError as exc:
            errors.append(exc)

    callers = [threading.Thread(target=caller) for _ in range(2)]
    for c in callers:
        c.start()
    for c in callers:
        c.join()
    assert not errors
