"""Physics of FourLinkModel: tests that fail when an equation is wrong."""

import math
import pickle

import numpy as np
import pytest

from posture_gym.model import FourLinkModel

RNG = np.random.default_rng(12345)


def random_states(model, n, spread=0.4, speed=1.5):
    rng = np.random.default_rng(7)
    q = model.upright_q + rng.normal(0.0, spread, (n, 4))
    dq = rng.normal(0.0, speed, (n, 4))
    tau = rng.normal(0.0, 150.0, (n, 4))
    return q, dq, tau


MODELS = [
    FourLinkModel(),
    FourLinkModel(com_fractions=0.5),
    FourLinkModel(
        masses=(3.0, 5.0, 40.0, 2.0), lengths=(0.4, 0.45, 0.6, 0.7), com_fractions=(0.3, 0.6, 0.5, 0.9)
    ),
]


@pytest.mark.parametrize("model", MODELS)
def test_mass_matrix_equals_point_mass_jacobian_assembly(model):
    q, _, _ = random_states(model, 16)
    jac = model.point_jacobians(q)  # (n, 4 masses, 2, 4)
    assembled = np.einsum("i,nixk,nixl->nkl", model.masses, jac, jac)
    np.testing.assert_allclose(model.mass_matrix(q), assembled, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("model", MODELS)
def test_point_jacobians_match_finite_differences_of_positions(model):
    q, _, _ = random_states(model, 4)
    eps = 1e-6
    num = np.stack(
        [
            (model.mass_positions(q + eps * e) - model.mass_positions(q - eps * e)) / (2 * eps)
            for e in np.eye(4)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(model.point_jacobians(q), num, atol=1e-8)
    sh = lambda q: model.joint_positions(q)[..., 3, :]  # noqa: E731
    num_sh = np.stack([(sh(q + eps * e) - sh(q - eps * e)) / (2 * eps) for e in np.eye(4)], axis=-1)
    np.testing.assert_allclose(model.shoulder_jacobian(q), num_sh, atol=1e-8)


@pytest.mark.parametrize("model", MODELS)
def test_equations_of_motion_follow_from_the_lagrangian(model):
    """tau = M ddq + bias must equal d/dt dL/ddq - dL/dq, checked with finite differences of L."""
    q, dq, tau = random_states(model, 3)
    ddq = model.forward_dynamics(q, dq, tau)

    def kinetic(q, dq):
        return 0.5 * np.einsum("...i,...ij,...j->...", dq, model.mass_matrix(q), dq)

    def potential(q):
        return model.gravity * np.einsum("i,...i->...", model.masses, model.mass_positions(q)[..., 1])

    eps = 1e-5
    for n in range(3):
        lhs = np.zeros(4)
        for k, e in enumerate(np.eye(4)):
            # d/dt (dT/ddq_k) along (q, dq, ddq), with dT/ddq_k = (M dq)_k
            p = lambda t, k=k, n=n: (model.mass_matrix(q[n] + t * dq[n]) @ (dq[n] + t * ddq[n]))[k]  # noqa: E731
            dpdt = (p(eps) - p(-eps)) / (2 * eps)
            dtdq = (kinetic(q[n] + eps * e, dq[n]) - kinetic(q[n] - eps * e, dq[n])) / (2 * eps)
            dvdq = (potential(q[n] + eps * e) - potential(q[n] - eps * e)) / (2 * eps)
            lhs[k] = dpdt - dtdq + dvdq
        np.testing.assert_allclose(lhs, tau[n], rtol=1e-6, atol=1e-4)


@pytest.mark.parametrize("model", MODELS)
def test_energy_is_conserved_under_zero_torque(model):
    x = np.concatenate([model.upright_q + np.array([0.2, -0.3, 0.25, 0.4]), [0.5, -1.0, 0.8, 0.3]])
    e0 = model.energy(x[:4], x[4:])
    for _ in range(300):  # 0.3 s of free motion, falling and folding
        x = model.rk4_step(x, np.zeros(4), 1e-3)
    assert abs(model.energy(x[:4], x[4:]) - e0) <= 1e-8 * abs(e0) + 1e-8
    assert np.linalg.norm(x[4:]) > 1.0  # it really moved


def test_energy_changes_by_the_work_of_the_torque():
    model = FourLinkModel()
    x = np.concatenate([model.upright_q + 0.1, [0.3, -0.2, 0.1, 0.4]])
    tau = np.array([40.0, -30.0, 20.0, 10.0])  # constant torque: work = tau . (q_T - q_0)
    e0, q0 = model.energy(x[:4], x[4:]), x[:4].copy()
    for _ in range(300):
        x = model.rk4_step(x, tau, 1e-3)
    work = tau @ (x[:4] - q0)
    assert abs(model.energy(x[:4], x[4:]) - e0 - work) < 1e-7 * abs(e0)


@pytest.mark.parametrize("lean", [0.0, 0.15, -0.1])
def test_gravity_compensating_torque_holds_any_posture(lean):
    model = FourLinkModel()
    q0 = model.upright_q + np.array([lean, -lean, 0.5 * lean, 0.3])
    x = np.concatenate([q0, np.zeros(4)])
    tau = model.gravity_torque(q0)
    for _ in range(100):  # 1 s
        x = model.rk4_step(x, tau, 0.01)
    np.testing.assert_allclose(x, np.concatenate([q0, np.zeros(4)]), atol=1e-9)


def test_zero_torque_away_from_upright_falls():
    model = FourLinkModel()
    x = np.concatenate([model.upright_q + np.array([0.05, 0, 0, 0]), np.zeros(4)])
    for _ in range(50):
        x = model.rk4_step(x, np.zeros(4), 0.01)
    assert not model.joints_in_range(x[:4]) or abs(x[0] - np.pi / 2) > 0.1


@pytest.mark.parametrize("model", MODELS)
def test_impulse_map_changes_momentum_by_jacobian_transpose_impulse(model):
    q, dq, _ = random_states(model, 8)
    p = RNG.normal(0.0, 10.0, (8, 2))
    dq_plus = model.apply_impulse(q, dq, p)
    momentum = lambda v: np.einsum("nij,nj->ni", model.mass_matrix(q), v)  # noqa: E731
    jump = momentum(dq_plus) - momentum(dq)
    np.testing.assert_allclose(jump, np.einsum("nxi,nx->ni", model.shoulder_jacobian(q), p), atol=1e-10)
    # The shoulder does not move with the arm angle, so the arm's momentum is conserved.
    np.testing.assert_allclose(jump[:, 3], 0.0, atol=1e-10)
    # Angular momentum about the ankle changes by the moment of the impulse.
    sh = model.joint_positions(q)[:, 3, :]
    np.testing.assert_allclose(jump[:, 0], sh[:, 0] * p[:, 1] - sh[:, 1] * p[:, 0], atol=1e-10)


def test_impulse_equals_the_limit_of_a_short_force():
    model = FourLinkModel()
    x0 = model.upright_state
    force, duration = 2000.0, 1e-4  # 0.2 N*s
    x = x0.copy()
    for _ in range(10):
        x = model.rk4_step(x, np.zeros(4), duration / 10, push_force=force)
    dq_imp = model.apply_impulse(x0[:4], x0[4:], [force * duration, 0.0])
    np.testing.assert_allclose(x[4:], dq_imp, atol=1e-3 * np.abs(dq_imp).max())


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("with_force", [False, True])
def test_forward_dynamics_derivatives_match_central_differences(model, with_force):
    q, dq, tau = random_states(model, 6)
    force = RNG.normal(0.0, 30.0, (6, 2)) if with_force else None
    ddq, d_q, d_dq, d_tau = model.forward_dynamics_derivatives(q, dq, tau, force)
    np.testing.assert_allclose(ddq, model.forward_dynamics(q, dq, tau, force), rtol=1e-12, atol=1e-10)
    f = lambda q, dq, tau: model.forward_dynamics(q, dq, tau, force)  # noqa: E731
    for analytic, arg in ((d_q, 0), (d_dq, 1), (d_tau, 2)):
        eps = 1e-6 if arg < 2 else 1e-3
        cols = []
        for e in np.eye(4):
            plus, minus = [q, dq, tau], [q, dq, tau]
            plus[arg] = plus[arg] + eps * e
            minus[arg] = minus[arg] - eps * e
            cols.append((f(*plus) - f(*minus)) / (2 * eps))
        numeric = np.stack(cols, axis=-1)
        scale = np.abs(numeric).max()
        assert np.abs(analytic - numeric).max() <= 1e-6 * scale


def test_component_fast_path_equals_matrix_forward_dynamics():
    model = MODELS[2]
    q, dq, tau = random_states(model, 32)
    fx = RNG.normal(0.0, 50.0, 32)
    ref = model.forward_dynamics(q, dq, tau, np.stack([fx, np.zeros(32)], axis=-1))
    comps = model._accelerations(tuple(q.T), tuple(dq.T), tuple(tau.T), fx, np)
    np.testing.assert_allclose(np.stack(comps[:4], axis=-1), ref, rtol=1e-11, atol=1e-9)
    one = model._accelerations(q[0].tolist(), dq[0].tolist(), tau[0].tolist(), float(fx[0]), math)
    assert all(isinstance(v, float) for v in one)
    np.testing.assert_allclose(one, ref[0], rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("model", MODELS)
def test_zmp_is_ankle_torque_over_vertical_reaction(model):
    q, dq, tau = random_states(model, 10, spread=0.1, speed=0.5)
    ddq = model.forward_dynamics(q, dq, tau)
    zmp = model.zmp(q, dq, ddq)
    acc = model.mass_accelerations(q, dq, ddq)
    vertical = model.gravity * model.total_mass + acc[..., 1] @ model.masses
    np.testing.assert_allclose(zmp, tau[:, 0] / vertical, rtol=1e-10)
    # the RK4 step reports the same ZMP for its start state
    _, zmp_fast = model.rk4_components(tuple(np.concatenate([q, dq], 1).T), tuple(tau.T), 0.01, None, np)
    np.testing.assert_allclose(zmp_fast, zmp, rtol=1e-10)


def test_static_zmp_is_the_centre_of_mass_projection():
    model = FourLinkModel()
    q = model.upright_q + np.array([0.1, -0.05, 0.2, 0.1])
    zmp = model.zmp(q, np.zeros(4), np.zeros(4))
    assert zmp == pytest.approx(model.center_of_mass(q)[0], abs=1e-12)
    assert model.com_components(q.tolist()) == pytest.approx(tuple(model.center_of_mass(q)))


def test_zmp_with_an_external_force_balances_the_push():
    """Held still by G(q) + a torque that cancels a push, the ZMP moves by the push's moment."""
    model = FourLinkModel()
    q = model.upright_q
    f = np.array([20.0, 0.0])
    zmp = model.zmp(q, np.zeros(4), np.zeros(4), external_force=f)
    shoulder_height = model.lengths[:3].sum()
    assert zmp == pytest.approx(f[0] * shoulder_height / (model.total_mass * model.gravity))


def test_everything_vectorises_over_leading_batch_dimensions():
    model = FourLinkModel()
    q, dq, tau = (a.reshape(2, 3, 4) for a in random_states(model, 6))
    for fn, args in [
        (model.mass_matrix, (q,)),
        (model.bias, (q, dq)),
        (model.forward_dynamics, (q, dq, tau)),
        (model.shoulder_jacobian, (q,)),
        (model.center_of_mass, (q,)),
        (model.energy, (q, dq)),
        (model.joint_positions, (q,)),
    ]:
        batched = fn(*args)
        single = fn(*(a[1, 2] for a in args))
        np.testing.assert_allclose(batched[1, 2], single, rtol=1e-13, atol=1e-13)
    assert model.forward_dynamics_derivatives(q, dq, tau)[1].shape == (2, 3, 4, 4)
    assert model.rk4_step(np.concatenate([q, dq], -1), tau, 0.01).shape == (2, 3, 8)


def test_table_one_defaults_and_upright_state():
    model = FourLinkModel()
    np.testing.assert_array_equal(model.masses, [17.5, 17.5, 26.25, 8.75])
    np.testing.assert_array_equal(model.lengths, [0.5, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(model.torque_limit, [500.0] * 4)
    np.testing.assert_allclose(model.upright_state, [np.pi / 2, 0, 0, np.pi, 0, 0, 0, 0])
    # upright: centre of mass over the ankle, no torque needed
    assert model.center_of_mass(model.upright_q)[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(model.gravity_torque(model.upright_q), 0.0, atol=1e-12)
    assert model.joints_in_range(model.upright_q)


def test_model_pickles():
    model = FourLinkModel(masses=(1, 2, 3, 4))
    clone = pickle.loads(pickle.dumps(model))
    q = [1.0, 0.1, 0.2, 3.0]
    assert clone._accelerations(q, [0.0] * 4, [0.0] * 4, None, math) == model._accelerations(
        q, [0.0] * 4, [0.0] * 4, None, math
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"masses": (17.5, -1.0, 26.25, 8.75)}, "masses must be positive"),
        ({"masses": (1.0, 2.0, 3.0)}, "masses must be a scalar or have 4 entries"),
        ({"lengths": (0.5, 0.5, 0.0, 1.0)}, "lengths must be positive"),
        ({"com_fractions": 1.5}, "com_fractions must lie in"),
        ({"gravity": float("nan")}, "gravity must be finite"),
        ({"torque_limit": 0.0}, "torque_limit must be positive"),
        ({"joint_ranges": [[0, 1]] * 3}, "joint_ranges must be a finite"),
        ({"joint_ranges": [[1, 0]] * 4}, "low < high"),
        ({"foot_heel": -0.1}, "foot_heel must be finite"),
        ({"foot_heel": 0.0, "foot_toe": 0.0}, "positive length"),
        ({"masses": (1.0, np.inf, 1.0, 1.0)}, "must be finite"),
    ],
)
def test_bad_parameters_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FourLinkModel(**kwargs)


def test_wrong_shapes_raise_value_error():
    model = FourLinkModel()
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 4\)"):
        model.mass_matrix(np.zeros(3))
    with pytest.raises(ValueError, match="tau must have shape"):
        model.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(5))
    with pytest.raises(ValueError, match="external_force must have shape"):
        model.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), external_force=np.zeros(3))
