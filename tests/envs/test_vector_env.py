"""The native vector env equals N single envs, with Gymnasium's NEXT_STEP autoreset."""

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401
from posture_gym.envs.vector_env import FourLinkImpulseVectorEnv


def make(n, **kw):
    return gym.make_vec("FourLinkImpulse-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)


def test_make_vec_builds_the_native_vector_env():
    venv = make(8)
    assert isinstance(venv.unwrapped, FourLinkImpulseVectorEnv)
    assert venv.observation_space.shape == (8, 8) and venv.action_space.shape == (8, 4)
    assert venv.unwrapped.max_episode_steps == 500


def test_vector_env_equals_single_envs_step_for_step(threads):
    n = 5
    pushes = {"push": {"force": 25.0, "duration": 0.3}}
    venv = make(n, **pushes)
    obs, _ = venv.reset(seed=0)
    singles = [gym.make("FourLinkImpulse-v0", **pushes) for _ in range(n)]
    ref = np.stack([e.reset(seed=0)[0] for e in singles])
    np.testing.assert_allclose(obs, ref, rtol=1e-12, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(15):
        actions = rng.uniform(-0.05, 0.05, (n, 4)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(actions)
        outs = [e.step(a) for e, a in zip(singles, actions, strict=True)]
        np.testing.assert_allclose(obs, np.stack([o[0] for o in outs]), rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(rew, [o[1] for o in outs], rtol=1e-11)
        np.testing.assert_array_equal(term, [o[2] for o in outs])
        np.testing.assert_allclose(info["zmp"], [o[4]["zmp"] for o in outs], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(info["com"], np.stack([o[4]["com"] for o in outs]), atol=1e-12)


def test_next_step_autoreset():
    venv = make(3, push=None, max_episode_steps=4)
    venv.reset(seed=0)
    zeros = np.zeros((3, 4), np.float32)
    for _ in range(4):
        _, rew, term, trunc, info = venv.step(zeros)
    assert trunc.all() and not term.any()
    obs, rew, term, trunc, info = venv.step(np.ones((3, 4), np.float32))  # ignored: this step resets
    np.testing.assert_array_equal(rew, 0.0)
    assert not (term | trunc).any()
    np.testing.assert_allclose(obs, np.tile(venv.unwrapped.model.upright_state, (3, 1)))
    np.testing.assert_array_equal(info["time"], 0.0)


def test_falls_reset_with_fresh_random_pushes_deterministically():
    kw = {"push": {"force": (15.0, 25.0), "duration": (0.3, 0.5)}, "push_batch": 16}
    runs = []
    for _ in range(2):
        venv = make(6, **kw)
        obs, _ = venv.reset(seed=3)
        trace = [obs]
        for _ in range(60):  # zero torque: everyone falls and restarts, some twice
            obs, rew, term, trunc, _ = venv.step(np.zeros((6, 4), np.float32))
            trace.append(obs)
        runs.append(np.stack(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    starts = runs[0][0]
    assert len({tuple(s) for s in starts}) == 6  # six different pushes


def test_randomised_push_start_states_are_exact_simulations():
    venv = make(4, push={"force": (10.0, 30.0), "duration": 0.5}).unwrapped
    obs, _ = venv.reset(seed=1)
    model = venv.model
    com = model.com(obs[:, :4])
    assert np.all(np.isfinite(com))
    # each start equals the single-robot push for some force in range: invert by bisection on the lean
    for x in obs:
        lo, hi = 10.0, 30.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            y = model.upright_state
            for _ in range(50):
                y = model.rk4_step(y, np.zeros(4), 0.01, external_force=(mid, 0.0))
            lo, hi = (mid, hi) if y[0] > x[0] else (lo, mid)
        np.testing.assert_allclose(y, x, atol=1e-6)


def test_bad_actions_raise_value_error():
    venv = make(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        venv.step(np.zeros((3, 4), np.float32))
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.array([[0, 0, 0, 0], [np.nan, 0, 0, 0]], np.float32))
    with pytest.raises(ValueError, match="out of range"):
        venv.step(np.full((2, 4), 2.0, np.float32))
    with pytest.raises(ValueError, match="num_envs"):
        FourLinkImpulseVectorEnv(num_envs=0)


def test_reset_options_per_robot_initial_states():
    venv = make(2, push=None)
    x0 = np.tile(venv.unwrapped.model.upright_state, (2, 1))
    x0[1, 0] += 0.05
    obs, _ = venv.reset(options={"initial_state": x0})
    np.testing.assert_array_equal(obs, x0)
    with pytest.raises(ValueError, match="initial_state must be"):
        venv.reset(options={"initial_state": np.zeros((3, 8))})


def test_renders_one_frame_per_robot():
    venv = make(2, render_mode="rgb_array", render_size=(64, 48))
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3)
    assert frames[0].min() < 128  # something dark was drawn on the white background


def test_same_step_autoreset_returns_the_new_start_and_the_final_observation():
    venv = make(3, push=None, max_episode_steps=4, autoreset_mode="same_step")
    assert venv.unwrapped.metadata["autoreset_mode"].value == "SameStep"
    venv.reset(seed=0)
    actions = np.zeros((3, 4), np.float32)
    actions[0, 0] = 0.01  # robot 0 drifts a little, so its final state differs from the start
    for _ in range(3):
        _, _, _, trunc, info = venv.step(actions)
        assert not trunc.any() and not info["_final_obs"].any()
    obs, rew, term, trunc, info = venv.step(actions)
    assert trunc.all() and info["_final_obs"].all()
    start = venv.unwrapped.model.upright_state
    np.testing.assert_allclose(obs, np.tile(start, (3, 1)))  # already reset
    assert np.abs(info["final_obs"][0] - start).max() > 1e-6
    assert np.all(rew > 0)  # the last step's reward, not a reset's 0
    with pytest.raises(ValueError, match="autoreset_mode"):
        FourLinkImpulseVectorEnv(autoreset_mode="Disabled")


@pytest.mark.parametrize("force", [20.0, 150.0, 300.0, 600.0])
def test_single_and_vector_env_are_identical_through_toppling_pushes(force):
    """Same push code in both envs: bit-identical observations, rewards and flags, also
    when the push itself topples the robot (stopped at the fall in both)."""
    push = {"push": {"force": force, "duration": 0.5}}
    n = 3
    venv = make(n, **push)
    singles = [gym.make("FourLinkImpulse-v0", **push) for _ in range(n)]
    obs, vinfo = venv.reset(seed=5)
    starts = [e.reset(seed=5) for e in singles]
    np.testing.assert_array_equal(obs, np.stack([s[0] for s in starts]))
    np.testing.assert_array_equal(vinfo["fell_during_push"], [s[1]["fell_during_push"] for s in starts])
    assert vinfo["fell_during_push"].all() == (force >= 150.0)
    rng = np.random.default_rng(1)
    alive = np.ones(n, bool)
    for _ in range(30):
        actions = rng.uniform(-0.3, 0.3, (n, 4)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(actions)
        for i in np.flatnonzero(alive):
            o, r, t, tr, inf = singles[i].step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and term[i] == t and trunc[i] == tr
            assert info["zmp"][i] == inf["zmp"] and info["fell_during_push"][i] == inf["fell_during_push"]
            assert info["time"][i] == inf["time"]
            alive[i] &= not (t or tr)
        if not alive.any():
            break
    if force >= 150.0:  # toppled during the push: the first step ends the episode
        assert not alive.any()


def test_vector_env_runs_any_chain():
    from posture_gym.model import PlanarChain

    chain = PlanarChain(masses=(30.0, 25.0, 15.0), lengths=(0.5, 0.6, 0.7), push_link=1)
    venv = make(4, model=chain, push={"impulse": 3.0})
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (4, 6) and venv.action_space.shape == (4, 3)
    obs, rew, term, trunc, info = venv.step(np.zeros((4, 3), np.float32))
    assert obs.shape == (4, 6) and info["torque"].shape == (4, 3)


def test_randomised_pushes_are_drawn_alike_in_both_envs():
    """With force and duration both random, one robot of the vector env draws the pushes a
    single env draws reset after reset, from the same seed."""
    push = {"push": {"force": (10.0, 30.0), "duration": (0.2, 0.6)}, "max_episode_steps": 3}
    venv = make(1, push_batch=4, **push)
    single = gym.make("FourLinkImpulse-v0", push=push["push"])
    obs, _ = venv.reset(seed=0)
    first, _ = single.reset(seed=0)
    np.testing.assert_array_equal(obs[0], first)
    zero = np.zeros((1, 4), np.float32)
    for _ in range(3):  # three episodes: autoresets draw the next pushes
        for _ in range(3):
            obs, rew, term, trunc, _ = venv.step(zero)
            o, r, t, tr, _ = single.step(zero[0])
            np.testing.assert_array_equal(obs[0], o)
            assert rew[0] == r
        obs, *_ = venv.step(zero)  # NEXT_STEP: this step resets
        np.testing.assert_array_equal(obs[0], single.reset()[0])
