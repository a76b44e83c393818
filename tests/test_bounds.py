"""What is physical is bounded, what is not is refused: no NaN reward, no hang inside
compiled code where Ctrl-C cannot reach (issue 26's "NaN rewards" and "Hangs")."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

import posture_gym  # noqa: F401  (registers the envs)
from posture_gym.control.ilqr import ITERATION_LIMIT
from posture_gym.model import MAX_SUBSTEPS, PHYSICAL_RANGES, FourLinkModel, PlanarChain
from posture_gym.task import MAX_PUSH_STEPS, post_push
from posture_gym.tuning import PostureProblem


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"masses": [1e-300] * 4}, "masses must lie in"),
        ({"masses": [1e300] * 4}, "masses must lie in"),
        ({"gravity": 1e308}, "gravity must lie in"),
        ({"lengths": [1e-300] * 4}, "lengths must lie in"),
        ({"torque_limits": 1e300}, "torque_limits must lie in"),
    ],
)
def test_unphysical_robots_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FourLinkModel(**kwargs)
    with pytest.raises(ValueError, match=message):
        gym.make("mo-FourLinkImpulse-v0", **kwargs)


def test_a_generic_chain_is_bounded_as_the_paper_robot():
    low, high, _ = PHYSICAL_RANGES["masses"]
    PlanarChain(masses=[low, high], lengths=[1.0, 1.0])  # the ends of the range are allowed
    with pytest.raises(ValueError, match="masses must lie in"):
        PlanarChain(masses=[low / 2, 1.0], lengths=[1.0, 1.0])


def test_the_multi_objective_reward_stays_in_its_space_at_every_physical_extreme():
    low_m, high_m, _ = PHYSICAL_RANGES["masses"]
    low_g, high_g, _ = PHYSICAL_RANGES["gravity"]
    pushes = [{"impulse": 1e6}, {"force": 1e6, "duration": 100.0}, {"force": 1e6, "duration": 1e-9}]
    for masses, gravity, push in itertools.product((low_m, high_m), (low_g, high_g), pushes):
        env = gym.make(  # the passive checker wants a scalar reward; this one is a vector
            "mo-FourLinkImpulse-v0", masses=[masses] * 4, gravity=gravity, push=push, disable_env_checker=True
        )
        obs, _ = env.reset(seed=0)
        env.action_space.seed(0)
        assert env.observation_space.contains(obs)
        for _ in range(20):
            obs, reward, terminated, _, _ = env.step(env.action_space.sample())
            assert np.all(np.isfinite(reward)) and env.unwrapped.reward_space.contains(reward), (
                masses,
                gravity,
                push,
                reward,
            )
            if terminated:
                break


def test_caps_on_work_inside_compiled_code():
    with pytest.raises(ValueError, match=f"substeps must be an integer >= 1 and <= {MAX_SUBSTEPS}"):
        gym.make("FourLinkImpulse-v0", substeps=10**7)
    with pytest.raises(ValueError, match="more than the 1e\\+07 a push may take"):
        gym.make("FourLinkImpulse-v0", dt=1e-9).reset(seed=0)
    with pytest.raises(ValueError, match="more than the"):
        post_push(FourLinkModel(), {"force": 1.0, "duration": 100.0}, 1e-4, 1000)
    with pytest.raises(ValueError, match=f"max_iter must be an integer >= 1 and <= {ITERATION_LIMIT}"):
        PostureProblem(max_iter=10**12)
    with pytest.raises(ValueError, match="dt must be a finite number > 0 and <= 10"):
        PostureProblem(dt=1e300)
    assert MAX_PUSH_STEPS == 10**7
    # the longest push at the default step is allowed and cheap
    x, fell = post_push(FourLinkModel(), {"force": 0.0, "duration": 100.0}, 0.01)
    assert x.shape == (1, 8) and np.all(np.isfinite(x)) and fell.shape == (1,)


def test_a_push_longer_than_a_hundred_seconds_is_refused():
    with pytest.raises(ValueError, match="duration must be at most 100"):
        gym.make("FourLinkImpulse-v0", push={"force": 20, "duration": 101})


def test_reward_weights_are_bounded():
    with pytest.raises(ValueError, match="reward weight 'angle' must be a finite number >= 0 and <= 1e\\+06"):
        gym.make("FourLinkImpulse-v0", reward_weights={"angle": 1e308, "form": "linear"})


def test_pymoo_keywords_that_would_change_how_the_problem_evaluates_are_refused():
    for keyword in ("elementwise", "vtype", "elementwise_runner"):
        with pytest.raises(TypeError, match=f"unexpected keyword argument\\(s\\) '{keyword}'"):
            PostureProblem(**{keyword: None})


@pytest.mark.parametrize("env_id", ["FourLinkImpulse-v0", "mo-FourLinkImpulse-v0"])
def test_every_reward_is_finite_at_the_corners_of_the_physical_ranges(env_id):
    """A robot at the edges of PHYSICAL_RANGES under a huge push diverges: the step is a fall
    whose reward is finite (scored at the observation, the nearest point of the box), and in
    reward_space."""
    import warnings

    checked = 0
    corners = itertools.product((1e-3, 1e6), (1e-3, 1e3), (1e-3, 1e3), (1e-6, 1e7), (1e-3, 10.0))
    for (mass, length, g, limit, dt), push in itertools.product(
        corners, ({"force": 20, "duration": 0.5}, {"force": 1e6, "duration": 0.5})
    ):
        env = gym.make(
            env_id, masses=[mass] * 4, lengths=[length] * 4, gravity=g, torque_limits=limit, dt=dt, push=push
        )
        env.reset(seed=0)
        for action in (np.ones(4, np.float32), np.zeros(4, np.float32)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the passive checker's notes on the observation
                _, reward, terminated, truncated, _ = env.step(action)
            assert np.all(np.isfinite(reward)), (mass, length, g, limit, dt, push, reward)
            if env_id.startswith("mo"):
                assert env.unwrapped.reward_space.contains(np.asarray(reward))
            checked += 1
            if terminated or truncated:
                break
    assert checked >= 64
