"""The MuJoCo twin: the same robot as the chain, a real foot on a floor, and its Gymnasium env."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import posture_gym  # noqa: F401
from posture_gym.control.policy import ILQRPolicy
from posture_gym.model import FourLinkModel, PlanarChain
from posture_gym.twin.simulator import MuJoCoTwin, TwinSettings, twin_mjcf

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


def test_the_mujoco_env_has_the_chain_envs_spaces_and_passes_gymnasiums_checks():
    env = gym.make("FourLinkImpulseMuJoCo-v0")
    ref = gym.make("FourLinkImpulse-v0")
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    obs_ref, _ = ref.reset(seed=0)
    assert np.abs(obs - obs_ref).max() < 0.02  # the same push on a flat foot: the same state
    assert {"foot", "contact_force", "cop", "cop_margin", "tipped", "slipped"} <= set(info)
    assert info["contact_force"][1] > 0 and info["cop_margin"] > 0
    with pytest.raises(ValueError, match="out of range"):
        env.step(np.full(4, 2.0, dtype=np.float32))
    env.close()


def test_an_ilqr_policy_runs_in_the_mujoco_env_unchanged_and_a_high_gain_one_tips_the_foot():
    env = gym.make("FourLinkImpulseMuJoCo-v0")
    weights = [2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6]  # within the paper's bounds
    policy = ILQRPolicy(weights)
    obs, _ = env.reset(seed=0)
    state, tipped = None, False
    for t in range(60):
        action, state = policy.predict(obs, state, episode_start=t == 0)
        obs, reward, terminated, truncated, info = env.step(action)
        tipped |= info["tipped"]
        if terminated:
            break
    assert tipped and terminated  # 500 N m at the ankle: no foot holds it
    env.close()


def test_a_robot_at_rest_and_a_push_of_nothing_are_fine():
    chain = FourLinkModel()
    twin = MuJoCoTwin(chain)  # the foot starts resting in the floor: it carries the weight at once
    assert twin.contact().fz[0] == pytest.approx(twin.total_mass * chain.gravity, rel=1e-6)
    touching = MuJoCoTwin(chain, settle=False)  # just touching: MuJoCo excludes that contact
    contact = touching.contact()
    assert contact.fz[0] == 0.0 and np.isnan(contact.cop[0])
    for push in (None, {"force": 0.0, "duration": 0.5}):
        env = gym.make("FourLinkImpulseMuJoCo-v0", push=push)
        obs, info = env.reset(seed=0)
        assert info["contact_force"][1] == pytest.approx(twin.total_mass * chain.gravity, rel=1e-6)
        _, _, terminated, _, info = env.step(np.zeros(4, dtype=np.float32))
        assert not terminated and info["contact_force"][1] > 0.5 * twin.total_mass * chain.gravity
    # joints past their stops: the limit forces are not ground reaction
    twin.reset(np.r_[chain.joint_ranges[:, 1] + 0.3, np.zeros(4)])
    assert twin.data.nefc > 0 and twin.contact().fz[0] == 0.0


def test_non_finite_torques_and_bad_control_steps():
    from posture_gym.control.policy import Plan
    from posture_gym.twin.replay import replay_in_twin

    chain = FourLinkModel()
    x = np.tile(chain.upright_state, (2, 31, 1))
    u = np.zeros((2, 30, 4))
    u[1, 10:] = np.nan  # the second controller's plan stops being finite at step 10
    plan = Plan(x, u, np.zeros((2, 30, 4, 8)), (-chain.torque_limits, chain.torque_limits), "open")
    trial = replay_in_twin(chain, plan, None, 30)
    assert list(trial.outcome) == ["stands", "diverged"] and trial.event_time[1] == pytest.approx(0.11)
    with pytest.raises(ValueError, match="whole multiple"):
        replay_in_twin(chain, plan, None, 30, dt=0.0015)
    with pytest.raises(ValueError, match="whole multiple"):
        gym.make("FourLinkImpulseMuJoCo-v0", dt=0.0005)
    with pytest.raises(ValueError, match="steps"):
        replay_in_twin(chain, plan, None, 2.5)
    with pytest.raises(ValueError, match="timestep"):
        TwinSettings(timestep=1.0)
