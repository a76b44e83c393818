"""Replaying plans in the env's own dynamics, for a whole population at once.

The objectives are measured on what the env would do with a controller, not on
the ILQR's internal (possibly cheaper) discretisation: :func:`replay` integrates the
env's equations (RK4 at the env's ``dt`` and ``substeps``, torque held over a step)
for P robots in one batch, with the controls of a :class:`posture_gym.policy.Plan`
(closed loop: planned torque plus feedback on the measured state, clipped).
A test checks it against stepping ``FourLinkImpulseEnv`` itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from posture_gym.discretisation import RK4
from posture_gym.model import FourLinkModel
from posture_gym.policy import Plan


@dataclass
class Trajectory:
    """States ``x`` (P, T+1, 8) and applied torques ``u`` (P, T, 4) at steps of ``dt``."""

    x: NDArray[np.float64]
    u: NDArray[np.float64]
    dt: float

    @property
    def times(self) -> NDArray[np.float64]:
        return np.arange(self.x.shape[-2]) * self.dt

    def accelerations(self, model: FourLinkModel) -> NDArray[np.float64]:
        """Joint accelerations at the start of each step under its torque; (P, T, 4)."""
        x = self.x[..., :-1, :]
        with np.errstate(all="ignore"):
            return model.forward_dynamics(x[..., :4], x[..., 4:], self.u)

    def zmp(self, model: FourLinkModel) -> NDArray[np.float64]:
        """Zero-moment point of each step's torque at the step's start state; (P, T)."""
        x = self.x[..., :-1, :]
        with np.errstate(all="ignore"):
            return model.zmp(x[..., :4], x[..., 4:], self.accelerations(model))


def replay(
    model: FourLinkModel, plan: Plan, x0: NDArray[np.float64], steps: int, dt: float = 0.01, substeps: int = 1
) -> Trajectory:
    """Simulate ``steps`` env steps of every robot under ``plan`` from states ``x0`` (P, 8)."""
    x0 = np.atleast_2d(np.asarray(x0, dtype=np.float64))
    if x0.shape != (len(plan.x), 8):
        raise ValueError(f"x0 must have shape ({len(plan.x)}, 8) to match the plan, got {x0.shape}")
    integrator = RK4(model, dt / substeps)
    X = np.empty((len(x0), steps + 1, 8))
    U = np.empty((len(x0), steps, 4))
    X[:, 0] = x = x0
    with np.errstate(all="ignore"):
        for k in range(steps):
            U[:, k] = u = plan.torque(k, x)
            for _ in range(substeps):
                x = integrator.step(x, u)
            X[:, k + 1] = x
    return Trajectory(X, U, dt)
