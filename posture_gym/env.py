"""Deprecated: ``posture_gym.env`` moved to :mod:`posture_gym.envs.env`
(import from ``posture_gym.envs.env``).

Kept for one release so that code written for posture-gym 0.1 runs; importing it warns,
and posture-gym 0.3 removes it.
"""

import warnings

from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.task import check_options, initial_state

__all__ = [
    "FourLinkImpulseEnv",
    "check_options",
    "initial_state",
]

warnings.warn(
    "posture_gym.env is deprecated (removed in posture-gym 0.3); import from posture_gym.envs.env",
    DeprecationWarning,
    stacklevel=2,
)
