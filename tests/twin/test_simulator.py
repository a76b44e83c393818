"""The MuJoCo twin: the same robot as the chain, a real foot on a floor, and its Gymnasium env."""

import mujoco
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.model import FourLinkModel, PlanarChain
from posture_gym.twin import MuJoCoTwin, TwinSettings, twin_mjcf

FIVE = PlanarChain(
    masses=(12.0, 15.0, 13.0, 20.0, 6.0),
    lengths=(0.45, 0.5, 0.4, 0.6, 0.8),
    com_fractions=(0.6, 0.5, 0.4, 1.0, 0.7),
    upright_q=(np.pi / 2, 0, 0, 0, np.pi),
    push_link=3,
)


@pytest.mark.parametrize(
    "chain", [FourLinkModel(), FourLinkModel(com_fractions=0.5), FIVE], ids=["paper", "mid", "five"]
)
def test_welded_twin_has_the_chains_mass_matrix_and_bias(chain):
    twin = MuJoCoTwin(chain, TwinSettings(weld_foot=True))
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.r_[chain.upright_q + rng.normal(0, 0.4, chain.n), rng.normal(0, 2, chain.n)]
        twin.set_chain_state(x)
        assert np.allclose(twin.chain_state()[0], x, atol=1e-12)
        assert np.abs(twin.mass_matrix() - chain.mass_matrix(x[: chain.n])).max() < 1e-8
        assert np.abs(twin.data.qfrc_bias - chain.bias(x[: chain.n], x[chain.n :])).max() < 1e-8


def _hold(twin, q_target, seconds=2.0):
    chain = twin.chain
    for _ in range(round(seconds / twin.timestep)):
        x = twin.chain_state()
        tau = chain.bias(x[:, : chain.n], np.zeros_like(x[:, chain.n :]))
        tau = tau + 1000.0 * (q_target - x[:, : chain.n]) - 600.0 * x[:, chain.n :]
        twin.step(tau, twin.timestep)


@pytest.mark.parametrize("lean", [0.0, 0.06])
def test_standing_still_the_centre_of_pressure_is_under_the_centre_of_mass(lean):
    chain = FourLinkModel()
    twin = MuJoCoTwin(chain, copies=2)  # two robots in one model, holding two postures
    q = np.tile(chain.upright_q, (2, 1))
    q[1, 0] -= lean  # leaning forward: the centre of mass moves toward the toe
    q[1, 1] += lean
    twin.reset(np.c_[q, np.zeros((2, 4))])
    _hold(twin, q, 4.0)
    contact = twin.contact()
    com = twin.center_of_mass()
    assert np.abs(contact.cop - com[:, 0]).max() < 1e-6
    assert np.allclose(contact.fz, twin.total_mass * chain.gravity, rtol=1e-6)
    assert np.abs(contact.fx).max() < 1e-3
    assert np.abs(twin.foot_pose()[:, 2]).max() < 1e-3  # flat


def test_contact_forces_agree_with_mj_contactForce():
    chain = FourLinkModel()
    twin = MuJoCoTwin(chain)
    lean = chain.upright_q + np.array([-0.05, 0.05, 0.0, 0.0])
    twin.reset(np.r_[lean, np.zeros(4)])
    _hold(twin, lean, 0.3)
    m, d = twin.model, twin.data
    f6 = np.zeros(6)
    fz = moment = 0.0
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, f6)
        world = d.contact[i].frame.reshape(3, 3).T @ f6[:3]
        fz += abs(world[2])
        sign = 1.0 if world[2] > 0 else -1.0
        moment += sign * (world[2] * d.contact[i].pos[0] - world[0] * d.contact[i].pos[2])
    contact = twin.contact()
    assert d.ncon >= 2
    assert contact.fz[0] == pytest.approx(fz, rel=1e-9)
    assert contact.cop[0] == pytest.approx(moment / fz, abs=1e-9)


def test_the_mjcf_is_generated_from_the_chain():
    chain = FourLinkModel(masses=(20, 20, 30, 10), foot_toe=0.25)
    model = mujoco.MjModel.from_xml_string(twin_mjcf(chain))
    links = [model.body(f"link{j}_0").id for j in range(4)]
    assert np.allclose(model.body_mass[links], chain.masses)
    foot = model.geom("foot0")
    assert 2 * foot.size[0] == pytest.approx(chain.foot_heel + chain.foot_toe)
    assert np.allclose(model.actuator_ctrlrange[:, 1], chain.torque_limits)
    knee = model.joint("q1_0")
    assert np.allclose(knee.range, chain.joint_ranges[1])
    with pytest.raises(ValueError, match="copies"):
        twin_mjcf(chain, copies=0)
    with pytest.raises(ValueError, match="friction"):
        TwinSettings(friction=-1)


def test_a_fallen_link_on_the_floor_with_the_foot_in_the_air_is_no_ground_reaction():
    """A contact of a link, none of the foot: zero force in floats, no centre of pressure."""
    twin = MuJoCoTwin(FourLinkModel(), copies=1)
    twin.reset()
    twin.data.qpos[twin._root_qpos[:, 1]] += 0.3  # the foot 0.3 m up: the robot falls on a link
    mujoco.mj_forward(twin.model, twin.data)
    seen = False
    for _ in range(400):
        twin.step(np.zeros(4), 0.01)
        c = twin.contact()
        assert c.fz.dtype == c.fx.dtype == c.cop.dtype == np.float64
        if twin.data.ncon and twin.links_on_floor()[0] and c.points[0] == 0:
            seen = True
            assert c.fz[0] == 0.0 and c.fx[0] == 0.0 and np.isnan(c.cop[0])
    assert seen
