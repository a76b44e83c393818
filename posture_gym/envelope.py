"""Push-recovery envelopes: the largest push each controller survives, in the model and the twin.

For controllers (weight vectors) of a :class:`~posture_gym.problem.PostureProblem`,
:func:`push_envelope` bisects, for all of them at once, over the force of a push of
the problem's duration (0.5 s in the paper) or over an instantaneous impulse: at each
step every robot gets its own push, the ILQR plans from its own post-push state (one
batched solve), and the plans are replayed closed loop in the chain model (survives:
does not fall) or in the MuJoCo twin (survives: stands, foot flat and in place).

:func:`capture_impulse` is the linear-inverted-pendulum bound of an ankle strategy on
the foot: the centre of mass at height ``z`` can be stopped over the toe only while its
velocity stays below ``toe sqrt(g / z)``, an impulse of ``m toe sqrt(g / z)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym.objectives import evaluate
from posture_gym.policy import Plan
from posture_gym.problem import PostureProblem
from posture_gym.replay import replay
from posture_gym.task import BalanceTask
from posture_gym.validation import replay_in_twin

KINDS = ("force", "impulse")
SIMULATORS = ("model", "mujoco")


def capture_impulse(problem: PostureProblem) -> float:
    """``m toe sqrt(g / z_com)`` (N s) for the upright robot of ``problem``."""
    model = problem.model
    z = float(model.com(model.upright_q)[1])
    return float(model.total_mass * model.foot_toe * math.sqrt(model.gravity / z))


def survives(
    problem: PostureProblem, weights: NDArray[np.float64], kind: str, magnitudes: ArrayLike, simulator: str
) -> NDArray[np.bool_]:
    """Whether each controller survives its own push ``magnitudes`` (P,) of ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if simulator not in SIMULATORS:
        raise ValueError(f"simulator must be one of {SIMULATORS}, got {simulator!r}")
    W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    P = len(W)
    mags = np.broadcast_to(np.asarray(magnitudes, dtype=np.float64), (P,)).copy()
    duration = float(problem.push.get("duration", 0.5)) if kind == "force" else 0.0
    model = problem.model
    task = BalanceTask.build(model, {}, None, problem.dt, problem.substeps, True, None, 25.0, False)
    x0, fell = task.after_push(np.tile(model.upright_state, (P, 1)), kind, mags, duration)
    res = problem.ilqr.solve(x0, W, max_iter=problem.max_iter, tol=problem.tol, init=problem.init)
    plan = Plan.from_result(res, problem.ilqr.limits, problem.loop)
    if simulator == "model":
        traj = replay(model, plan, x0, problem.horizon, problem.dt, problem.substeps)
        ok = ~evaluate(traj, model, tolerance_deg=problem.tolerance_deg).fell
    else:
        push = {"force": 1.0, "duration": duration} if kind == "force" else {"impulse": 1.0}
        trial = replay_in_twin(model, plan, push, problem.horizon, problem.dt, magnitudes=mags)
        ok = trial.stands
    return ok & ~fell & ~res.diverged


def push_envelope(
    problem: PostureProblem,
    weights: ArrayLike,
    kind: str = "force",
    simulator: str = "model",
    high: float | None = None,
    iterations: int = 7,
) -> NDArray[np.float64]:
    """The largest push (N for ``"force"``, N s for ``"impulse"``) each controller survives,
    to ``high / 2**iterations``; 0 if it does not survive the smallest, ``high`` if it
    survives that (default ``high``: 200 N, or 2.5x :func:`capture_impulse`)."""
    W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    if high is None:
        high = 200.0 if kind == "force" else 2.5 * capture_impulse(problem)
    if not (math.isfinite(high) and high > 0):
        raise ValueError(f"high must be a positive number, got {high!r}")
    if isinstance(iterations, bool) or not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    lo, hi = np.zeros(len(W)), np.full(len(W), float(high))
    top = survives(problem, W, kind, hi, simulator)
    lo[top] = hi[top]
    todo = ~top
    for _ in range(iterations):
        if not todo.any():
            break
        mid = 0.5 * (lo + hi)
        ok = survives(problem, W[todo], kind, mid[todo], simulator)
        rows = np.flatnonzero(todo)
        lo[rows[ok]] = mid[rows[ok]]
        hi[rows[~ok]] = mid[rows[~ok]]
    return lo


def envelope_table(
    problem: PostureProblem, weights: dict[str, ArrayLike], iterations: int = 7, simulators: Any = SIMULATORS
) -> dict[str, dict[str, float]]:
    """``{name: {"force_model", "force_mujoco", "impulse_model", "impulse_mujoco"}}`` for
    the named controllers (one batched bisection per kind and simulator)."""
    names = list(weights)
    W = np.array([np.asarray(weights[k], dtype=np.float64) for k in names])
    out: dict[str, dict[str, float]] = {k: {} for k in names}
    for kind in KINDS:
        for sim in simulators:
            values = push_envelope(problem, W, kind, sim, iterations=iterations)
            for k, v in zip(names, values, strict=True):
                out[k][f"{kind}_{sim}"] = float(v)
    return out
