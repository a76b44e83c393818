"""Deprecated: ``posture_gym.scenarios`` moved to :mod:`posture_gym.tuning.scenarios`
(import from ``posture_gym.tuning``).

Kept for one release so that code written for posture-gym 0.1 runs; importing it warns,
and posture-gym 0.3 removes it.
"""

import warnings

from posture_gym.tuning.scenarios import AGGREGATES, SCENARIO_SETS, Scenario, ScenarioSet

__all__ = [
    "AGGREGATES",
    "SCENARIO_SETS",
    "Scenario",
    "ScenarioSet",
]

warnings.warn(
    "posture_gym.scenarios is deprecated (removed in posture-gym 0.3); import from posture_gym.tuning",
    DeprecationWarning,
    stacklevel=2,
)
