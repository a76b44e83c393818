"""Deprecated alias of :mod:`posture_gym.control.cost` (removed in posture-gym 0.3)."""

from posture_gym._deprecation import warn_moved
from posture_gym.control.cost import Cost, CostDerivatives, CostTerm, DiagonalQuadratic

__all__ = [
    "Cost",
    "CostDerivatives",
    "CostTerm",
    "DiagonalQuadratic",
]

warn_moved(__name__, "posture_gym.control")
