"""Physics of PlanarChain and FourLinkModel: tests that fail when an equation is wrong."""

import pickle

import numpy as np
import pytest

from posture_gym.model import FourLinkModel, PlanarChain
from tests.reference.chain import ReferenceChain
from tests.reference.mujoco_chain import MujocoChain

RNG = np.random.default_rng(12345)


def random_chain(n, seed):
    rng = np.random.default_rng(seed)
    return PlanarChain(
        masses=rng.uniform(1.0, 30.0, n),
        lengths=rng.uniform(0.2, 1.0, n),
        com_fractions=rng.uniform(0.2, 1.0, n),
        push_link=int(rng.integers(0, n)),
        torque_limits=rng.uniform(100.0, 500.0, n),
    )


def random_states(model, count, spread=0.4, speed=1.5, seed=7):
    rng = np.random.default_rng(seed)
    q = model.upright_q + rng.normal(0.0, spread, (count, model.n))
    dq = rng.normal(0.0, speed, (count, model.n))
    tau = rng.normal(0.0, 150.0, (count, model.n))
    return q, dq, tau


FOUR_LINK = [
    FourLinkModel(),
    FourLinkModel(com_fractions=0.5),
    FourLinkModel(
        masses=(3.0, 5.0, 40.0, 2.0), lengths=(0.4, 0.45, 0.6, 0.7), com_fractions=(0.3, 0.6, 0.5, 0.9)
    ),
]
CHAINS = [random_chain(n, seed=n) for n in (2, 3, 5, 6)]
MODELS = FOUR_LINK + CHAINS
IDS = [f"{type(m).__name__}{m.n}-{k}" for k, m in enumerate(MODELS)]


# ---------------------------------------------------------------- against MuJoCo
@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_mass_matrix_and_bias_equal_an_independent_mujoco_chain(model):
    twin = MujocoChain(model)
    q, dq, tau = random_states(model, 6)
    for k in range(len(q)):
        np.testing.assert_allclose(model.mass_matrix(q[k]), twin.mass_matrix(q[k]), rtol=0, atol=1e-8)
        np.testing.assert_allclose(model.bias(q[k], dq[k]), twin.bias(q[k], dq[k]), rtol=0, atol=1e-8)


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_forward_dynamics_with_a_push_equals_mujoco(model):
    twin = MujocoChain(model)
    q, dq, tau = random_states(model, 4, spread=0.2)
    force = RNG.normal(0.0, 40.0, (4, 2))
    ours = model.forward_dynamics(q, dq, tau, force)
    for k in range(4):
        ref = twin.forward_dynamics(q[k], dq[k], tau[k], force[k])
        np.testing.assert_allclose(ours[k], ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())


# -------------------------------------------------------- against the numpy reference
@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_compiled_kernels_equal_the_numpy_reference(model):
    ref = ReferenceChain(model)
    q, dq, tau = random_states(model, 16)
    f = RNG.normal(0.0, 30.0, (16, 2))

    def close(ours, theirs):
        theirs = np.asarray(theirs)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12 * max(1.0, np.abs(theirs).max()))

    close(model.mass_matrix(q), ref.mass_matrix(q))
    close(model.bias(q, dq), ref.bias(q, dq))
    close(model.forward_dynamics(q, dq, tau, f), ref.forward_dynamics(q, dq, tau, f))
    for ours, theirs in zip(
        model.forward_dynamics_derivatives(q, dq, tau, f), ref.derivatives(q, dq, tau, f), strict=True
    ):
        close(ours, theirs)
    close(model.apply_impulse(q, dq, f), ref.impulse(q, dq, f))
    ddq = ref.forward_dynamics(q, dq, tau, f)
    close(model.zmp(q, dq, ddq, f), ref.zmp(q, dq, ddq, f))
    close(model.energy(q, dq), ref.energy(q, dq))
    close(model.com(q), ref.com(q))
    close(model.joint_positions(q), ref.joint_positions(q))
    close(model.mass_positions(q), ref.mass_positions(q))
    close(model.push_jacobian(q), ref.push_jacobian(q))
    x = np.concatenate([q, dq], -1)
    close(model.rk4_step(x, tau, 0.01, external_force=f), ref.rk4(x, tau, 0.01, f))
    close(model.inverse_dynamics(q, dq, ddq, f), tau)


# ------------------------------------------------------------------- mechanics
@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_mass_matrix_equals_point_mass_jacobian_assembly(model):
    q, _, _ = random_states(model, 16)
    jac = ReferenceChain(model).point_jacobians(q)  # (B, n masses, 2, n)
    assembled = np.einsum("i,bixk,bixl->bkl", model.masses, jac, jac)
    np.testing.assert_allclose(model.mass_matrix(q), assembled, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_push_jacobian_matches_finite_differences_of_the_push_point(model):
    q, _, _ = random_states(model, 4)
    eps = 1e-6
    num = np.stack(
        [
            (model.push_point(q + eps * e) - model.push_point(q - eps * e)) / (2 * eps)
            for e in np.eye(model.n)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(model.push_jacobian(q), num, atol=1e-8)
    # the push point is the distal end of the pushed link
    np.testing.assert_allclose(model.push_point(q), model.joint_positions(q)[:, model.push_link + 1])


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_equations_of_motion_follow_from_the_lagrangian(model):
    """tau = M ddq + bias must equal d/dt dL/ddq - dL/dq, checked with finite differences of L."""
    q, dq, tau = random_states(model, 3)
    ddq = model.forward_dynamics(q, dq, tau)

    def kinetic(q, dq):
        return 0.5 * np.einsum("...i,...ij,...j->...", dq, model.mass_matrix(q), dq)

    def potential(q):
        return model.gravity * np.einsum("i,...i->...", model.masses, model.mass_positions(q)[..., 1])

    eps = 1e-5
    for b in range(3):
        lhs = np.zeros(model.n)
        for k, e in enumerate(np.eye(model.n)):
            # d/dt (dT/ddq_k) along (q, dq, ddq), with dT/ddq_k = (M dq)_k
            p = lambda t, k=k, b=b: (model.mass_matrix(q[b] + t * dq[b]) @ (dq[b] + t * ddq[b]))[k]  # noqa: E731
            dpdt = (p(eps) - p(-eps)) / (2 * eps)
            dtdq = (kinetic(q[b] + eps * e, dq[b]) - kinetic(q[b] - eps * e, dq[b])) / (2 * eps)
            dvdq = (potential(q[b] + eps * e) - potential(q[b] - eps * e)) / (2 * eps)
            lhs[k] = dpdt - dtdq + dvdq
        np.testing.assert_allclose(lhs, tau[b], rtol=1e-6, atol=1e-4)


FIVE_LINK = PlanarChain(
    masses=(17.5, 17.5, 13.125, 13.125, 8.75),
    lengths=(0.5, 0.5, 0.5, 0.5, 1.0),
    upright_q=(np.pi / 2, 0.0, 0.0, 0.0, np.pi),
    push_link=3,
)
"""The paper's robot with its torso split in two (the "add a link" example of docs/environment.md)."""


def test_energy_is_conserved_by_zero_torque_rk4_on_a_five_link_chain():
    chain = FIVE_LINK
    x = np.concatenate([chain.upright_q + np.array([0.2, -0.3, 0.25, 0.4, -0.1]), [0.5, -1.0, 0.8, 0.3, 0.2]])
    e0 = chain.energy(x[:5], x[5:])
    speeds = []
    for _ in range(10_000):  # 10 s at 1 ms: falling, folding and swinging through the floor
        x = chain.rk4_step(x, np.zeros(5), 1e-3)
        speeds.append(np.abs(x[5:]).max())
    assert abs(chain.energy(x[:5], x[5:]) - e0) <= 1e-6 * abs(e0)
    assert max(speeds) > 20.0  # it really moved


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
@pytest.mark.parametrize(
    "model",
    [FOUR_LINK[0], PlanarChain(masses=(30.0, 20.0, 10.0), lengths=(0.5, 0.5, 0.5))],
    ids=["four", "three"],
)
def test_gravity_compensating_torque_holds_any_posture(lean, model):
    q0 = model.upright_q + lean * np.linspace(1.0, -0.5, model.n)
    x = np.concatenate([q0, np.zeros(model.n)])
    tau = model.gravity_torque(q0)
    for _ in range(100):  # 1 s
        x = model.rk4_step(x, tau, 0.01)
    np.testing.assert_allclose(x, np.concatenate([q0, np.zeros(model.n)]), atol=1e-9)


def test_zero_torque_away_from_upright_falls():
    model = FourLinkModel()
    x = np.concatenate([model.upright_q + np.array([0.05, 0, 0, 0]), np.zeros(4)])
    for _ in range(50):
        x = model.rk4_step(x, np.zeros(4), 0.01)
    assert not model.joints_in_range(x[:4]) or abs(x[0] - np.pi / 2) > 0.1


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_impulse_map_changes_momentum_by_jacobian_transpose_impulse(model):
    q, dq, _ = random_states(model, 8)
    p = RNG.normal(0.0, 10.0, (8, 2))
    dq_plus = model.apply_impulse(q, dq, p)
    momentum = lambda v: np.einsum("bij,bj->bi", model.mass_matrix(q), v)  # noqa: E731
    jump = momentum(dq_plus) - momentum(dq)
    np.testing.assert_allclose(jump, np.einsum("bxi,bx->bi", model.push_jacobian(q), p), atol=1e-10)
    # links past the push point do not move it, so their momentum is conserved
    np.testing.assert_allclose(jump[:, model.push_link + 1 :], 0.0, atol=1e-10)
    # angular momentum about the ankle changes by the moment of the impulse
    sh = model.push_point(q)
    np.testing.assert_allclose(jump[:, 0], sh[:, 0] * p[:, 1] - sh[:, 1] * p[:, 0], atol=1e-10)


def test_impulse_equals_the_limit_of_a_short_force():
    model = FourLinkModel()
    x0 = model.upright_state
    force, duration = 2000.0, 1e-4  # 0.2 N*s
    x = x0.copy()
    for _ in range(10):
        x = model.rk4_step(x, np.zeros(4), duration / 10, external_force=(force, 0.0))
    dq_imp = model.apply_impulse(x0[:4], x0[4:], [force * duration, 0.0])
    np.testing.assert_allclose(x[4:], dq_imp, atol=1e-3 * np.abs(dq_imp).max())


@pytest.mark.parametrize("model", MODELS, ids=IDS)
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
        for e in np.eye(model.n):
            plus, minus = [q, dq, tau], [q, dq, tau]
            plus[arg] = plus[arg] + eps * e
            minus[arg] = minus[arg] - eps * e
            cols.append((f(*plus) - f(*minus)) / (2 * eps))
        numeric = np.stack(cols, axis=-1)
        scale = np.abs(numeric).max()
        assert np.abs(analytic - numeric).max() <= 1e-6 * scale


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_zmp_is_ankle_torque_over_vertical_reaction(model):
    q, dq, tau = random_states(model, 10, spread=0.1, speed=0.5)
    ddq = model.forward_dynamics(q, dq, tau)
    acc = ReferenceChain(model).mass_accelerations(q, dq, ddq)
    vertical = model.gravity * model.total_mass + acc[..., 1] @ model.masses
    np.testing.assert_allclose(model.zmp(q, dq, ddq), tau[:, 0] / vertical, rtol=1e-10)
    np.testing.assert_allclose(model.torque_zmp(q, dq, tau), tau[:, 0] / vertical, rtol=1e-10)


def test_static_zmp_is_the_centre_of_mass_projection():
    model = FourLinkModel()
    q = model.upright_q + np.array([0.1, -0.05, 0.2, 0.1])
    zmp = model.zmp(q, np.zeros(4), np.zeros(4))
    assert zmp == pytest.approx(model.com(q)[0], abs=1e-12)
    np.testing.assert_array_equal(model.center_of_mass(q), model.com(q))


def test_zmp_with_an_external_force_balances_the_push():
    """Held still by G(q) + a torque that cancels a push, the ZMP moves by the push's moment."""
    model = FourLinkModel()
    q = model.upright_q
    f = np.array([20.0, 0.0])
    zmp = model.zmp(q, np.zeros(4), np.zeros(4), external_force=f)
    shoulder_height = model.lengths[:3].sum()
    assert zmp == pytest.approx(f[0] * shoulder_height / (model.total_mass * model.gravity))


def test_everything_vectorises_over_leading_batch_dimensions():
    model = CHAINS[2]
    q, dq, tau = (a.reshape(2, 3, model.n) for a in random_states(model, 6))
    for fn, args in [
        (model.mass_matrix, (q,)),
        (model.bias, (q, dq)),
        (model.forward_dynamics, (q, dq, tau)),
        (model.push_jacobian, (q,)),
        (model.com, (q,)),
        (model.energy, (q, dq)),
        (model.joint_positions, (q,)),
        (model.apply_impulse, (q, dq, np.ones(2))),
    ]:
        batched = fn(*args)
        single = fn(*(a[1, 2] if a.ndim == 3 else a for a in args))
        np.testing.assert_array_equal(batched[1, 2], single)
    assert model.forward_dynamics_derivatives(q, dq, tau)[1].shape == (2, 3, 5, 5)
    x = np.concatenate([q, dq], -1)
    assert model.rk4_step(x, tau, 0.01).shape == (2, 3, 10)
    assert model.euler_step(x[0, 0], tau[0, 0], 0.01).shape == (10,)
    # a torque broadcast over the batch
    np.testing.assert_array_equal(
        model.rk4_step(x, tau[0, 0], 0.01)[1, 2], model.rk4_step(x[1, 2], tau[0, 0], 0.01)
    )


def test_parallel_and_serial_kernels_agree_bit_for_bit(threads):
    model = FourLinkModel()
    q, dq, tau = random_states(model, 1000)
    x = np.concatenate([q, dq], -1)
    big = model.rk4_step(x, tau, 0.01, substeps=2)  # parallel build (>= 256 robots)
    small = np.concatenate(
        [model.rk4_step(x[i : i + 100], tau[i : i + 100], 0.01, substeps=2) for i in range(0, 1000, 100)]
    )
    np.testing.assert_array_equal(big, small)


def test_table_one_defaults_and_upright_state():
    model = FourLinkModel()
    np.testing.assert_array_equal(model.masses, [17.5, 17.5, 26.25, 8.75])
    np.testing.assert_array_equal(model.lengths, [0.5, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(model.torque_limits, [500.0] * 4)
    np.testing.assert_array_equal(model.torque_limit, model.torque_limits)
    np.testing.assert_allclose(model.upright_state, [np.pi / 2, 0, 0, np.pi, 0, 0, 0, 0])
    assert model.push_link == 2 and model.n == 4 and model.state_dim == 8
    # upright: centre of mass over the ankle, no torque needed
    assert model.com(model.upright_q)[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(model.gravity_torque(model.upright_q), 0.0, atol=1e-12)
    assert model.joints_in_range(model.upright_q)
    # the shoulder is the push point
    np.testing.assert_allclose(model.push_point(model.upright_q), [0.0, 2.0], atol=1e-15)
    np.testing.assert_array_equal(
        model.shoulder_jacobian(model.upright_q), model.push_jacobian(model.upright_q)
    )


def test_a_generic_chain_stands_straight_up_by_default():
    chain = PlanarChain(masses=(10.0, 20.0, 5.0), lengths=0.5)
    np.testing.assert_allclose(chain.upright_q, [np.pi / 2, 0, 0])
    np.testing.assert_array_equal(chain.com_fractions, 1.0)
    assert chain.push_link == 2
    np.testing.assert_allclose(chain.joint_positions(chain.upright_q)[-1], [0.0, 1.5], atol=1e-15)
    assert chain.joints_in_range(chain.upright_q)


@pytest.mark.parametrize("model", [FOUR_LINK[1], CHAINS[2]], ids=["four", "five"])
def test_to_dict_round_trips_and_pickles(model):
    import json

    record = json.loads(json.dumps(model.to_dict()))
    clone = PlanarChain.from_dict(record)
    assert type(clone) is type(model)
    assert clone.to_dict() == model.to_dict()
    q, dq, tau = random_states(model, 4)
    np.testing.assert_array_equal(clone.forward_dynamics(q, dq, tau), model.forward_dynamics(q, dq, tau))
    unpickled = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(unpickled.forward_dynamics(q, dq, tau), model.forward_dynamics(q, dq, tau))
    assert repr(model).startswith(type(model).__name__ + "(masses=")


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ({"masses": [1.0]}, "lacks"),
        ({"masses": [1.0], "lengths": [1.0], "colour": "red"}, "unknown robot parameter"),
        ({"class": "Humanoid", "masses": [1.0], "lengths": [1.0]}, "unknown robot class"),
        ({**FourLinkModel().to_dict(), "masses": {"a": 1}}, "masses must be real numbers"),
        ({**FourLinkModel().to_dict(), "push_link": "2"}, "push_link"),
        ("FourLinkModel()", "must be a dict"),
    ],
)
def test_from_dict_refuses_bad_records(record, message):
    with pytest.raises(ValueError, match=message):
        PlanarChain.from_dict(record)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"masses": (17.5, -1.0, 26.25, 8.75)}, "masses must be positive"),
        ({"masses": (1.0, 2.0, 3.0)}, "masses must be a scalar or have 4 entries"),
        ({"lengths": (0.5, 0.5, 0.0, 1.0)}, "lengths must be positive"),
        ({"com_fractions": 1.5}, "com_fractions must lie in"),
        ({"gravity": float("nan")}, "gravity must be finite"),
        ({"gravity": 0.0}, "gravity must be finite and > 0"),
        ({"torque_limit": 0.0}, "torque_limits must be positive"),
        ({"torque_limits": 100.0, "torque_limit": 100.0}, "not both"),
        ({"joint_ranges": [[0, 1]] * 3}, "joint_ranges must be a finite"),
        ({"joint_ranges": [[1, 0]] * 4}, "low < high"),
        ({"foot_heel": -0.1}, "foot_heel must be a finite number >= 0"),
        ({"foot_heel": 0.0, "foot_toe": 0.0}, "positive length"),
        ({"masses": (1.0, np.inf, 1.0, 1.0)}, "must be finite"),
    ],
)
def test_bad_parameters_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FourLinkModel(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"masses": [], "lengths": 1.0}, "at least one mass"),
        ({"masses": [[1.0, 2.0]], "lengths": 1.0}, "1-d sequence"),
        ({"masses": (1.0, 2.0), "lengths": (1.0, 2.0, 3.0)}, "lengths must be a scalar or have 2"),
        (
            {"masses": (1.0, 2.0), "lengths": 1.0, "push_link": 2},
            r"push_link must be an integer >= 0 and <= 1",
        ),
        ({"masses": (1.0, 2.0), "lengths": 1.0, "push_link": 0.5}, "push_link"),
        ({"masses": (1.0, 2.0), "lengths": 1.0, "upright_q": (1.0,)}, "upright_q"),
    ],
)
def test_bad_chain_parameters_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PlanarChain(**kwargs)


def test_wrong_shapes_raise_value_error():
    model = FourLinkModel()
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 4\)"):
        model.mass_matrix(np.zeros(3))
    with pytest.raises(ValueError, match="tau must have shape"):
        model.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(5))
    with pytest.raises(ValueError, match="external_force must have shape"):
        model.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(4), external_force=np.zeros(3))
    with pytest.raises(ValueError, match="x must have shape"):
        model.rk4_step(np.zeros(4), np.zeros(4), 0.01)


def test_a_chain_is_immutable_so_its_compiled_constants_cannot_go_stale():
    chain = FourLinkModel()
    with pytest.raises(ValueError, match="read-only"):
        chain.lengths *= 2
    with pytest.raises(AttributeError, match="immutable"):
        chain.push_link = 0
    with pytest.raises(ValueError, match="read-only"):
        chain.masses[0] = 1000.0
    changed = PlanarChain.from_dict({**chain.to_dict(), "masses": [20.0, 20.0, 30.0, 10.0]})
    assert changed.total_mass == 80.0 and chain.total_mass == 70.0


def test_repr_rebuilds_the_chain():
    from numpy import array  # noqa: F401  (for eval)

    for chain in (FourLinkModel(com_fractions=0.5, push_link=1), FIVE_LINK):
        clone = eval(repr(chain))
        assert type(clone) is type(chain) and clone.to_dict() == chain.to_dict()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"upright_q": (5.0, 0.0), "joint_ranges": [[0, 3], [-1, 1]]}, "must lie inside joint_ranges"),
        ({"gravity": True}, "gravity must be real numbers"),
        ({"gravity": "9.81"}, "gravity must be real numbers"),
        ({"masses": ["1", "2"]}, "masses must be real numbers"),
        ({"masses": [True, True]}, "masses must be real numbers"),
        ({"com_fractions": 1e-200}, "numerically singular"),
    ],
)
def test_chains_that_cannot_work_are_refused(kwargs, message):
    base = {"masses": (1.0, 1.0), "lengths": 1.0}
    with pytest.raises(ValueError, match=message):
        PlanarChain(**{**base, **kwargs})


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"substeps": 0}, "substeps must be an integer >= 1"),
        ({"substeps": 2.5}, "substeps must be an integer >= 1"),
        ({"dt": -0.01}, r"dt must be a (finite )?number"),
        ({"dt": np.array([0.01])}, r"dt must be a (finite )?number"),
        ({"dt": float("nan")}, r"dt must be a (finite )?number"),
    ],
)
def test_bad_integration_settings_raise_value_error(kwargs, message):
    model = FourLinkModel()
    args = {"dt": 0.01, **kwargs}
    with pytest.raises(ValueError, match=message):
        model.rk4_step(model.upright_state, np.zeros(4), **args)
    if "substeps" not in kwargs:
        with pytest.raises(ValueError, match=message):
            model.euler_step(model.upright_state, np.zeros(4), args["dt"])


def test_positional_arguments_after_the_geometry_are_refused():
    with pytest.raises(TypeError):
        FourLinkModel((1, 1, 1, 1), (1, 1, 1, 1), 1.0, 500.0)  # gravity?  torque limit?  say which
