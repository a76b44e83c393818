"""Deprecated alias of :mod:`posture_gym.tuning.problem` (removed in posture-gym 0.3)."""

from posture_gym._deprecation import warn_moved
from posture_gym.tuning.problem import (
    ANGLE_WEIGHT_MAX,
    CONSTRAINTS,
    EXTRAS,
    FEASIBLE_WEIGHT_UPPER,
    INITS,
    LOOPS,
    LOWER,
    MAX_HORIZON,
    MIN_DT,
    PAPER_PUSH,
    PAPER_WEIGHT_UPPER,
    SIMULATORS,
    SLIP_M,
    TIP_DEG,
    TORQUE_WEIGHT_MAX,
    UPPER,
    VELOCITY_WEIGHT_MAX,
    PostureProblem,
    weight_bounds,
    weight_names,
)

__all__ = [
    "ANGLE_WEIGHT_MAX",
    "CONSTRAINTS",
    "EXTRAS",
    "FEASIBLE_WEIGHT_UPPER",
    "INITS",
    "LOOPS",
    "LOWER",
    "MAX_HORIZON",
    "MIN_DT",
    "PAPER_PUSH",
    "PAPER_WEIGHT_UPPER",
    "SIMULATORS",
    "SLIP_M",
    "TIP_DEG",
    "TORQUE_WEIGHT_MAX",
    "UPPER",
    "VELOCITY_WEIGHT_MAX",
    "PostureProblem",
    "weight_bounds",
    "weight_names",
]

warn_moved(__name__, "posture_gym.tuning")
