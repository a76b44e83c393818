"""The examples in the docstrings run and print what they say."""

import doctest

import pytest

from optimizers import knapsack, mqea, pssa
from posture_gym import _checks, model
from posture_gym.control import observer, policy
from posture_gym.envs import env, mujoco_env, vector_env
from posture_gym.tuning import scenarios


@pytest.mark.parametrize(
    "module",
    [_checks, env, mujoco_env, vector_env, model, policy, observer, scenarios, pssa, mqea, knapsack],
    ids=lambda m: m.__name__,
)
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0
