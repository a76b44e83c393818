"""The batched ILQR: textbook LQR on a linear system, optimality, limits, batching, bad input."""

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.control.candidates import Candidates
from posture_gym.control.cost import Cost, DiagonalQuadratic
from posture_gym.control.discretization import SemiImplicitEuler, discretize
from posture_gym.control.ilqr import CONVERGED, DIVERGED, ILQR
from posture_gym.model import FourLinkModel
from tests.reference.ilqr import NumpyILQR

CHECK_WEIGHTS = np.array([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])


def robot_solver(model=None, dt=0.01, scheme="euler", **kwargs):
    return ILQR(discretize(model or FourLinkModel(), dt, scheme), **kwargs)


def paper_weights(count, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(0, 3000, (count, 4)), rng.uniform(0, 5, (count, 4)), rng.uniform(0, 1e-5, (count, 4))]
    )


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


@pytest.mark.parametrize("box", ["clamp", "qp"])
@pytest.mark.parametrize("use_limits", [False, True])
def test_converged_solution_is_a_local_minimum(pushed_state, use_limits, box):
    """At convergence the Newton step vanishes, and perturbing the controls (through the
    feedback law, which keeps the unstable rollout well conditioned) never lowers the cost."""
    solver = robot_solver(horizon=500, running_scale=0.01, terminal_scale=1.0, use_limits=use_limits, box=box)
    res = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=100, tol=1e-13)
    assert res.status == CONVERGED
    again = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=1, u_init=res.u, init="rollout")
    assert np.abs(again.k).max() < 1e-6 * np.abs(res.u).max()  # feed-forward step ~ 0
    X, U, K = res.x[None], res.u[None], res.K[None]
    rng = np.random.default_rng(0)
    for _ in range(4):
        direction = rng.normal(0, 1, U.shape)
        for eps in (1e-1, -1e-1, 1e-3):
            Xp, Up = solver._rollouts(
                Candidates(pushed_state[None], X, U, K, eps * direction, np.ones(1), np.zeros(1, int), None)
            )
            assert solver.cost(Xp, Up, CHECK_WEIGHTS[None])[0] >= res.cost * (1 - 1e-12)
    if use_limits:
        assert np.abs(res.u).max() == pytest.approx(500.0)  # the limit binds
        assert np.all(np.abs(res.u) <= 500.0)


def test_the_box_qp_fixed_point_satisfies_the_box_kkt_conditions(pushed_state):
    """At the converged box-QP solution, one more backward pass from it finds the control
    gradient Q_u zero on free controls, <= 0 at the upper and >= 0 at the lower bound."""
    solver = robot_solver(horizon=500, running_scale=0.01, terminal_scale=1.0, box="qp")
    res = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=100, tol=1e-14)
    assert res.status == CONVERGED
    again = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=1, u_init=res.u, init="rollout")
    grad, u = again.grad_u, res.u
    scale = np.abs(grad).max()
    upper, lower = u >= 500.0 - 1e-9, u <= -500.0 + 1e-9
    assert upper.sum() + lower.sum() >= 5  # the box binds
    free = ~(upper | lower)
    assert np.abs(grad[free]).max() < 1e-6 * scale
    assert np.all(grad[upper] <= 1e-6 * scale) and np.all(grad[lower] >= -1e-6 * scale)
    assert scale > 1e-6  # the bound channels do push against the box


def test_the_box_qp_kernel_solves_random_box_qps():
    from scipy.optimize import minimize

    from posture_gym.kernels.box_qp import box_qp as _box_qp

    rng = np.random.default_rng(0)
    m = 4
    for _ in range(20):
        L = rng.normal(size=(m, m))
        H, q = L @ L.T + 0.05 * np.eye(m), rng.normal(size=m) * 3
        lo, hi = -rng.uniform(0.1, 1, m), rng.uniform(0.1, 1, m)
        x, free = rng.uniform(lo, hi), np.ones(m, bool)
        work = [np.empty((m, m)), *(np.empty(m) for _ in range(5))]
        _box_qp(H, q, lo, hi, 0.0, x, free, *work)
        g = H @ x + q
        assert np.all(x >= lo) and np.all(x <= hi)
        assert np.abs(g[free]).max(initial=0.0) < 1e-8
        assert np.all(g[~free & (x <= lo)] >= 0) and np.all(g[~free & (x >= hi)] <= 0)
        ref = minimize(
            lambda z, H=H, q=q: 0.5 * z @ H @ z + q @ z,
            np.zeros(m),
            jac=lambda z, H=H, q=q: H @ z + q,
            bounds=list(zip(lo, hi, strict=True)),
            method="L-BFGS-B",
            options={"ftol": 1e-15, "gtol": 1e-12},
        )
        assert 0.5 * x @ H @ x + q @ x <= ref.fun + 1e-10


@pytest.mark.parametrize(
    ("max_iter", "tol"), [(3, None), pytest.param(200, 1e-13, marks=pytest.mark.slow)]
)  # converged: 20 s of the numpy solver
def test_the_compiled_solver_equals_the_numpy_solver_it_replaced(pushed_state, max_iter, tol):
    """Same algorithm, same decisions: the same iterations and statuses, costs to 1e-9 and,
    after 3 iterations, trajectories to 1e-9. Two things rounding may change: a controller
    whose rollout falls is chaotic (its 1e-14 differences grow to O(1) along the fall), so
    there both must only agree that it falls; and at a converged optimum the cost is flat
    to first order, so 1e-14 in the cost leaves the trajectory free at ~1e-7."""
    model, P = FourLinkModel(), 12 if max_iter == 3 else 8  # the numpy solver is slow
    W, X0 = paper_weights(P, seed=5), np.tile(pushed_state, (P, 1))
    ours = robot_solver(model, horizon=300).solve(X0, W, max_iter=max_iter, tol=tol)
    # the reference one problem at a time: it decided the line search and the box rule for
    # a whole batch at once (a partial first step of one problem changed the others)
    alone = [
        NumpyILQR(model, dt=0.01, horizon=300).solve(x, w, max_iter=max_iter, tol=tol)
        for x, w in zip(X0, W, strict=True)
    ]
    ref = type(ours)(
        *(
            np.stack([getattr(r, f) for r in alone])
            for f in ("x", "u", "K", "k", "cost", "iterations", "status")
        )
    )

    def upright(x):
        return np.all(np.abs(x[:, :, :4] - model.upright_q).max(axis=1) < 1.0, axis=-1)

    stands = upright(ref.x)
    np.testing.assert_array_equal(upright(ours.x), stands)
    if tol is not None:
        stands &= ref.status == CONVERGED
    assert stands.sum() >= P // 2
    np.testing.assert_array_equal(ours.iterations[stands], ref.iterations[stands])
    np.testing.assert_array_equal(ours.status[stands], ref.status[stands])
    np.testing.assert_allclose(ours.cost[stands], ref.cost[stands], rtol=1e-9)
    atol = 1e-9 if tol is None else 1e-6
    np.testing.assert_allclose(ours.x[stands], ref.x[stands], rtol=0, atol=atol)
    np.testing.assert_allclose(ours.u[stands], ref.u[stands], rtol=0, atol=atol * 500)


def test_a_user_cost_term_acts_as_the_equivalent_change_of_q(pushed_state):
    extra = np.array([0.0, 500.0, 0.0, 250.0, 0.0, 1.0, 0.0, 0.0])
    model = FourLinkModel()
    term = DiagonalQuadratic(
        model.upright_state, q=extra, r=np.zeros(4), running_scale=1.0, terminal_scale=2.0
    )
    solver = robot_solver(model, horizon=300, cost_terms=[term])
    with_term = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=5)
    changed_q = CHECK_WEIGHTS + np.r_[extra, np.zeros(4)]
    plain = robot_solver(model, horizon=300)
    as_q = plain.solve(pushed_state, changed_q, max_iter=5)
    np.testing.assert_allclose(with_term.u, as_q.u, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(with_term.cost, as_q.cost, rtol=1e-12)
    assert np.abs(with_term.u - plain.solve(pushed_state, CHECK_WEIGHTS, max_iter=5).u).max() > 1.0
    # the same through a cost object given to solve()
    cost = Cost([DiagonalQuadratic(model.upright_state, changed_q[:8], changed_q[8:])])
    np.testing.assert_allclose(
        plain.solve(pushed_state, cost=cost, max_iter=5).u, as_q.u, rtol=1e-9, atol=1e-9
    )


@pytest.mark.parametrize("box", ["clamp", "qp"])
def test_converged_cost_equals_crocoddyl(pushed_state, box):
    crocoddyl = pytest.importorskip("crocoddyl")
    from posture_gym.control.crocoddyl_reference import check_one_step, shooting_problem

    model = FourLinkModel()
    assert check_one_step(model) < 1e-12  # crocoddyl's dynamics are ours (gravity on)
    problem = shooting_problem(model, pushed_state, CHECK_WEIGHTS, 500, 0.01)
    for solver_class, use_limits in ((crocoddyl.SolverFDDP, False), (crocoddyl.SolverBoxFDDP, True)):
        ref = solver_class(problem)
        ref.solve([], [], 300)
        ours = robot_solver(
            model, horizon=500, running_scale=0.01, terminal_scale=1.0, use_limits=use_limits, box=box
        )
        cost = ours.solve(pushed_state, CHECK_WEIGHTS, max_iter=200, tol=1e-13).cost
        assert cost == pytest.approx(ref.cost, rel=1e-6)


def test_cost_decreases_monotonically_once_feasible(pushed_state):
    solver = robot_solver(horizon=500)
    res = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=12, init="rollout")
    history = np.array(res.cost_history)
    assert np.all(np.diff(history) <= 1e-12 * history[:-1])
    res = solver.solve(pushed_state, CHECK_WEIGHTS, max_iter=12)  # gaps closed by iteration 1
    history = np.array(res.cost_history)
    assert np.all(np.diff(history) <= 1e-12 * history[:-1])


def test_batched_solve_equals_solving_each_alone(pushed_state, threads):
    rng = np.random.default_rng(3)
    weights = np.column_stack(
        [rng.uniform(0, 3000, (4, 4)), rng.uniform(0, 5, (4, 4)), rng.uniform(0, 1e-5, (4, 4))]
    )
    x0 = pushed_state + rng.normal(0, 0.01, (4, 8))
    solver = robot_solver(horizon=200)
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
    res = robot_solver(FourLinkModel(torque_limit=200.0), horizon=300).solve(
        np.tile(pushed_state, (6, 1)), weights, max_iter=4
    )
    assert np.all(np.abs(res.u) <= 200.0)
    assert np.abs(res.u).max() == pytest.approx(200.0)


def test_zero_weights_do_not_make_the_problem_singular(pushed_state):
    solver = robot_solver(horizon=100)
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
    res = robot_solver(horizon=500).solve(pushed_state, CHECK_WEIGHTS, max_iter=3)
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
        (("upright", np.ones(12)), "x0 must be real numbers, got 'upright'"),
        (({"q": 0.0}, np.ones(12)), "x0 must be real numbers, got {'q': 0.0}"),
        ((np.zeros(8) + 1j, np.ones(12)), "x0 must be real numbers"),
        (([[0.0] * 8, [0.0] * 7], np.ones(12)), "x0 must be a rectangular array of real numbers"),
        ((np.zeros((3, 8)), np.ones((2, 12))), r"disagree on the number of problems: x0 3, the weights 2$"),
        ((np.zeros((0, 8)), np.ones(12)), "an empty batch"),
    ],
)
def test_bad_input_raises_value_error(args, message):
    with pytest.raises(ValueError, match=message):
        robot_solver(horizon=10).solve(*args)


def test_a_cost_for_another_number_of_problems_is_named_as_the_cost():
    solver = robot_solver(horizon=10)
    with pytest.raises(ValueError, match=r"number of problems: x0 3, the cost 2$"):
        solver.solve(np.zeros((3, 8)), cost=solver.paper_cost(np.ones((2, 12))), max_iter=1)


def test_bad_solver_settings_raise_value_error():
    with pytest.raises(ValueError, match="horizon must be an integer >= 1"):
        robot_solver(horizon=0)
    with pytest.raises(ValueError, match="dynamics must provide"):
        ILQR(object(), horizon=10)
    solver = robot_solver(horizon=10)
    with pytest.raises(ValueError, match="max_iter"):
        solver.solve(np.zeros(8), np.ones(12), max_iter=-1)
    with pytest.raises(ValueError, match="init must be one of"):
        solver.solve(np.zeros(8), np.ones(12), init="warm")
    with pytest.raises(ValueError, match="u_init must have shape"):
        solver.solve(np.zeros(8), np.ones(12), u_init=np.zeros((9, 4)))
    with pytest.raises(ValueError, match="u_init must be finite"):
        solver.solve(np.zeros(8), np.ones(12), u_init=np.full((10, 4), np.nan))
    with pytest.raises(ValueError, match="alphas must be step lengths"):
        robot_solver(horizon=10, alphas=())
    with pytest.raises(ValueError, match="alphas must be step lengths"):
        robot_solver(horizon=10, alphas=(2.0, 1.0))
    with pytest.raises(ValueError, match=r"tol must be a (finite )?number"):
        solver.solve(np.zeros(8), np.ones(12), tol="a")
    with pytest.raises(ValueError, match="running_scale must be a"):
        robot_solver(horizon=10, running_scale="1")
    with pytest.raises(ValueError, match="horizon must be an integer"):
        robot_solver(horizon=True)
    with pytest.raises(ValueError, match="box must be one of"):
        robot_solver(horizon=10, box="projected")
    with pytest.raises(ValueError, match="either weights"):
        solver.solve(np.zeros(8))
    with pytest.raises(ValueError, match="dynamics must provide"):
        ILQR(FourLinkModel(), horizon=10)  # a continuous model: discretize it first


def test_one_problem_of_a_batch_does_not_change_how_the_others_are_solved(threads):
    """Weights from an MQEA run whose first step closes only part of its defects: solved in
    a batch, every other problem must still get exactly its solo result."""
    from posture_gym.tuning.problem import PostureProblem

    c = [112.612, 2280.61, 31.4488, 1966.67, 0.0759899, 0.167926, 1.9279, 1.09583]
    c += [2.71611e-08, 5.89776e-06, 8.9781e-06, 6.28519e-07]
    v = [1349.32, 1770.06, 2834.15, 240.101, 0.234913, 1.33799, 2.13565, 0.177386]
    v += [8.39338e-06, 7.51354e-07, 3.95682e-06, 6.5388e-06]
    problem = PostureProblem(record_history=False)
    together = problem.simulate(np.array([c, v]))[0]
    np.testing.assert_array_equal(together.F[1], problem.simulate(np.array([v]))[0].F[0])
    np.testing.assert_array_equal(together.F[0], problem.simulate(np.array([c]))[0].F[0])
    assert not together.fell[1]


class Pendulum:
    """A damped pendulum on a torque that may be limited on one side only."""

    state_dim, control_dim, target = 2, 1, np.zeros(2)

    def __init__(self, limits):
        self.control_limits = limits

    def step(self, x, u):
        th, w = x[..., 0], x[..., 1]
        w2 = w + 0.05 * (-9.81 * np.sin(th) - 0.1 * w + u[..., 0])
        return np.stack([th + 0.05 * w2, w2], axis=-1)

    def linearize(self, x, u):
        th = x[..., 0]
        A = np.zeros((*x.shape[:-1], 2, 2))
        A[..., 1, 0], A[..., 1, 1] = -0.05 * 9.81 * np.cos(th), 1 - 0.005
        A[..., 0, 0], A[..., 0, 1] = 1 + 0.05 * A[..., 1, 0], 0.05 * A[..., 1, 1]
        B = np.zeros((*x.shape[:-1], 2, 1))
        B[..., 1, 0], B[..., 0, 0] = 0.05, 0.0025
        return A, B


@pytest.mark.parametrize(
    "limits", [(np.array([-np.inf]), np.array([5.0])), (np.array([-5.0]), np.array([np.inf]))]
)
def test_a_one_sided_box_is_handled_alike_by_both_rules(limits):
    w = np.array([10.0, 1.0, 0.01])
    free = ILQR(Pendulum(None), horizon=60).solve(np.array([0.8, 0.0]), w, max_iter=100, tol=1e-12)
    costs = {}
    for box in ("clamp", "qp"):
        res = ILQR(Pendulum(limits), horizon=60, box=box).solve(
            np.array([0.8, 0.0]), w, max_iter=100, tol=1e-12
        )
        assert res.status == CONVERGED
        costs[box] = res.cost
    assert costs["clamp"] == pytest.approx(costs["qp"], rel=1e-8)
    assert costs["clamp"] >= free.cost * (1 - 1e-12)


def test_a_solve_whose_every_rollout_blows_up_is_diverged(pushed_state):
    x0 = pushed_state.copy()
    x0[4:] += 1e3
    res = robot_solver(horizon=200).solve(x0, CHECK_WEIGHTS, max_iter=3)
    assert res.status == DIVERGED


def test_cost_terms_and_jacobians_that_do_not_fit_are_refused(pushed_state):
    model = FourLinkModel()
    solver = robot_solver(horizon=20)
    bad_r = Cost([DiagonalQuadratic(model.upright_state, np.ones(8), [2e-6])])
    with pytest.raises(ValueError, match="controls of 1, the dynamics have 8 and 4"):
        solver.solve(pushed_state, cost=bad_r)
    with pytest.raises(ValueError, match="states of 4"):
        robot_solver(horizon=20, cost_terms=[DiagonalQuadratic(np.zeros(4), np.ones(4), np.ones(4))])

    class Transposed(Pendulum):
        def linearize(self, x, u):
            A, B = super().linearize(x, u)
            return A, np.swapaxes(B, -1, -2)

    with pytest.raises(ValueError, match="linearize must return"):
        ILQR(Transposed(None), horizon=5).solve(np.array([0.3, 0.0]), np.ones(3), max_iter=2, init="rollout")


@pytest.mark.parametrize("init", ["hold", "target"])
def test_a_held_start_computes_two_steps_of_defects_and_solves_as_with_all(pushed_state, init):
    """Held at its start (or the target) with constant controls, every step's defect after the
    first is the second's: dynamics that compute each row as alone give it from two steps,
    the same bits as the defects of every step, which other dynamics get."""
    calls = []

    class Counted(SemiImplicitEuler):
        def step(self, x, u, external_force=None):
            calls.append(np.shape(x)[1])
            return super().step(x, u, external_force)

    class Unsplit(Counted):
        splits_by_problem = False

    model, force = FourLinkModel(), np.array([[30.0, 0.0], [-20.0, 5.0]])
    x0 = np.stack([pushed_state, 0.5 * pushed_state])
    runs = []
    for dyn in (Counted(model, 0.01), Unsplit(model, 0.01)):
        calls.clear()
        weights = np.stack([CHECK_WEIGHTS] * 2)
        runs.append(ILQR(dyn, horizon=60).solve(x0, weights, init=init, external_force=force))
        assert calls[0] == (60 if isinstance(dyn, Unsplit) else 2)  # the defects: the first step call
    np.testing.assert_array_equal(runs[0].u, runs[1].u)
    np.testing.assert_array_equal(runs[0].x, runs[1].x)


def test_generic_dynamics_need_no_target_when_a_cost_is_given():
    class NoTarget(Pendulum):
        target = None

    solver = ILQR(NoTarget(None), horizon=30)
    cost = Cost([DiagonalQuadratic(np.zeros(2), [10.0, 1.0], [0.01])])
    assert solver.solve(np.array([0.5, 0.0]), cost=cost, max_iter=20, tol=1e-10).status == CONVERGED
    with pytest.raises(ValueError, match=r"dynamics\.target"):
        solver.solve(np.array([0.5, 0.0]), np.ones(3))


class StepByStep(SemiImplicitEuler):
    """The same dynamics without their compiled line search: the solver rolls out step by step."""

    feedback_rollout = None


@pytest.mark.parametrize("scheme", ["euler", "rk4"])
def test_a_zero_external_force_is_no_force_bit_for_bit(pushed_state, scheme):
    solver = robot_solver(scheme=scheme, horizon=60)
    x0 = np.stack([pushed_state, pushed_state * 0.99])
    plain = solver.solve(x0, CHECK_WEIGHTS, max_iter=3)
    zero = solver.solve(x0, CHECK_WEIGHTS, max_iter=3, external_force=np.zeros(2))
    np.testing.assert_array_equal(zero.u, plain.u)
    np.testing.assert_array_equal(zero.K, plain.K)


def test_the_plan_under_an_external_force_is_a_rollout_of_the_pushed_dynamics(pushed_state):
    """Each problem's returned trajectory follows its own force, the compiled line search
    equals the step-by-step one, and the force changes the plan (it is not ignored)."""
    model = FourLinkModel()
    force = np.array([[60.0, 0.0], [-40.0, 10.0]])
    x0 = np.stack([pushed_state, pushed_state])
    compiled = ILQR(discretize(model, 0.01), horizon=80)
    res = compiled.solve(x0, CHECK_WEIGHTS, max_iter=4, external_force=force)
    for p in range(2):
        after = compiled.dynamics.step(res.x[p, :-1], res.u[p], np.broadcast_to(force[p], (80, 2)))
        np.testing.assert_allclose(after, res.x[p, 1:], rtol=0, atol=1e-12)
    fallback = ILQR(StepByStep(model, 0.01), horizon=80).solve(
        x0, CHECK_WEIGHTS, max_iter=4, external_force=force
    )
    np.testing.assert_allclose(fallback.u, res.u, rtol=1e-9, atol=1e-9)
    plain = compiled.solve(x0, CHECK_WEIGHTS, max_iter=4)
    assert np.abs(plain.u - res.u).max() > 1.0  # N m: the plan leans against the push


def test_the_external_force_enters_as_the_model_s_push():
    """The dynamics' force is the chain model's ``external_force`` at the push point."""
    model = FourLinkModel()
    rng = np.random.default_rng(3)
    x, u, f = rng.normal(0, 0.1, 8) + model.upright_state, rng.normal(0, 30, 4), np.array([50.0, -20.0])
    step = SemiImplicitEuler(model, 0.01).step(x, u, f)
    ddq = model.forward_dynamics(x[:4], x[4:], u, f)
    np.testing.assert_allclose(step[4:], x[4:] + 0.01 * ddq, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "force, match",
    [
        (np.zeros(3), r"shape \(2,\) or \(2, 2\)"),
        (np.zeros((3, 2)), r"shape \(2,\) or \(2, 2\)"),
        (np.array([np.nan, 0.0]), "finite"),
        ("push", "real numbers"),
        (np.array([1.0 + 2j, 0.0]), "real numbers"),
        ([True, False], "real numbers"),
    ],
)
def test_a_bad_external_force_is_a_value_error(pushed_state, force, match):
    solver = robot_solver(horizon=20)
    with pytest.raises(ValueError, match=match):
        solver.solve(np.stack([pushed_state] * 2), CHECK_WEIGHTS, external_force=force)


def test_an_external_force_needs_dynamics_that_take_one(pushed_state):
    solver = ILQR(LinearDynamics(), horizon=20)
    with pytest.raises(ValueError, match="accepts_force"):
        solver.solve(pushed_state, CHECK_WEIGHTS, external_force=[10.0, 0.0])


class ReadsJacobians(SemiImplicitEuler):
    """The same dynamics, linearised by a subclass's ``_linearize``: the backward pass reads
    the ``A`` and ``B`` it writes instead of computing them itself."""

    def _linearize(self, X, U, F, A, B):
        super()._linearize(X, U, F, A, B)


@pytest.mark.parametrize("box", ["clamp", "qp"])
@pytest.mark.parametrize("problems", [2, 40], ids=["one-at-a-time", "blocks"])
@pytest.mark.parametrize("init", ["hold", "rollout"])
def test_the_backward_pass_linearises_the_euler_step_as_the_linearisation_bit_for_bit(
    pushed_state, box, problems, init
):
    """The compiled Euler step's Jacobians computed inside the sweep (its blocks of lanes and
    its one problem at a time) give the solve that reading ``A`` and ``B`` gives, under
    forces, from a held start (one linearisation for every step) and from a rollout."""
    model = FourLinkModel()
    rng = np.random.default_rng(problems)
    x0 = pushed_state + rng.normal(0.0, 0.02, (problems, 8))
    weights = CHECK_WEIGHTS * rng.uniform(0.5, 2.0, (problems, 12))
    force = np.column_stack([rng.uniform(-40.0, 40.0, problems), np.zeros(problems)])
    fused, read = (ILQR(dyn(model, 0.01), horizon=50, box=box) for dyn in (SemiImplicitEuler, ReadsJacobians))
    assert fused._linearized_in_backward() and not read._linearized_in_backward()
    for f in (None, force):
        a = fused.solve(x0, weights, max_iter=4, init=init, external_force=f)
        b = read.solve(x0, weights, max_iter=4, init=init, external_force=f)
        assert np.isfinite(a.cost).all()
        for got, want in ((a.u, b.u), (a.K, b.K), (a.k, b.k), (a.cost, b.cost), (a.grad_u, b.grad_u)):
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("where", ["instance", "class"])
@pytest.mark.parametrize("name", ["linearize", "linearize_into", "_linearize"])
def test_a_patched_linearisation_is_called(pushed_state, monkeypatch, where, name):
    """A spy on any of the linearisation's methods, on the dynamics object or its class, is
    called (the backward pass then reads the A and B it gives): the same solve, through it."""
    dyn, calls = SemiImplicitEuler(FourLinkModel(), 0.01), []
    original = getattr(SemiImplicitEuler, name)

    def spy(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs) if where == "class" else original(dyn, *args, **kwargs)

    monkeypatch.setattr(dyn if where == "instance" else SemiImplicitEuler, name, spy)
    assert ILQR(dyn, horizon=30)._linearized_in_backward() is None
    patched = ILQR(dyn, horizon=30).solve(pushed_state, CHECK_WEIGHTS, max_iter=3)
    monkeypatch.undo()
    plain = ILQR(SemiImplicitEuler(FourLinkModel(), 0.01), horizon=30).solve(
        pushed_state, CHECK_WEIGHTS, max_iter=3
    )
    assert len(calls) >= 3
    np.testing.assert_array_equal(patched.u, plain.u)


def test_a_linearisation_patched_on_the_instance_is_used(pushed_state):
    """A patch on the dynamics object itself (not its class) changes the solve, as it did
    before the backward pass computed the Euler Jacobians itself."""
    dyn, calls = SemiImplicitEuler(FourLinkModel(), 0.01), []
    original = dyn._linearize

    def scaled(X, U, F, A, B):
        calls.append(len(X))
        original(X, U, F, A, B)
        B *= 1.5

    plain = ILQR(SemiImplicitEuler(FourLinkModel(), 0.01), horizon=30).solve(
        pushed_state, CHECK_WEIGHTS, max_iter=3
    )
    dyn._linearize = scaled
    patched = ILQR(dyn, horizon=30).solve(pushed_state, CHECK_WEIGHTS, max_iter=3)
    assert len(calls) == 3
    assert patched.cost != plain.cost
