"""The controller: discrete dynamics, costs, contact constraints, the batched ILQR, its policy and replay.

Read in crocoddyl's order: :mod:`~posture_gym.control.discretization` (the chain as
``x+ = f(x, u)`` with Jacobians), :mod:`~posture_gym.control.cost` (a sum of cost terms),
:mod:`~posture_gym.control.feasibility` (what a real foot can execute, as a cost term and
as constraints), :mod:`~posture_gym.control.ilqr` (the solver),
:mod:`~posture_gym.control.policy` (a plan and the controller that follows it),
:mod:`~posture_gym.control.mpc` (a controller that replans every step),
:mod:`~posture_gym.control.observer` (the push it feels, estimated from its measurements) and
:mod:`~posture_gym.control.replay` (plans replayed in the env's own dynamics).
"""

from posture_gym.control.candidates import Candidates
from posture_gym.control.cost import Cost, CostDerivatives, CostTerm, DiagonalQuadratic
from posture_gym.control.discretization import RK4, SemiImplicitEuler, discretize
from posture_gym.control.feasibility import CONSTRAINTS, Feasibility, FeasibilityPenalty
from posture_gym.control.ilqr import ILQR, ILQRResult
from posture_gym.control.mpc import MPCPolicy
from posture_gym.control.observer import PushObserver
from posture_gym.control.policy import ILQRPolicy, Plan

__all__ = [
    "CONSTRAINTS",
    "ILQR",
    "RK4",
    "Candidates",
    "Cost",
    "CostDerivatives",
    "CostTerm",
    "DiagonalQuadratic",
    "Feasibility",
    "FeasibilityPenalty",
    "ILQRPolicy",
    "ILQRResult",
    "MPCPolicy",
    "Plan",
    "PushObserver",
    "SemiImplicitEuler",
    "discretize",
]
