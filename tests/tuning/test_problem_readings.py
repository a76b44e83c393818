"""The problem settings that readings of the paper change: how f1-f3 are measured, the ILQR's
line search and its starts (gravity torque, the LQR about upright)."""

import numpy as np
import pytest

from posture_gym.control.discretization import discretize
from posture_gym.control.lqr import initial_guess, lqr_about_upright
from posture_gym.model import FourLinkModel
from posture_gym.objectives import ObjectiveDefinition, evaluate
from posture_gym.trajectory import Trajectory
from posture_gym.tuning.problem import PostureProblem

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def trajectory():
    model = FourLinkModel()
    x = model.upright_state + 0.01 * RNG.standard_normal((3, 101, 8))
    u = 20 * RNG.standard_normal((3, 100, 4))
    return model, Trajectory(x, u, 0.01)


def test_the_default_definition_is_the_papers_text(trajectory):
    model, traj = trajectory
    obj = evaluate(traj, model, definition=ObjectiveDefinition())
    err = np.rad2deg(traj.x[..., :4] - model.upright_q)
    np.testing.assert_array_equal(obj.f1, np.sqrt(np.mean(err[:, -1] ** 2, axis=-1)))
    np.testing.assert_array_equal(obj.f2, np.abs(traj.u).sum(-1).mean(-1))
    np.testing.assert_array_equal(obj.F, evaluate(traj, model).F)


def test_the_other_readings_of_f1_f2_f3(trajectory):
    model, traj = trajectory
    err = np.rad2deg(traj.x[..., :4] - model.upright_q)
    absolute = evaluate(traj, model, definition=ObjectiveDefinition(f1_angles="absolute"))
    np.testing.assert_allclose(absolute.f1, np.sqrt(np.mean(np.cumsum(err[:, -1], -1) ** 2, -1)))
    window = evaluate(traj, model, definition=ObjectiveDefinition(f1_window=0.2))  # the last 21 samples
    np.testing.assert_allclose(window.f1, np.sqrt(np.mean(err[:, -21:] ** 2, axis=(1, 2))))
    mean = evaluate(traj, model, definition=ObjectiveDefinition(f2="mean"))
    np.testing.assert_allclose(mean.f2, np.abs(traj.u).mean(-1).mean(-1))
    rms = evaluate(traj, model, definition=ObjectiveDefinition(f2="rms"))
    np.testing.assert_allclose(rms.f2, np.sqrt((traj.u**2).sum(-1).mean(-1)))
    integral = evaluate(traj, model, definition=ObjectiveDefinition(f2="integral"))
    np.testing.assert_allclose(integral.f2, np.abs(traj.u).sum(axis=(1, 2)) * 0.01)
    later = evaluate(traj, model, definition=ObjectiveDefinition(f3_offset=0.5))
    np.testing.assert_allclose(later.f3, evaluate(traj, model).f3 + 0.5)


@pytest.mark.parametrize("f2", ["sum", "mean", "rms", "integral"])
def test_a_fall_gets_the_worst_f2_of_each_definition(trajectory, f2):
    model, traj = trajectory
    fallen = Trajectory(np.where(np.arange(101)[None, :, None] > 50, np.nan, traj.x), traj.u, traj.dt)
    d = ObjectiveDefinition(f2=f2)
    worst, standing = evaluate(fallen, model, definition=d), evaluate(traj, model, definition=d)
    assert worst.fell.all() and np.all(worst.f2 > standing.f2)


def test_f3_with_a_speed_band_waits_for_the_joints_to_settle():
    model = FourLinkModel()
    x = np.tile(model.upright_state, (1, 201, 1))
    x[0, :, 4] = np.deg2rad(30.0) * np.exp(-np.arange(201) * 0.05)  # a knee still moving, angles upright
    traj = Trajectory(x, np.zeros((1, 200, 4)), 0.01)
    assert evaluate(traj, model).f3[0] == 0.0
    settled = evaluate(traj, model, definition=ObjectiveDefinition(f3_velocity=5.0)).f3[0]
    assert settled == pytest.approx(0.01 * np.ceil(np.log(6.0) / 0.05), abs=0.011)


@pytest.mark.parametrize(
    "fields",
    [
        {"f1_angles": "relative"},
        {"f1_window": -1.0},
        {"f2": "max"},
        {"f3_velocity": 0.0},
        {"f3_velocity": "5"},
    ],
)
def test_a_bad_definition_is_refused(fields):
    with pytest.raises(ValueError, match=next(iter(fields))):
        ObjectiveDefinition(**fields)


def test_problem_settings_of_a_reading_round_trip():
    problem = PostureProblem(
        horizon=100, line_search=False, init="lqr", objectives={"f2": "rms", "f3_velocity": 4.0}
    )
    assert problem.settings["line_search"] is False
    assert problem.settings["objectives"]["f2"] == "rms"
    rebuilt = PostureProblem.from_settings(problem.settings)
    assert rebuilt.settings == problem.settings and rebuilt.ilqr.line_search is False
    W = problem.xl + RNG.random((3, 12)) * (problem.xu - problem.xl)
    np.testing.assert_array_equal(rebuilt.simulate(W)[0].F, problem.simulate(W)[0].F)
    with pytest.raises(ValueError, match="objectives"):
        PostureProblem(horizon=100, objectives={"f4": 1})


@pytest.mark.parametrize("kind", ["gravity", "lqr"])
def test_the_guessed_starts_are_dynamically_consistent_and_within_the_box(kind):
    model = FourLinkModel()
    dynamics = discretize(model, 0.01, "euler")
    x0 = model.upright_state + 0.02 * RNG.standard_normal((4, 8))
    W = np.r_[np.full(4, 500.0), np.full(4, 1.0), np.full(4, 1e-5)]
    X, U = initial_guess(kind, dynamics, x0, np.tile(W, (4, 1)), 50)
    np.testing.assert_array_equal(X[:, 0], x0)
    np.testing.assert_allclose(X[:, 1:], dynamics.step(X[:, :-1], U), atol=1e-12)
    assert np.all(np.abs(U) <= model.torque_limits + 1e-12)
    if kind == "lqr":  # the LQR about upright holds a small offset: the state returns toward upright
        assert np.abs(X[:, -1] - model.upright_state).max() < np.abs(x0 - model.upright_state).max()


def test_the_lqr_gain_satisfies_the_riccati_equation():
    dynamics = discretize(FourLinkModel(), 0.01, "euler")
    w = np.r_[np.full(4, 100.0), np.full(4, 1.0), np.full(4, 1e-3)]
    (P,), (K,) = lqr_about_upright(dynamics, w[None])
    A, B = dynamics.linearize(dynamics.model.upright_state[None], np.zeros((1, 4)))
    A, B, Q = A[0], B[0], np.diag(w[:8])
    np.testing.assert_allclose(P, Q + A.T @ P @ (A - B @ K), rtol=1e-6, atol=1e-6)


def test_a_problem_with_the_lqr_start_solves_from_it():
    hold = PostureProblem(horizon=150)
    lqr = PostureProblem(horizon=150, init="lqr")
    W = hold.xl + RNG.random((4, 12)) * (hold.xu - hold.xl)
    a, b = hold.simulate(W)[0], lqr.simulate(W)[0]
    assert np.isfinite(b.F).all() and not np.array_equal(a.F, b.F)


def test_a_plan_replayed_in_its_own_model_follows_it():
    """With replay='plan' the measured trajectory is the ILQR's own (its model, its step):
    the closed-loop replay of a plan that its forward pass made consistent is that plan."""
    problem = PostureProblem(horizon=120, replay="plan")
    W = problem.xl + RNG.random((3, 12)) * (problem.xu - problem.xl)
    _, res, traj = problem.simulate(W)
    np.testing.assert_allclose(traj.x, res.x, atol=1e-9)
    assert PostureProblem.from_settings(problem.settings).replay == "plan"


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"simulator": "mujoco"}, "mujoco"),
        ({"push_mode": "actuated"}, "actuated"),
        ({"controller": "mpc"}, "mpc"),
        ({"scenarios": "robust"}, "scenarios"),
        ({"replay": "euler"}, "replay"),
    ],
)
def test_a_replay_in_the_plan_model_is_refused_where_it_cannot_run(kwargs, named):
    with pytest.raises(ValueError, match=named):
        PostureProblem(horizon=100, **{"replay": "plan", **kwargs})


def test_a_policy_of_a_problem_with_the_lqr_start_plans_as_the_problem_does():
    from posture_gym.control.policy import ILQRPolicy

    problem = PostureProblem(horizon=120, init="lqr")
    W = problem.xl + RNG.random((1, 12)) * (problem.xu - problem.xl)
    _, res, _ = problem.simulate(W)
    policy = ILQRPolicy(W[0], problem.ilqr, max_iter=problem.max_iter, init="lqr")
    policy.replan(problem.x0[None])
    np.testing.assert_array_equal(policy.plan.u, res.u)
    with pytest.raises(ValueError, match="init"):
        ILQRPolicy(W[0], problem.ilqr, init="warm")
