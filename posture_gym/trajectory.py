"""Trajectories: the states and torques of a batch of robots at steps of ``dt``.

What a replay produces and the objectives read (:mod:`posture_gym.control.replay` for
the chain, :mod:`posture_gym.twin.replay` for the MuJoCo twin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from posture_gym.model import PlanarChain


@dataclass
class Trajectory:
    """States ``x`` (P, T+1, 2n) and applied torques ``u`` (P, T, n) at steps of ``dt``."""

    x: NDArray[np.float64]
    u: NDArray[np.float64]
    dt: float

    @property
    def times(self) -> NDArray[np.float64]:
        return np.arange(self.x.shape[-2]) * self.dt

    def accelerations(self, model: PlanarChain) -> NDArray[np.float64]:
        """Joint accelerations at the start of each step under its torque; (P, T, n)."""
        x, n = self.x[..., :-1, :], model.n
        with np.errstate(all="ignore"):
            return model.forward_dynamics(x[..., :n], x[..., n:], self.u)

    def zmp(self, model: PlanarChain) -> NDArray[np.float64]:
        """Zero-moment point of each step's torque at the step's start state; (P, T)."""
        x, n = self.x[..., :-1, :], model.n
        with np.errstate(all="ignore"):
            return model.torque_zmp(x[..., :n], x[..., n:], self.u)
