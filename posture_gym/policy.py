"""Deprecated: ``posture_gym.policy`` moved to :mod:`posture_gym.control.policy` (import from
``posture_gym.control``); ``ILQRPolicy.from_run`` is :func:`posture_gym.tuning.load_policy`.

Kept for one release so that code written for posture-gym 0.1 runs; importing it warns,
and posture-gym 0.3 removes it.
"""

from __future__ import annotations

import warnings
from typing import Any

from posture_gym._deprecation import warn_moved
from posture_gym.control.policy import LOOPS, Plan
from posture_gym.control.policy import ILQRPolicy as _ILQRPolicy
from posture_gym.tuning.runs import load_policy

__all__ = ["LOOPS", "ILQRPolicy", "Plan"]

warn_moved(__name__, "posture_gym.control")


class ILQRPolicy(_ILQRPolicy):
    """:class:`posture_gym.control.ILQRPolicy` with the deprecated :meth:`from_run`."""

    @classmethod
    def from_run(cls, run: Any, name: str, experiment: str = "paper") -> _ILQRPolicy:
        """Deprecated: :func:`posture_gym.tuning.load_policy` (removed in posture-gym 0.3)."""
        warnings.warn(
            "ILQRPolicy.from_run is deprecated; use posture_gym.tuning.load_policy(run, name, experiment)",
            DeprecationWarning,
            stacklevel=2,
        )
        return load_policy(run, name, experiment)
