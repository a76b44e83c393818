"""Contact feasibility: the ground reaction, the ILQR penalty, the measured constraints, and
whether they predict what the MuJoCo twin does."""

import numpy as np
import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.optimize import minimize

from posture_gym.control.cost import Cost, CostDerivatives
from posture_gym.control.feasibility import (
    CONSTRAINTS,
    Feasibility,
    FeasibilityPenalty,
    _lindley_peak,
    contact_impulses,
)
from posture_gym.control.policy import Plan
from posture_gym.model import FourLinkModel
from posture_gym.tuning.problem import FEASIBLE_WEIGHT_UPPER, PostureProblem, weight_bounds
from posture_gym.twin.replay import replay_in_twin

CHAIN = FourLinkModel()


def _states(rng, k):
    q = CHAIN.upright_q + rng.normal(0, 0.2, (k, 4))
    return q, rng.normal(0, 1, (k, 4)), rng.normal(0, 80, (k, 4))


def test_ground_reaction_is_newtons_law_for_the_whole_chain():
    rng = np.random.default_rng(0)
    q, dq, tau = _states(rng, 6)
    R = CHAIN.ground_reaction(q, dq, tau)
    # R_y is the reaction behind the ZMP: tau_1 / R_y
    assert np.allclose(tau[:, 0] / R[:, 1], CHAIN.torque_zmp(q, dq, tau), rtol=1e-12)
    # R = m a_com - m g: a_com by differencing the centre of mass's velocity along the motion
    h, dt = 1e-6, 1e-6
    x = np.c_[q, dq]

    def com_velocity(x):
        return (CHAIN.com(x[:, :4] + h * x[:, 4:]) - CHAIN.com(x[:, :4] - h * x[:, 4:])) / (2 * h)

    a = (com_velocity(CHAIN.rk4_step(x, tau, dt)) - com_velocity(x)) / dt
    expected = CHAIN.total_mass * (a + np.array([0.0, CHAIN.gravity]))
    assert np.allclose(R, expected, rtol=1e-3, atol=0.5)


def test_ground_reaction_derivatives_are_exact():
    rng = np.random.default_rng(1)
    q, dq, tau = _states(rng, 5)
    R, R_q, R_dq, R_tau = CHAIN.ground_reaction_derivatives(q, dq, tau)
    assert np.allclose(R, CHAIN.ground_reaction(q, dq, tau), atol=1e-10)
    h = 1e-6
    for arg, J in ((0, R_q), (1, R_dq), (2, R_tau)):
        for i in range(4):
            plus, minus = [q.copy(), dq.copy(), tau.copy()], [q.copy(), dq.copy(), tau.copy()]
            plus[arg][:, i] += h
            minus[arg][:, i] -= h
            fd = (CHAIN.ground_reaction(*plus) - CHAIN.ground_reaction(*minus)) / (2 * h)
            assert np.allclose(fd, J[..., i], rtol=1e-5, atol=1e-4)


def test_the_penalty_gradient_matches_finite_differences_of_its_value():
    rng = np.random.default_rng(2)
    N = 6
    X = np.tile(np.r_[CHAIN.upright_q, np.zeros(4)], (1, N + 1, 1)) + rng.normal(0, 0.1, (1, N + 1, 8))
    U = rng.normal(0, 200, (1, N, 4))  # large ankle torques: the ZMP constraints are active
    term = FeasibilityPenalty(CHAIN, Feasibility())
    rows = np.arange(1)
    d = Cost([term]).derivatives(X, U, rows)
    assert term.value(X, U, rows)[0] > 0
    h = 1e-6
    for k in (0, 3):
        for i in (0, 2, 5):
            Xp, Xm = X.copy(), X.copy()
            Xp[0, k, i] += h
            Xm[0, k, i] -= h
            fd = (term.value(Xp, U, rows) - term.value(Xm, U, rows))[0] / (2 * h)
            assert fd == pytest.approx(d.lx[0, k, i], rel=1e-4, abs=1e-3)
        Up, Um = U.copy(), U.copy()
        Up[0, k, 0] += h
        Um[0, k, 0] -= h
        fd = (term.value(X, Up, rows) - term.value(X, Um, rows))[0] / (2 * h)
        assert fd == pytest.approx(d.lu[0, k, 0], rel=1e-4, abs=1e-3)
    # a feasible trajectory costs nothing and adds no derivatives
    still = np.tile(np.r_[CHAIN.upright_q, np.zeros(4)], (1, N + 1, 1))
    zero = CostDerivatives.zeros(1, N, 8, 4)
    term.add_derivatives(still, np.zeros((1, N, 4)), rows, zero)
    assert term.value(still, np.zeros((1, N, 4)), rows)[0] == 0 and not zero.lx.any()


def test_the_compiled_penalty_derivatives_equal_the_numpy_reference():
    """The kernel's Gauss-Newton terms against the term's numpy Jacobians (``_jacobians``,
    from :meth:`ground_reaction_derivatives`) summed as the Gauss-Newton formula says, on
    trajectories where some steps violate some constraints and one is not finite."""
    rng = np.random.default_rng(5)
    B, N = 3, 40
    X = np.tile(np.r_[CHAIN.upright_q, np.zeros(4)], (B, N + 1, 1)) + rng.normal(0, 0.1, (B, N + 1, 8))
    U = rng.normal(0, 150, (B, N, 4))
    U[1, 7] = np.nan
    term = FeasibilityPenalty(CHAIN, Feasibility(joint_ranges=False))
    rows = np.arange(B)
    d = CostDerivatives.zeros(B, N, 8, 4)
    term.add_derivatives(X, U, rows, d)
    with np.errstate(all="ignore"):
        g = term._running(X, U)
    hot = np.any(g > 0, axis=-1) & np.all(np.isfinite(g), axis=-1)
    assert 10 < hot.sum() < hot.size and not hot[1, 7]
    b, k = np.nonzero(hot)
    J = term._jacobians(X[b, k], U[b, k])
    active = np.maximum(g[b, k], 0.0)
    Ja = J * (active > 0)[:, None, :]
    w = term.feasibility.weight
    ref = CostDerivatives.zeros(B, N, 8, 4)
    np.add.at(ref.lx, (b, k), w * np.einsum("kdc,kc->kd", J[:, :8], active))
    np.add.at(ref.lu, (b, k), w * np.einsum("kdc,kc->kd", J[:, 8:], active))
    np.add.at(ref.lxx, (b, k), w * np.einsum("kic,kjc->kij", Ja[:, :8], Ja[:, :8]))
    np.add.at(ref.luu, (b, k), w * np.einsum("kic,kjc->kij", Ja[:, 8:], Ja[:, 8:]))
    np.add.at(ref.lux, (b, k), w * np.einsum("kic,kjc->kij", Ja[:, 8:], Ja[:, :8]))
    for name in ("lx", "lu", "lxx", "luu", "lux"):
        ours, theirs = getattr(d, name), getattr(ref, name)
        scale = np.abs(theirs).max()
        assert scale > 0
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12 * scale, err_msg=name)


def test_the_compiled_sum_is_numpys_bit_for_bit():
    """The penalty's compiled reduction sums as ``ndarray.sum`` does (pairwise), so the
    compiled penalty and the numpy one agree to the last bit, not to a tolerance."""
    from posture_gym.kernels.contact import pairwise_sum

    rng = np.random.default_rng(8)
    for n in [*range(0, 300), 1500, 4008, 100_003]:
        a = rng.standard_normal(n + 3) ** 2
        for lo in (0, 3):
            assert pairwise_sum(a, lo, n) == a[lo : lo + n].sum(), (n, lo)


@pytest.mark.parametrize("joint_ranges", [True, False])
def test_the_compiled_penalty_equals_the_numpy_one_bit_for_bit(joint_ranges):
    """On trajectories of every length class of the sum, with joints past their stops, a NaN
    torque and an infinite state (whose penalty is inf), across the threads' shares."""
    rng = np.random.default_rng(6)
    term = FeasibilityPenalty(CHAIN, Feasibility(joint_ranges=joint_ranges))
    for B, N in ((1, 1), (3, 40), (12, 129), (50, 500)):
        X = np.tile(np.r_[CHAIN.upright_q, np.zeros(4)], (B, N + 1, 1)) + rng.normal(0, 0.6, (B, N + 1, 8))
        U = rng.normal(0, 150, (B, N, 4))
        if B > 2:
            U[1, N // 2] = np.nan
            X[2, 0, 1] = np.inf
        ours, numpy = term.value(X, U, np.arange(B)), term.reference_value(X, U)
        np.testing.assert_array_equal(ours, numpy)
        assert np.all(ours > 0) and (B < 3 or np.isinf(ours[[1, 2]]).all())


def test_the_compiled_penalty_refuses_trajectories_of_the_wrong_shape():
    """The kernels check no bounds: a shape that does not fit is a ValueError, not a read
    past an array's end."""
    term = FeasibilityPenalty(CHAIN, Feasibility())
    X, U = np.zeros((4, 11, 8)), np.zeros((4, 10, 4))
    d = CostDerivatives.zeros(4, 10, 8, 4)
    for bad_X, bad_U in ((X, U[:2]), (X, np.zeros((4, 20, 4))), (X[..., :6], U), (X, U[0]), (X[0], U[0])):
        with pytest.raises(ValueError, match=r"states \(B, N\+1, 8\) and torques \(B, N, 4\)"):
            term.value(bad_X, bad_U, np.arange(4))
        with pytest.raises(ValueError, match="states"):
            term.add_derivatives(bad_X, bad_U, np.arange(4), d)
    assert term.value(X[:0], U[:0], np.arange(0)).shape == (0,)


def test_the_compiled_joint_range_derivatives_equal_the_exact_ones():
    """On top of the contact terms: ``w (q - high)+ - w (low - q)+`` and ``w`` on the diagonal
    where a joint is past a stop, at every state; a non-finite excursion adds nothing."""
    rng = np.random.default_rng(7)
    B, N = 9, 30
    X = np.tile(np.r_[CHAIN.upright_q, np.zeros(4)], (B, N + 1, 1)) + rng.normal(0, 0.8, (B, N + 1, 8))
    X[0, 3, 0] = np.nan
    U = rng.normal(0, 150, (B, N, 4))
    d, contact = CostDerivatives.zeros(B, N, 8, 4), CostDerivatives.zeros(B, N, 8, 4)
    FeasibilityPenalty(CHAIN, Feasibility()).add_derivatives(X, U, np.arange(B), d)
    FeasibilityPenalty(CHAIN, Feasibility(joint_ranges=False)).add_derivatives(X, U, np.arange(B), contact)
    w, (low, high) = Feasibility().weight, CHAIN.joint_ranges.T
    q = X[..., :4]
    with np.errstate(invalid="ignore"):
        below, above = np.nan_to_num(np.maximum(low - q, 0.0)), np.nan_to_num(np.maximum(q - high, 0.0))
    assert (below > 0).any() and (above > 0).any() and contact.lx.any()
    np.testing.assert_array_equal(d.lx[..., :4], contact.lx[..., :4] + w * (above - below))
    diagonal = np.diagonal(contact.lxx, axis1=-2, axis2=-1)[..., :4] + w * ((below > 0) | (above > 0))
    np.testing.assert_array_equal(np.diagonal(d.lxx, axis1=-2, axis2=-1)[..., :4], diagonal)
    np.testing.assert_array_equal(d.lx[..., 4:], contact.lx[..., 4:])
    np.testing.assert_array_equal(d.lu, contact.lu)


def test_impulses_accumulate_while_the_excess_lasts_and_are_worked_off_by_slack():
    assert _lindley_peak(np.array([[1.0, -0.5, 1.0, -3.0, 0.5]]))[0] == pytest.approx(1.5)
    assert _lindley_peak(np.array([[-1.0, -2.0]]))[0] == 0.0
    # one step of a 500 N m ankle torque weighs a twentieth of twenty such steps
    x = np.tile(np.r_[CHAIN.upright_q, np.zeros(4)], (2, 21, 1))
    u = np.zeros((2, 20, 4))
    u[0, 0, 0] = 500.0
    u[1, :, 0] = 500.0
    tip, slide = contact_impulses(CHAIN, x, u, 0.01)
    weight = CHAIN.total_mass * CHAIN.gravity
    assert tip[0] == pytest.approx((500.0 - CHAIN.foot_toe * weight) / weight * 0.01, rel=1e-9)
    assert tip[1] == pytest.approx(20 * tip[0], rel=1e-9)


def test_bad_feasibility_settings_are_refused():
    for kwargs, match in (
        ({"zmp_margin": -0.1}, "zmp_margin"),
        ({"friction": 0}, "friction"),
        ({"weight": float("nan")}, "weight"),
        ({"joint_ranges": "yes"}, "joint_ranges"),
    ):
        with pytest.raises(ValueError, match=match):
            Feasibility(**kwargs)
    with pytest.raises(ValueError, match="leaves no foot"):
        PostureProblem(feasibility={"zmp_margin": 0.15})
    with pytest.raises(ValueError, match="unknown feasibility"):
        PostureProblem(feasibility={"margin": 0.01})
    with pytest.raises(ValueError, match="weight_upper"):
        PostureProblem(weight_upper=(3000, 5))
    with pytest.raises(ValueError, match="weight_upper"):
        PostureProblem(weight_upper=(3000, 5, -1))
    with pytest.raises(ValueError, match="simulator"):
        PostureProblem(simulator="webots")


@pytest.fixture(scope="module")
def both_kinds():
    """8 controllers within the paper's bounds (3 ILQR iterations) and 8 of the feasible
    experiment (contact penalty, torque weights to 1e-2, converged), replayed in the model
    and in the twin."""
    rng = np.random.default_rng(4)
    paper = PostureProblem(record_history=False)
    feasible = PostureProblem(
        feasibility=True, weight_upper=FEASIBLE_WEIGHT_UPPER, max_iter=20, tol=1e-6, record_history=False
    )
    out = []
    for problem in (paper, feasible):
        W = rng.uniform(problem.xl, problem.xu, (8, 12))
        obj, res, traj = problem.simulate(W)
        G = feasible.constraints(traj)  # the same measure for both kinds
        plan = Plan.from_result(res, problem.ilqr.limits, problem.loop)
        trial = replay_in_twin(problem.model, plan, problem.push, problem.horizon, problem.dt)
        out.append((obj, G, trial))
    return out


def test_the_constraints_predict_the_twins_outcome_and_the_peak_zmp_excursion_does_not(both_kinds):
    predicted = np.concatenate([np.all(G <= 0, axis=1) & ~obj.fell for obj, G, _ in both_kinds])
    stands = np.concatenate([trial.stands for _, _, trial in both_kinds])
    excursion = np.concatenate([obj.zmp_excursion for obj, _, _ in both_kinds])
    agreement = (predicted == stands).mean()
    assert agreement >= 14 / 16
    # the peak ZMP excursion calls (almost) every controller infeasible, standing or not
    by_excursion = (excursion <= 0.0) == stands
    assert agreement > by_excursion.mean()


def test_picks_whose_zmp_leaves_the_foot_tip_it_and_feasible_ones_keep_it_flat(both_kinds):
    (obj_p, G_p, trial_p), (obj_f, G_f, trial_f) = both_kinds
    assert np.all(obj_p.zmp_excursion > 0.1) and not trial_p.stands.any()
    assert set(trial_p.outcome) <= {"foot tips", "foot slips", "falls"}
    ok = np.all(G_f <= 0, axis=1)
    assert ok.sum() >= 6
    assert trial_f.stands[ok].all() and np.all(trial_f.max_tilt_deg[ok] < 2.0)


def test_feasible_problem_gives_pymoo_its_constraints():
    problem = PostureProblem(
        feasibility=True, weight_upper=FEASIBLE_WEIGHT_UPPER, max_iter=20, tol=1e-6, record_history=True
    )
    assert problem.n_ieq_constr == len(CONSTRAINTS) == 3
    assert np.allclose(weight_bounds(4, FEASIBLE_WEIGHT_UPPER)[1], problem.xu)
    res = minimize(problem, NSGA2(pop_size=8), ("n_gen", 2), seed=1)
    G = res.pop.get("G")
    assert G.shape == (8, 3)
    # pymoo reads them as inequality constraints: its violation is the sum of the positive parts
    assert np.allclose(res.pop.get("CV")[:, 0], np.maximum(G, 0).sum(axis=1))
    assert np.all(G <= 0, axis=1).any()
    assert problem.history[0]["G"].shape == (8, 3)
    assert problem.settings["feasibility"]["friction"] == Feasibility().friction
    rebuilt = PostureProblem.from_settings(problem.settings)
    assert rebuilt.feasibility == problem.feasibility and np.array_equal(rebuilt.xu, problem.xu)
    W = res.pop.get("X")[:2]
    assert np.array_equal(rebuilt.simulate(W)[0].F, problem.simulate(W)[0].F)


def test_the_mujoco_simulator_measures_objectives_and_constraints_in_the_twin():
    kwargs = {"feasibility": True, "weight_upper": FEASIBLE_WEIGHT_UPPER, "max_iter": 20, "tol": 1e-6}
    model_side = PostureProblem(record_history=False, **kwargs)
    twin_side = PostureProblem(record_history=False, simulator="mujoco", **kwargs)
    W = np.random.default_rng(5).uniform(model_side.xl, model_side.xu, (3, 12))
    W = np.vstack([W, [2000] * 4 + [2] * 4 + [2e-6] * 4])  # this one tips the foot
    out = {}
    twin_side._evaluate(W, out)
    obj_model, _, _ = model_side.simulate(W)
    assert out["G"].shape == (4, 3) and np.isfinite(out["F"]).all()
    assert out["G"][3, 0] > 0 and out["fell"][3] == 1.0  # tipped in the twin
    standing = out["fell"] < 0.5
    assert standing.sum() >= 2
    # a controller that stands in both has nearly the model's torque
    assert np.allclose(out["F"][standing, 1], obj_model.f2[standing], rtol=0.15)


def test_the_models_zmp_formula_is_the_twins_centre_of_pressure_while_the_foot_is_flat(both_kinds):
    """The disagreement of the peak excursion with the twin is not the ZMP formula: at the
    twin's own states and torques, tau_1 / R_y (with the foot's weight added at its centre)
    is the centre of pressure the twin's contact forces give."""
    _, G, trial = both_kinds[1]
    rows = np.flatnonzero(trial.stands)[:3]
    k = np.arange(1, 300)
    x, u = trial.x[rows][:, k], trial.u[rows][:, k]
    ry = CHAIN.ground_reaction(x[..., :4], x[..., 4:], u)[..., 1]
    foot_weight = 1.0 * CHAIN.gravity  # TwinSettings' default foot mass, at the foot's centre
    centre = (CHAIN.foot_toe - CHAIN.foot_heel) / 2
    predicted = (u[..., 0] + foot_weight * centre) / (ry + foot_weight)
    measured = trial.cop[rows][:, k] - trial.foot[rows][:, k, 0]
    assert np.median(np.abs(predicted - measured)) < 1e-3
    assert np.median(np.abs(CHAIN.torque_zmp(x[..., :4], x[..., 4:], u) - measured)) > np.median(
        np.abs(predicted - measured)
    )  # and the foot's own weight is what separates them
