"""Discrete dynamics: exact Jacobians of both schemes, and agreement with the env's integrator."""

import numpy as np
import pytest

from posture_gym.control.discretization import RK4, SemiImplicitEuler, discretize
from posture_gym.model import FourLinkModel


def states(n=4, seed=0):
    rng = np.random.default_rng(seed)
    model = FourLinkModel()
    return model, model.upright_state + rng.normal(0, 0.25, (n, 8)), rng.normal(0, 80, (n, 4))


@pytest.mark.parametrize("scheme", [SemiImplicitEuler, RK4])
def test_jacobians_match_central_differences(scheme):
    model, x, u = states()
    dyn = scheme(model, 0.01)
    A, B = dyn.linearize(x, u)
    eps = 1e-6
    A_num = np.stack(
        [(dyn.step(x + eps * e, u) - dyn.step(x - eps * e, u)) / (2 * eps) for e in np.eye(8)], -1
    )
    B_num = np.stack(
        [(dyn.step(x, u + eps * e) - dyn.step(x, u - eps * e)) / (2 * eps) for e in np.eye(4)], -1
    )
    assert np.abs(A - A_num).max() <= 1e-6 * np.abs(A).max()
    assert np.abs(B - B_num).max() <= 1e-6 * np.abs(B).max()


def test_semi_implicit_euler_is_velocity_first():
    model, x, u = states(1)
    ddq = model.forward_dynamics(x[0, :4], x[0, 4:], u[0])
    v = x[0, 4:] + 0.01 * ddq
    np.testing.assert_allclose(
        SemiImplicitEuler(model, 0.01).step(x, u)[0], np.concatenate([x[0, :4] + 0.01 * v, v])
    )


def test_single_robot_fast_path_equals_batched_step():
    model, x, u = states(3)
    dyn = SemiImplicitEuler(model, 0.01)
    batched = dyn.step(x, u)
    for i in range(3):
        np.testing.assert_allclose(
            dyn.step(x[i : i + 1], u[i : i + 1])[0], batched[i], rtol=1e-13, atol=1e-13
        )


def test_rk4_equals_the_env_integrator():
    model, x, u = states(3)
    np.testing.assert_allclose(
        RK4(model, 0.01).step(x, u), model.rk4_step(x, u, 0.01), rtol=1e-12, atol=1e-12
    )


def test_linearize_batches_over_population_and_time(threads):
    model, x, u = states(6)
    A, B = SemiImplicitEuler(model, 0.01).linearize(x.reshape(2, 3, 8), u.reshape(2, 3, 4))
    A1, B1 = SemiImplicitEuler(model, 0.01).linearize(x[4], u[4])
    assert A.shape == (2, 3, 8, 8) and B.shape == (2, 3, 8, 4)
    np.testing.assert_allclose(A[1, 1], A1, rtol=1e-13)
    np.testing.assert_allclose(B[1, 1], B1, rtol=1e-13)


def test_bad_arguments():
    model = FourLinkModel()
    with pytest.raises(ValueError, match="scheme must be one of"):
        discretize(model, 0.01, "leapfrog")
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        discretize(model, 0.0)
