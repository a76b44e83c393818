"""``PostureProblem``: the paper's multi-objective problem as a vectorised pymoo Problem.

Decision variables: the ``3n`` ILQR weights ``[q_angle (n), q_velocity (n), r_torque (n)]``
of an ``n``-link chain (12 for the paper's robot) within the paper's bounds (angles
[0, 3000], velocities [0, 5], torques [0, 1e-5]);
``Q = Qf = diag(q)``, ``R = diag(r)``. Objectives (minimised): f1 final-angle RMSE (deg),
f2 mean torque (N*m), f3 recovery time (s); see :mod:`posture_gym.objectives`.

``_evaluate`` takes the whole population: one batched ILQR solve from the post-push
state, then the plans replayed in the env's own dynamics (RK4; closed loop by
default), then the objectives on those trajectories. Besides ``F`` each individual
carries ``fell``, ``peak_torque``, ``zmp_excursion``, ``range_excursion_deg`` and
``fall_time`` (``res.pop.get("fell")``), and every evaluation is appended to
``history`` for the run record. A diverging or falling individual gets penalised
objectives and its flag; it never stops the run.

    >>> from pymoo.optimize import minimize
    >>> from optimizers import MQEA
    >>> res = minimize(PostureProblem(), MQEA(), ("n_eval", 550), seed=1)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymoo.core.problem import Problem

from posture_gym.discretisation import discretise
from posture_gym.env import FourLinkImpulseEnv
from posture_gym.ilqr import ILQR
from posture_gym.model import PlanarChain
from posture_gym.objectives import Objectives, evaluate
from posture_gym.policy import LOOPS, Plan
from posture_gym.push import PAPER_PUSH
from posture_gym.replay import replay
from posture_gym.task import build_model

ANGLE_WEIGHT_MAX, VELOCITY_WEIGHT_MAX, TORQUE_WEIGHT_MAX = 3000.0, 5.0, 1e-5
"""The paper's weight bounds (each weight's lower bound is 0)."""


def weight_bounds(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower and upper bounds of the ``3n`` weights of an ``n``-link chain."""
    upper = np.repeat([ANGLE_WEIGHT_MAX, VELOCITY_WEIGHT_MAX, TORQUE_WEIGHT_MAX], n)
    return np.zeros(3 * n), upper


LOWER, UPPER = weight_bounds(4)
EXTRAS = ("fell", "peak_torque", "zmp_excursion", "range_excursion_deg", "fall_time")


class PostureProblem(Problem):
    """Tune the ``3n`` ILQR weights for final-angle error, mean torque and recovery time.

    Args:
        model: the robot, any :class:`PlanarChain` (default the paper's
            :class:`FourLinkModel`: Table I, distal point masses); or ``model_kwargs``.
        push: the disturbance (default: the paper's 20 N for 0.5 s at the shoulder).
        horizon: control steps N (paper: 500 of dt = 0.01 s).
        dt: time step (s); substeps: RK4 steps per dt in the replay.
        max_iter: ILQR iterations per solve (paper: 3); with ``tol``, a
            convergence limit instead.
        tol: stop each solve when its relative cost decrease is below this.
        scheme: the ILQR's discretisation (``"euler"``, as crocoddyl; or ``"rk4"``).
        running_scale, terminal_scale: the cost convention (paper eq. 8: 1 and 2).
        init: the ILQR start (``"hold"``, ``"target"`` or ``"rollout"``).
        box: the ILQR's torque-box rule (``"clamp"`` or ``"qp"``, see :class:`ILQR`).
        loop: ``"closed"`` (planned torque plus feedback) or ``"open"`` replay.
        tolerance_deg: the recovery-time tolerance of f3.
        record_history: keep every evaluated point in ``history``.
    """

    def __init__(
        self,
        model: PlanarChain | None = None,
        push: Mapping[str, Any] | None = PAPER_PUSH,
        horizon: int = 500,
        dt: float = 0.01,
        substeps: int = 1,
        max_iter: int = 3,
        tol: float | None = None,
        scheme: str = "euler",
        running_scale: float = 1.0,
        terminal_scale: float = 2.0,
        init: str = "hold",
        box: str = "clamp",
        loop: str = "closed",
        tolerance_deg: float = 5.0,
        record_history: bool = True,
        model_kwargs: Mapping[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if loop not in LOOPS:
            raise ValueError(f"loop must be one of {LOOPS}, got {loop!r}")
        self.model = build_model(model, model_kwargs or {})
        lower, upper = weight_bounds(self.model.n)
        super().__init__(n_var=3 * self.model.n, n_obj=3, xl=lower, xu=upper, **kwargs)
        env = FourLinkImpulseEnv(model=self.model, push=push, dt=dt, substeps=substeps)
        self.x0, info = env.reset(seed=0)
        self.push = info["push"]
        self.fell_during_push = bool(info["fell_during_push"])
        self.horizon, self.dt, self.substeps = int(horizon), float(dt), int(substeps)
        self.ilqr = ILQR(
            discretise(self.model, dt, scheme),
            horizon=horizon,
            running_scale=running_scale,
            terminal_scale=terminal_scale,
            box=box,
        )
        if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 1):
            raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        self.max_iter, self.tol, self.init, self.loop = int(max_iter), tol, init, loop
        self.tolerance_deg = float(tolerance_deg)
        self.record_history = record_history
        self.history: list[dict[str, NDArray]] = []
        self.settings = {
            "model": self.model.to_dict(),
            "push": self.push,
            "horizon": self.horizon,
            "dt": self.dt,
            "substeps": self.substeps,
            "max_iter": self.max_iter,
            "tol": tol,
            "scheme": scheme,
            "running_scale": running_scale,
            "terminal_scale": terminal_scale,
            "init": init,
            "box": box,
            "loop": loop,
            "tolerance_deg": self.tolerance_deg,
        }

    def simulate(self, weights: NDArray[np.float64]) -> tuple[Objectives, Any, Any]:
        """Solve, replay and score weight vectors (P, 3n): (objectives, ILQR result, trajectory).

        Weights outside the bounds are clipped to them (pymoo's own operators stay
        inside), so one stray individual cannot end a long run; NaN is a ValueError.
        """
        W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        if W.ndim != 2 or W.shape[-1] != self.n_var:
            raise ValueError(f"weights must have shape (P, {self.n_var}), got {W.shape}")
        W = np.clip(W, self.xl, self.xu)
        x0 = np.tile(self.x0, (len(W), 1))
        res = self.ilqr.solve(x0, W, max_iter=self.max_iter, tol=self.tol, init=self.init)
        plan = Plan.from_result(res, self.ilqr.limits, self.loop)
        traj = replay(self.model, plan, x0, self.horizon, self.dt, self.substeps)
        objectives = evaluate(traj, self.model, tolerance_deg=self.tolerance_deg)
        objectives.diverged |= res.diverged
        return objectives, res, traj

    def _evaluate(self, X: NDArray[np.float64], out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        objectives, res, _ = self.simulate(X)
        out["F"] = objectives.F
        for key in EXTRAS:
            out[key] = getattr(objectives, key).astype(np.float64)
        out["ilqr_diverged"] = res.diverged.astype(np.float64)
        if self.record_history:
            self.history.append({"X": X.copy(), "F": objectives.F, **{k: out[k] for k in EXTRAS}})
