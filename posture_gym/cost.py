"""Deprecated: ``posture_gym.cost`` moved to :mod:`posture_gym.control.cost`
(import from ``posture_gym.control``).

Kept for one release so that code written for posture-gym 0.1 runs; importing it warns,
and posture-gym 0.3 removes it.
"""

import warnings

from posture_gym.control.cost import Cost, CostDerivatives, CostTerm, DiagonalQuadratic

__all__ = [
    "Cost",
    "CostDerivatives",
    "CostTerm",
    "DiagonalQuadratic",
]

warnings.warn(
    "posture_gym.cost is deprecated (removed in posture-gym 0.3); import from posture_gym.control",
    DeprecationWarning,
    stacklevel=2,
)
