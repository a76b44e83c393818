"""Deprecated alias of :mod:`posture_gym.tuning.problem` (removed in posture-gym 0.3)."""

from posture_gym._deprecation import warn_moved
from posture_gym.tuning.problem import (
    EXTRAS,
    FEASIBLE_WEIGHT_UPPER,
    LOWER,
    PAPER_WEIGHT_UPPER,
    SIMULATORS,
    UPPER,
    PostureProblem,
    weight_bounds,
    weight_names,
)

__all__ = [
    "EXTRAS",
    "FEASIBLE_WEIGHT_UPPER",
    "LOWER",
    "PAPER_WEIGHT_UPPER",
    "SIMULATORS",
    "UPPER",
    "PostureProblem",
    "weight_bounds",
    "weight_names",
]

warn_moved(__name__, "posture_gym.tuning")
