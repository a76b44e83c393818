"""Deprecated alias of :mod:`posture_gym.control.discretization` (removed in posture-gym 0.3)."""

from posture_gym._deprecation import warn_moved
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

warn_moved(__name__, "posture_gym.control")
