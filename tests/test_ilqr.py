"""The batched ILQR: textbook LQR on a linear system, optimality, limits, batching, bad input."""

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.discretisation import SemiImplicitEuler
from posture_gym.ilqr import CONVERGED, DIVERGED, ILQR
from posture_gym.model import FourLinkModel

CHECK_WEIGHTS = np.array([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])


@pytest.fixture(scope="module")
def pushed_state():
    return gym.make("FourLinkImpulse-v0").reset(seed=0)[0]


class LinearDynamics:
    """The four-link model linearised about upright: x+ - x* = A (x - x*) + B u."""

    state_dim, control_dim = 8, 4

    def __init__(self, limits=None):
        model = FourLinkModel()
        self.target = model.upright_state
        self.A, self.B = SemiImplicitEuler(model, 0.01).linearize(self.target, np.zeros(4))
        self.control_limits = limits

    def step(self, x, u):
        return self.target + (x - self.target) @ self.A.T + u @ self.B.T

    def linearize(self, x, u):
        lead = x.shape[:-1]
        return np.broadcast_to(self.A, (*lead, 8, 8)).copy(), np.broadcast_to(self.B, (*lead, 8, 4)).copy()


def textbook_lqr(A, B, Q, R, Qf, N):
    """Finite-horizon discrete LQR by the Riccati recursion: gains K_0..K_{N-1}."""
    P, gains = Qf, []
    for _ in range(N):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A + B @ K)
        gains.append(K)
    return np.array(gains[::-1])


@pytest.mark.parametrize("init", ["rollout", "hold"])
def test_one_iteration_on_a_linear_system_is_the_lqr_solution(init):
    dyn = LinearDynamics()
    N, rs, ts = 80, 0.5, 1.5
    solver = ILQR(
        dyn, horizon=N, running_scale=rs, terminal_scale=ts, line_search=False, mu_min=1e-15, mu_init=1e-15
    )
    rng = np.random.default_rng(1)
    x0 = dyn.target + rng.normal(0, 0.05, 8)
    w = np.concatenate([rng.uniform(10, 2000, 8), rng.uniform(1e-4, 1e-2, 4)])
    res = solver.solve(x0, w, max_iter=1, init=init)
    Q, R = np.diag(w[:8]), np.diag(w[8:])
    K = textbook_lqr(dyn.A, dyn.B, rs * Q, rs * R, ts * Q, N)
    # the LQR policy from x0, rolled out
    x, u_ref = x0.copy(), []
    for k in range(N):
        u_ref.append(K[k] @ (x - dyn.target))
        x = dyn.step(x, u_ref[-1])
    np.testing.assert_allclose(res.u, np.array(u_ref), rtol=1e-7, atol=1e-9 * np.abs(u_ref).max())
    np.testing.assert_allclose(res.K, K, rtol=1e-7, atol=1e-9 * np.abs(K).max())
    # a second iteration cannot improve on the optimum
    again = solver.solve(x0, w, max_iter=2, init=init)
    assert again.cost == pytest.approx(res.cost, rel=1e-10)


@pytest.mark.parametrize("use_limits", [False, True])
def test_converged_solution_is_a_local_minimum(pushed_state, use_limits):
    """At convergence the Newton step vanishes, and perturbing the controls (through the
    feedback law, which keeps the unstable rollout well conditioned) never lowers the cost."""
    solver = ILQR(
        FourLinkModel(), dt=0.01, horizon=500, running_scale=0.01, terminal_scale=1.0, use_limits=use_limits
    )
    res = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=100, tol=1e-13)
    assert res.status == CONVERGED
    X, U, W = res.x[None], res.u[None], CHECK_WEIGHTS[None]
    gains, _, _ = solver._backward(X, U, W, np.full(1, 1e-12), None)
    assert np.abs(gains[..., 8]).max() < 1e-6 * np.abs(U).max()  # feed-forward step ~ 0
    rng = np.random.default_rng(0)
    for _ in range(4):
        direction = rng.normal(0, 1, U.shape)
        for eps in (1e-1, -1e-1, 1e-3):
            probe = gains.copy()
            probe[..., 8] = eps * direction
            Xp, Up = solver._forward(pushed_state[None], X, U, probe, 1.0, None)
            assert solver.cost(Xp, Up, W)[0] >= res.cost * (1 - 1e-12)
    if use_limits:
        assert np.abs(res.u).max() == pytest.approx(500.0)  # the limit binds
        assert np.all(np.abs(res.u) <= 500.0)


def test_converged_cost_equals_crocoddyl(pushed_state):
    crocoddyl = pytest.importorskip("crocoddyl")
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from crocoddyl_fourlink import check_one_step, shooting_problem

    model = FourLinkModel()
    assert check_one_step(model) < 1e-12  # crocoddyl's dynamics are ours (gravity on)
    problem = shooting_problem(model, pushed_state, CHECK_WEIGHTS, 500, 0.01)
    for solver_class, use_limits in ((crocoddyl.SolverFDDP, False), (crocoddyl.SolverBoxFDDP, True)):
        ref = solver_class(problem)
        ref.solve([], [], 300)
        ours = ILQR(
            model, dt=0.01, horizon=500, running_scale=0.01, terminal_scale=1.0, use_limits=use_limits
        )
        cost = ours.solve(pushed_state, CHECK_WEIGHTS, max_iter=200, tol=1e-13).cost
        assert cost <= ref.cost * (1 + 1e-6)


def test_cost_decreases_monotonically_once_feasible(pushed_state):
    solver = ILQR(FourLinkModel(), dt=0.01, horizon=500)
    res = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=12, init="rollout")
    history = np.array(res.cost_history)
    assert np.all(np.diff(history) <= 1e-12 * history[:-1])
    res = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=12)  # gaps closed by iteration 1
    history = np.array(res.cost_history)
    assert np.all(np.diff(history) <= 1e-12 * history[:-1])


def test_batched_solve_equals_solving_each_alone(pushed_state):
    rng = np.random.default_rng(3)
    weights = np.column_stack(
        [rng.uniform(0, 3000, (4, 4)), rng.uniform(0, 5, (4, 4)), rng.uniform(0, 1e-5, (4, 4))]
    )
    x0 = pushed_state + rng.normal(0, 0.01, (4, 8))
    solver = ILQR(FourLinkModel(), dt=0.01, horizon=200)
    batch = solver.solve(x0, weights, max_iter=3)
    assert batch.u.shape == (4, 200, 4) and batch.K.shape == (4, 200, 4, 8)
    for i in range(4):
        alone = solver.solve(x0[i], weights[i], max_iter=3)
        np.testing.assert_allclose(alone.u, batch.u[i], rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(alone.cost, batch.cost[i], rtol=1e-10)
        assert alone.iterations == batch.iterations[i]


def test_every_torque_is_within_the_limit(pushed_state):
    rng = np.random.default_rng(4)
    weights = np.column_stack([rng.uniform(0, 3000, (6, 4)), rng.uniform(0, 5, (6, 4)), np.zeros((6, 4))])
    res = ILQR(FourLinkModel(torque_limit=200.0), dt=0.01, horizon=300).solve(
        np.tile(pushed_state, (6, 1)), weights, max_iter=4
    )
    assert np.all(np.abs(res.u) <= 200.0)
    assert np.abs(res.u).max() == pytest.approx(200.0)


def test_zero_weights_do_not_make_the_problem_singular(pushed_state):
    solver = ILQR(FourLinkModel(), dt=0.01, horizon=100)
    for w in (np.zeros(12), np.r_[np.full(8, 100.0), np.zeros(4)], np.r_[np.zeros(8), np.ones(4)]):
        res = solver.solve(pushed_state, w, max_iter=3)
        assert np.all(np.isfinite(res.u)) and np.isfinite(res.cost)
    assert np.all(solver.solve(pushed_state, np.zeros(12), max_iter=2).u == 0.0)


def test_a_diverging_problem_is_flagged_not_raised():
    class Exploding(LinearDynamics):
        def step(self, x, u):
            return x * 1e200 + u.sum(-1, keepdims=True)

    solver = ILQR(Exploding(), horizon=20)
    res = solver.solve(np.ones((2, 8)), np.ones((2, 12)), max_iter=3, init="rollout")
    assert np.all(res.status == DIVERGED)
    assert np.all(np.isinf(res.cost))


def test_paper_mode_runs_exactly_the_requested_iterations(pushed_state):
    res = ILQR(FourLinkModel(), dt=0.01, horizon=500).solve(pushed_state, CHECK_WEIGHTS, max_iter=3)
    assert res.iterations == 3 and len(res.cost_history) == 3


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((np.zeros(8), np.zeros(11)), r"weights must have shape \(12,\)"),
        ((np.zeros(8), -np.ones(12)), "weights must be >= 0"),
        ((np.zeros(8), np.full(12, np.nan)), "weights must be finite"),
        ((np.zeros(8), np.full(12, np.inf)), "weights must be finite"),
        ((np.zeros(7), np.ones(12)), r"x0 must have shape \(8,\)"),
        ((np.full(8, np.nan), np.ones(12)), "x0 must be finite"),
        ((np.zeros((3, 8)), np.ones((2, 12))), "disagree on the batch size"),
    ],
)
def test_bad_input_raises_value_error(args, message):
    with pytest.raises(ValueError, match=message):
        ILQR(FourLinkModel(), dt=0.01, horizon=10).solve(*args)


def test_bad_solver_settings_raise_value_error():
    with pytest.raises(ValueError, match="horizon must be an integer >= 1"):
        ILQR(FourLinkModel(), dt=0.01, horizon=0)
    with pytest.raises(ValueError, match="dynamics must provide"):
        ILQR(object(), horizon=10)
    solver = ILQR(FourLinkModel(), dt=0.01, horizon=10)
    with pytest.raises(ValueError, match="max_iter"):
        solver.solve(np.zeros(8), np.ones(12), max_iter=-1)
    with pytest.raises(ValueError, match="init must be one of"):
        solver.solve(np.zeros(8), np.ones(12), init="warm")
    with pytest.raises(ValueError, match="u_init must be finite"):
        solver.solve(np.zeros(8), np.ones(12), u_init=np.zeros((9, 4)))
