"""Deprecated: ``posture_gym.scoring`` moved to :mod:`posture_gym.tuning.scoring`
(import from ``posture_gym.tuning``).

Kept for one release so that code written for posture-gym 0.1 runs; importing it warns,
and posture-gym 0.3 removes it.
"""

import warnings

from posture_gym.push import HELD_OUT_PUSHES
from posture_gym.tuning.scoring import run_episode, score, score_scenarios

__all__ = [
    "HELD_OUT_PUSHES",
    "run_episode",
    "score",
    "score_scenarios",
]

warnings.warn(
    "posture_gym.scoring is deprecated (removed in posture-gym 0.3); import from posture_gym.tuning",
    DeprecationWarning,
    stacklevel=2,
)
