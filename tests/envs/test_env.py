"""FourLinkImpulse-v0 as Gymnasium and stable-baselines3 expect it."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import posture_gym
from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.model import FourLinkModel

ZERO = np.zeros(4, dtype=np.float32)


def rollout(env, seed, options=None, steps=60, action_seed=3):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed, options=options)
    out = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-0.05, 0.05, 4).astype(np.float32))
        out.append(np.append(obs, [reward, info["zmp"], *info["com"]]))
        if terminated or truncated:
            break
    return out


def test_registered_and_made_with_the_standard_wrappers():
    env = gym.make("FourLinkImpulse-v0")
    assert isinstance(env.unwrapped, FourLinkImpulseEnv)
    assert env.spec.max_episode_steps == 500
    assert gym.make("posture_gym:FourLinkImpulse-v0").unwrapped.dt == 0.01
    assert posture_gym.ENV_ID == "FourLinkImpulse-v0"


def test_gymnasium_check_env_passes_without_warnings():
    # pytest turns every warning into an error (pyproject filterwarnings)
    check_env(gym.make("FourLinkImpulse-v0").unwrapped)
    check_env(
        gym.make("FourLinkImpulse-v0", push={"impulse": (2.0, 12.0)}, render_mode="rgb_array").unwrapped
    )


def test_stable_baselines3_check_env_passes():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(gym.make("FourLinkImpulse-v0").unwrapped, warn=True)


def test_first_observation_is_the_state_after_the_papers_push():
    env = gym.make("FourLinkImpulse-v0")
    obs, info = env.reset(seed=0)
    model = env.unwrapped.model
    x = model.upright_state
    for _ in range(50):  # 20 N for 0.5 s, zero torque
        x = model.rk4_step(x, np.zeros(4), 0.01, external_force=(20.0, 0.0))
    np.testing.assert_allclose(obs, x, rtol=1e-12, atol=1e-12)
    assert info["push"] == {"kind": "force", "magnitude": 20.0, "duration": 0.5}
    assert info["time"] == 0.0 and not info["fell_during_push"]
    assert obs[0] < np.pi / 2  # pushed toward the toes: the calf tips forward (clockwise)


def test_push_duration_that_is_not_a_multiple_of_dt_is_integrated_exactly():
    env = gym.make("FourLinkImpulse-v0")
    model = env.unwrapped.model
    obs, _ = env.reset(options={"push": {"force": 30.0, "duration": 0.123}})
    x = model.upright_state
    for _ in range(12):
        x = model.rk4_step(x, np.zeros(4), 0.01, external_force=(30.0, 0.0))
    x = model.rk4_step(x, np.zeros(4), 0.003, external_force=(30.0, 0.0))
    np.testing.assert_allclose(obs, x, atol=1e-12)


def test_instantaneous_impulse_option():
    env = gym.make("FourLinkImpulse-v0", push={"impulse": 6.0})
    obs, info = env.reset(seed=1)
    model = env.unwrapped.model
    x = model.upright_state
    np.testing.assert_allclose(obs[:4], x[:4])
    np.testing.assert_allclose(obs[4:], model.apply_impulse(x[:4], x[4:], [6.0, 0.0]))
    assert info["push"]["kind"] == "impulse"
    obs, _ = env.reset(options={"push": None})
    np.testing.assert_array_equal(obs, model.upright_state)


def test_random_push_ranges_are_drawn_per_reset_with_np_random():
    env = gym.make("FourLinkImpulse-v0", push={"force": (10.0, 30.0), "duration": (0.2, 0.6)})
    draws = [env.reset(seed=s)[1]["push"] for s in range(20)]
    forces = np.array([d["magnitude"] for d in draws])
    durations = np.array([d["duration"] for d in draws])
    assert np.all((forces >= 10) & (forces <= 30)) and np.ptp(forces) > 5
    assert np.all((durations >= 0.2) & (durations <= 0.6)) and np.ptp(durations) > 0.1
    assert env.reset(seed=4)[1]["push"] == draws[4]


def test_same_seed_and_options_give_bit_identical_episodes():
    kwargs = {"push": {"force": (5.0, 25.0), "duration": (0.1, 0.5)}}
    a = rollout(gym.make("FourLinkImpulse-v0", **kwargs), seed=11)
    b = rollout(gym.make("FourLinkImpulse-v0", **kwargs), seed=11)
    c = rollout(gym.make("FourLinkImpulse-v0", **kwargs), seed=12)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def pd_action(obs, kp=2000.0, kd=100.0):
    """Stiff joint PD about upright, as a fraction of the 500 N*m limit."""
    target = posture_gym.UPRIGHT_STATE
    tau = -kp * (obs[:4] - target[:4]) - kd * obs[4:]
    return np.clip(tau / 500.0, -1, 1).astype(np.float32)


def test_episode_truncates_at_500_steps_when_balanced():
    env = gym.make("FourLinkImpulse-v0", push={"force": 5.0, "duration": 0.2})
    obs, _ = env.reset(seed=0)
    for k in range(500):
        obs, reward, terminated, truncated, info = env.step(pd_action(obs))
        assert not terminated
        assert truncated == (k == 499)
    assert reward == pytest.approx(1.0, abs=1e-3)
    assert info["time"] == pytest.approx(5.0)


def test_falls_terminate_and_reward_stays_in_unit_interval():
    env = gym.make("FourLinkImpulse-v0")  # the paper's push with no torque folds the robot
    env.reset(seed=0)
    rewards = []
    for _ in range(500):
        obs, reward, terminated, truncated, info = env.step(ZERO)
        rewards.append(reward)
        if terminated:
            break
    assert terminated and not truncated
    assert len(rewards) < 100
    model = env.unwrapped.model
    out_of_range = not model.joints_in_range(obs[:4])
    off_foot = not (-model.foot_heel <= info["com"][0] <= model.foot_toe)
    assert out_of_range or off_foot
    assert all(0.5 <= r <= 1.0 for r in rewards[:-1])  # standing: the alive half and more
    assert 0.0 <= rewards[-1] < 0.5  # the step that falls earns no alive part
    assert env.observation_space.contains(obs)


def test_reward_prefers_upright_still_and_unforced():
    env = gym.make("FourLinkImpulse-v0", push=None).unwrapped
    env.reset(seed=0)
    r_still = env.step(ZERO)[1]
    env.reset(seed=0)
    r_forced = env.step(np.full(4, 0.5, np.float32))[1]
    env.reset(options={"push": None, "initial_state": [1.5, 0.1, 0, np.pi, 0, 0, 0, 0]})
    r_bent = env.step(ZERO)[1]
    assert r_still > r_forced and r_still > r_bent


def test_info_carries_time_com_zmp_and_torque():
    env = gym.make("FourLinkImpulse-v0")
    obs, _ = env.reset(seed=0)
    action = np.array([0.1, -0.2, 0.05, 0.0], np.float32)
    _, _, _, _, info = env.step(action)
    model = env.unwrapped.model
    assert info["time"] == pytest.approx(0.01)
    np.testing.assert_allclose(info["torque"], action.astype(np.float64) * 500.0)
    ddq = model.forward_dynamics(obs[:4], obs[4:], info["torque"])
    assert info["zmp"] == pytest.approx(float(model.zmp(obs[:4], obs[4:], ddq)), rel=1e-10)
    np.testing.assert_allclose(info["com"], model.center_of_mass(env.unwrapped.state[:4]))


def test_unnormalised_actions_are_torques():
    env = gym.make("FourLinkImpulse-v0", normalize_actions=False)
    assert env.action_space.high.tolist() == [500.0] * 4
    env.reset(seed=0)
    info = env.step(np.array([100.0, 0, 0, -50.0], np.float32))[4]
    np.testing.assert_allclose(info["torque"], [100.0, 0, 0, -50.0])
    with pytest.raises(ValueError, match="out of range"):
        env.step(np.array([501.0, 0, 0, 0], np.float32))


def test_model_parameters_pass_through_make():
    env = gym.make("FourLinkImpulse-v0", masses=(10, 10, 20, 5), torque_limit=300.0)
    assert env.unwrapped.model.masses.tolist() == [10, 10, 20, 5]
    env.reset(seed=0)
    np.testing.assert_allclose(env.step(np.ones(4, np.float32))[4]["torque"], 300.0)
    custom = FourLinkModel(com_fractions=0.5)
    assert gym.make("FourLinkImpulse-v0", model=custom).unwrapped.model is custom


def test_substeps_converge_at_fourth_order():
    def final_state(substeps):
        env = gym.make("FourLinkImpulse-v0", substeps=substeps)
        obs = env.reset(seed=0)[0]  # the push is integrated on the finer grid too
        for _ in range(20):
            obs = env.step(ZERO)[0]
        return obs

    ref, one, two = final_state(16), final_state(1), final_state(2)
    err1, err2 = np.abs(one - ref).max(), np.abs(two - ref).max()
    assert 0 < err1 < 1e-3
    assert 10 < err1 / err2 < 25  # RK4: halving the step divides the error by about 16


def test_env_pickles_mid_episode():
    env = gym.make("FourLinkImpulse-v0")
    env.reset(seed=5)
    env.step(ZERO)
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(env.step(ZERO)[0], clone.step(ZERO)[0])


def test_works_in_async_vector_env():
    envs = gym.vector.AsyncVectorEnv([lambda: gym.make("FourLinkImpulse-v0")] * 2)
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs.shape == (2, 8)
        obs, rewards, terminated, truncated, info = envs.step(np.zeros((2, 4), np.float32))
        single = gym.make("FourLinkImpulse-v0")
        single.reset(seed=1)
        np.testing.assert_array_equal(obs[0], single.step(ZERO)[0])
        assert info["zmp"].shape == (2,)
    finally:
        envs.close()


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([np.nan, 0, 0, 0], np.float32), "NaN"),
        (np.array([np.inf, 0, 0, 0], np.float32), "inf"),
        (np.zeros(3, np.float32), r"shape \(4,\)"),
        (np.zeros((1, 4), np.float32), r"shape \(4,\)"),
        (np.array([1.5, 0, 0, 0], np.float32), "out of range"),
    ],
)
def test_bad_actions_raise_value_error(action, message):
    env = gym.make("FourLinkImpulse-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"push": {"force": 20.0, "speed": 3}}, "unknown push option"),
        ({"push": {"force": 20.0, "impulse": 2.0}}, "either"),
        ({"push": {"force": 20.0, "duration": -0.1}}, "duration must be >= 0"),
        ({"push": {"force": (30.0, 10.0)}}, "low <= high"),
        ({"push": {"force": "hard"}}, "must be a number"),
        ({"masses": (17.5, -17.5, 26.25, 8.75)}, "masses must be positive"),
        ({"dt": 0.0}, "dt must be a finite number > 0"),
        ({"dt": -0.01}, "dt must be a finite number > 0"),
        ({"substeps": 0}, "substeps must be an integer"),
        ({"reward_weights": {"angle": -1.0}}, "reward weight 'angle'"),
        ({"reward_weights": {"height": 1.0}}, "unknown reward weight"),
        ({"render_mode": "ansi"}, "render_mode must be one of"),
        ({"max_velocity": 0.0}, "max_velocity must be a finite number > 0"),
    ],
)
def test_bad_construction_raises_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FourLinkImpulseEnv(**kwargs)


def test_bad_reset_options_raise_value_error():
    env = gym.make("FourLinkImpulse-v0")
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"pushes": {}})
    with pytest.raises(ValueError, match="unknown push option"):
        env.reset(options={"push": {"strength": 3}})
    with pytest.raises(ValueError, match="initial_state must be 8 finite numbers"):
        env.reset(options={"initial_state": [0.0] * 7})


@pytest.mark.parametrize(
    "shapes, message",
    [
        (((5, 7), (5, 4), (5,), (5,)), r"x must be a batch of states of shape \(B, 8\)"),
        (((5, 8), (3, 4), (5,), (5,)), r"tau must have shape \(5, 4\) for 5 states"),
        (((5, 8), (5, 3), (5,), (5,)), r"tau must have shape \(5, 4\)"),
        (((500, 8), (500, 4), (2,), (500,)), r"fell_before must have shape \(500,\)"),
        (((500, 8), (500, 4), (500,), (3,)), r"force must have shape \(500,\)"),
        (((8,), (4,), (1,), (1,)), r"x must be a batch of states"),
    ],
)
def test_the_task_step_refuses_arrays_of_mismatched_shapes(shapes, message):
    """The compiled step reads its arrays without bounds checks: a wrong shape must be
    a ValueError, not an out-of-bounds read or an abort."""
    task = gym.make("FourLinkImpulse-v0").unwrapped.task
    x_shape, tau_shape, fell_shape, force_shape = shapes
    x = np.broadcast_to(task.model.upright_state[: x_shape[-1]], x_shape)
    with pytest.raises(ValueError, match=message):
        force = np.ones(force_shape)
        task.step(x, np.zeros(tau_shape), np.zeros(fell_shape, bool), force, force)


def test_the_task_step_refuses_a_force_without_its_time():
    """Half a push was dropped without a word."""
    task = gym.make("FourLinkImpulse-v0").unwrapped.task
    x = np.tile(task.model.upright_state, (3, 1))
    for force, force_time in ((np.full(3, 50.0), None), (None, np.full(3, 0.01))):
        with pytest.raises(ValueError, match="force and force_time go together"):
            task.step(x, np.zeros((3, 4)), np.zeros(3, bool), force, force_time)


def test_step_after_termination_warns_and_returns_zero_reward():
    env = gym.make("FourLinkImpulse-v0").unwrapped
    env.reset(seed=0)
    while not env.step(ZERO)[2]:
        pass
    terminal = env.state
    with pytest.warns(UserWarning, match="after the episode terminated"):
        obs, reward, terminated, truncated, _ = env.step(ZERO)
    assert reward == 0.0 and terminated and not truncated
    np.testing.assert_array_equal(obs, terminal)


def test_step_before_reset_is_an_error():
    with pytest.raises(gym.error.ResetNeeded):
        gym.make("FourLinkImpulse-v0").unwrapped.step(ZERO)


def test_a_push_that_topples_the_robot_ends_the_episode_at_the_first_step():
    env = gym.make("FourLinkImpulse-v0", com_fractions=0.5)  # mid-link masses fall during the push
    _, info = env.reset(seed=0)
    assert info["fell_during_push"]
    assert env.step(ZERO)[2]


def test_zmp_termination_is_optional():
    env = gym.make("FourLinkImpulse-v0", terminate_on_zmp=True, push=None)
    env.reset(seed=0)
    obs, _, terminated, _, info = env.step(np.array([0.5, 0, 0, 0], np.float32))  # 250 N*m at the ankle
    assert info["zmp"] > 0.2 and terminated


def test_entry_point_is_declared_and_registration_is_idempotent():
    from importlib.metadata import entry_points

    names = {ep.value for ep in entry_points(group="gymnasium.envs")}
    assert "posture_gym:register_envs" in names
    posture_gym.register_envs()  # again: no duplicate-registration warning (warnings are errors)
    assert "FourLinkImpulse-v0" in gym.registry


def test_any_planar_chain_runs_with_spaces_sized_from_its_links():
    from posture_gym.model import PlanarChain

    five = PlanarChain(
        masses=(17.5, 17.5, 13.125, 13.125, 8.75),
        lengths=(0.5, 0.5, 0.5, 0.5, 1.0),
        upright_q=(np.pi / 2, 0.0, 0.0, 0.0, np.pi),
        push_link=3,
    )
    env = gym.make("FourLinkImpulse-v0", model=five, render_mode="rgb_array")
    assert env.observation_space.shape == (10,) and env.action_space.shape == (5,)
    check_env(env.unwrapped)
    obs, info = env.reset(seed=0)
    assert obs.shape == (10,) and not info["fell_during_push"]
    obs, reward, terminated, truncated, info = env.step(np.zeros(5, np.float32))
    assert obs.shape == (10,) and info["torque"].shape == (5,) and 0.0 < reward <= 1.0
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.min() < 128
    # the same chain from keyword arguments
    again = gym.make("FourLinkImpulse-v0", **{k: v for k, v in five.to_dict().items() if k != "class"})
    np.testing.assert_array_equal(again.reset(seed=0)[0], env.reset(seed=0)[0])
    with pytest.raises(ValueError, match="must have shape \\(5,\\)"):
        env.step(np.zeros(4, np.float32))


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"masses": [20.0], "lengths": [1.0]}, ("PlanarChain", 1, 0)),
        ({"push_link": 1}, ("FourLinkModel", 4, 1)),
        ({"masses": (17.5, 17.5, 26.25, 8.75), "push_link": 2}, ("FourLinkModel", 4, 2)),
    ],
)
def test_keyword_arguments_build_the_expected_robot(kwargs, expected):
    model = gym.make("FourLinkImpulse-v0", **kwargs).unwrapped.model
    assert (type(model).__name__, model.n, model.push_link) == expected
    if model.n == 4:
        np.testing.assert_allclose(model.upright_q, posture_gym.UPRIGHT_STATE[:4])  # the arm still hangs


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"masses": (1.0, 2.0, 3.0)}, "needs lengths="),
        ({"bogus": 1}, "are neither env settings"),
        ({"max_velocity": "25"}, "max_velocity must be a number"),
        ({"push": {"force": ([1], [2])}}, "must be a number or a \\(low, high\\) pair"),
    ],
)
def test_bad_robot_keywords_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("FourLinkImpulse-v0", **kwargs)


def test_numpy_scalar_time_steps_are_accepted():
    assert gym.make("FourLinkImpulse-v0", dt=np.float32(0.02)).unwrapped.dt == pytest.approx(0.02)


@pytest.mark.parametrize(
    "kwargs", [{"push": {"force": 1e6, "duration": 0.5}}, {"dt": 10.0}], ids=["1e6 N push", "dt 10 s"]
)
def test_every_observation_lies_in_the_observation_space_even_at_extremes(kwargs):
    env = gym.make("FourLinkImpulse-v0", **kwargs)
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    seen = [obs]
    for _ in range(5):
        obs, _, terminated, _, _ = env.step(env.action_space.sample())
        seen.append(obs)
        if terminated:
            break
    assert terminated
    assert all(env.observation_space.contains(o) for o in seen)
    assert not env.observation_space.contains(env.unwrapped.state)  # the state itself is kept


def test_settings_are_keywords_and_render_sizes_are_checked():
    from posture_gym.envs.env import FourLinkImpulseEnv
    from posture_gym.model import FourLinkModel

    with pytest.raises(TypeError):
        FourLinkImpulseEnv(None, FourLinkModel())  # 0.1 took the model second; now it is model=
    with pytest.raises(ValueError, match="render_size must be"):
        FourLinkImpulseEnv(render_size="x")
    with pytest.raises(ValueError, match="did you mean 'push'"):
        FourLinkImpulseEnv(pushh={"force": 20.0})


def test_an_observation_is_a_copy_of_the_state_not_a_view():
    """The fast path of observe (a state inside the box) must still hand out a copy."""
    env = gym.make("FourLinkImpulse-v0")
    obs, _ = env.reset(seed=0)
    obs[:] = 0.0
    assert not np.allclose(env.unwrapped.state, 0.0)
    obs, *_ = env.step(np.zeros(4, dtype=np.float32))
    before = env.unwrapped.state.copy()
    obs += 1.0
    np.testing.assert_array_equal(env.unwrapped.state, before)
    space = env.observation_space
    space.low[:] = 0.0  # a caller mutating the space cannot move the env's bounds
    assert env.unwrapped.task.observation_space().low.min() < 0
