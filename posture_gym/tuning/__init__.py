"""Tuning controllers: the multi-objective problem, scenario sets, scoring, push envelopes and run records."""

from posture_gym.tuning.envelope import capture_impulse, envelope_table, push_envelope, survives
from posture_gym.tuning.problem import (
    FEASIBLE_WEIGHT_UPPER,
    PAPER_WEIGHT_UPPER,
    PostureProblem,
    weight_bounds,
    weight_names,
)
from posture_gym.tuning.runs import RunRecord, load_mpc_policy, load_policy
from posture_gym.tuning.scenarios import SCENARIO_SETS, Scenario, ScenarioSet
from posture_gym.tuning.scoring import run_episode, score, score_scenarios

__all__ = [
    "FEASIBLE_WEIGHT_UPPER",
    "PAPER_WEIGHT_UPPER",
    "SCENARIO_SETS",
    "PostureProblem",
    "RunRecord",
    "Scenario",
    "ScenarioSet",
    "capture_impulse",
    "envelope_table",
    "load_mpc_policy",
    "load_policy",
    "push_envelope",
    "run_episode",
    "score",
    "score_scenarios",
    "survives",
    "weight_bounds",
    "weight_names",
]
