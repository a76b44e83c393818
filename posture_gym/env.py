"""Deprecated alias of :mod:`posture_gym.envs.env` (removed in posture-gym 0.3)."""

from posture_gym._deprecation import warn_moved
from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.push import PAPER_PUSH
from posture_gym.task import check_options, initial_state

__all__ = [
    "PAPER_PUSH",
    "FourLinkImpulseEnv",
    "check_options",
    "initial_state",
]

warn_moved(__name__, "posture_gym.envs.env")
