"""Deprecated alias of :mod:`posture_gym.tuning.scoring` (removed in posture-gym 0.3)."""

from posture_gym._deprecation import warn_moved
from posture_gym.push import HELD_OUT_PUSHES
from posture_gym.tuning.scoring import PAPER_PUSH, SIMULATORS, run_episode, score, score_scenarios

__all__ = [
    "HELD_OUT_PUSHES",
    "PAPER_PUSH",
    "SIMULATORS",
    "run_episode",
    "score",
    "score_scenarios",
]

warn_moved(__name__, "posture_gym.tuning")
