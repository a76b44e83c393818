"""Deprecated alias of :mod:`posture_gym.control.policy` (removed in posture-gym 0.3).

Importing it also gives :class:`~posture_gym.control.ILQRPolicy` back its 0.1 classmethod
``from_run``, now :func:`posture_gym.tuning.load_policy`: the class stays the same object
(policies compare, ``isinstance`` and pickle as ``posture_gym.control.policy.ILQRPolicy``).
"""

from __future__ import annotations

import warnings
from typing import Any

from posture_gym._deprecation import warn_moved
from posture_gym.control.policy import LOOPS, ILQRPolicy, Plan
from posture_gym.tuning.runs import load_policy

__all__ = ["LOOPS", "ILQRPolicy", "Plan"]

warn_moved(__name__, "posture_gym.control")


def _from_run(cls: type[ILQRPolicy], run: Any, name: str, experiment: str = "paper") -> ILQRPolicy:
    """Deprecated: :func:`posture_gym.tuning.load_policy` (removed in posture-gym 0.3)."""
    warnings.warn(
        "ILQRPolicy.from_run is deprecated; use posture_gym.tuning.load_policy(run, name, experiment)",
        DeprecationWarning,
        stacklevel=2,
    )
    return load_policy(run, name, experiment)


ILQRPolicy.from_run = classmethod(_from_run)  # type: ignore[attr-defined]
