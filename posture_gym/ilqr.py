"""Deprecated: ``posture_gym.ilqr`` moved to :mod:`posture_gym.control.ilqr`
(import from ``posture_gym.control``).

Kept for one release so that code written for posture-gym 0.1 runs; importing it warns,
and posture-gym 0.3 removes it.
"""

import warnings

from posture_gym.control.ilqr import BOX_RULES, CONVERGED, DIVERGED, ILQR, INITS, ILQRResult

__all__ = [
    "BOX_RULES",
    "CONVERGED",
    "DIVERGED",
    "ILQR",
    "INITS",
    "ILQRResult",
]

warnings.warn(
    "posture_gym.ilqr is deprecated (removed in posture-gym 0.3); import from posture_gym.control",
    DeprecationWarning,
    stacklevel=2,
)
