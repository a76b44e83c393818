"""Deprecated alias of :mod:`posture_gym.tuning.scenarios` (removed in posture-gym 0.3)."""

from posture_gym._deprecation import warn_moved
from posture_gym.tuning.scenarios import (
    AGGREGATES,
    HELD_OUT_PUSHES,
    MAX_SCENARIOS,
    PAPER_PUSH,
    SCENARIO_SETS,
    Scenario,
    ScenarioSet,
)

__all__ = [
    "AGGREGATES",
    "HELD_OUT_PUSHES",
    "MAX_SCENARIOS",
    "PAPER_PUSH",
    "SCENARIO_SETS",
    "Scenario",
    "ScenarioSet",
]

warn_moved(__name__, "posture_gym.tuning")
