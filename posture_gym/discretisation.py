"""Deprecated: ``posture_gym.discretisation`` moved to :mod:`posture_gym.control.discretization`
(import from ``posture_gym.control``).

Kept for one release so that code written for posture-gym 0.1 runs; importing it warns,
and posture-gym 0.3 removes it.
"""

import warnings

from posture_gym.control.discretization import (
    RK4,
    SCHEMES,
    ModelDynamics,
    SemiImplicitEuler,
    discretise,
    discretize,
)

__all__ = [
    "RK4",
    "SCHEMES",
    "ModelDynamics",
    "SemiImplicitEuler",
    "discretise",
    "discretize",
]

warnings.warn(
    "posture_gym.discretisation is deprecated (removed in posture-gym 0.3); import from posture_gym.control",
    DeprecationWarning,
    stacklevel=2,
)
