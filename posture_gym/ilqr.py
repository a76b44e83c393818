"""Deprecated alias of :mod:`posture_gym.control.ilqr` (removed in posture-gym 0.3)."""

from posture_gym._deprecation import warn_moved
from posture_gym.control.ilqr import (
    BOX_RULES,
    CONVERGED,
    DIVERGED,
    ILQR,
    INITS,
    MAX_ITER,
    STALLED,
    ILQRResult,
)

__all__ = [
    "BOX_RULES",
    "CONVERGED",
    "DIVERGED",
    "ILQR",
    "INITS",
    "MAX_ITER",
    "STALLED",
    "ILQRResult",
]

warn_moved(__name__, "posture_gym.control")
