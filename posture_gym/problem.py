"""Deprecated: ``posture_gym.problem`` moved to :mod:`posture_gym.tuning.problem`
(import from ``posture_gym.tuning``).

Kept for one release so that code written for posture-gym 0.1 runs; importing it warns,
and posture-gym 0.3 removes it.
"""

import warnings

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

warnings.warn(
    "posture_gym.problem is deprecated (removed in posture-gym 0.3); import from posture_gym.tuning",
    DeprecationWarning,
    stacklevel=2,
)
