"""Replaying plans in the env's own dynamics, for a whole population at once.

The objectives are measured on what the env would do with a controller, not on
the ILQR's internal (possibly cheaper) discretisation: :func:`replay` integrates the
env's equations (RK4 at the env's ``dt`` and ``substeps``, torque held over a step)
for P robots in one compiled call, with the controls of a
:class:`posture_gym.control.policy.Plan` (closed loop: planned torque plus feedback on the
measured state, clipped). A test checks it against stepping ``FourLinkImpulseEnv``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import integer
from posture_gym.control.discretization import ModelDynamics
from posture_gym.control.policy import Plan
from posture_gym.kernels import integrators as ki
from posture_gym.kernels import kernel_array, threads
from posture_gym.model import PlanarChain
from posture_gym.push import PushSpec
from posture_gym.task import push_force_time
from posture_gym.trajectory import Trajectory


def replay(
    model: PlanarChain,
    plan: Plan,
    x0: NDArray[np.float64],
    steps: int,
    dt: float = 0.01,
    substeps: int = 1,
    sensor_noise: NDArray[np.float64] | None = None,
    torque_delay: int = 0,
    push: PushSpec | None = None,
    magnitudes: ArrayLike | None = None,
) -> Trajectory:
    """Simulate ``steps`` env steps of every robot under ``plan`` from states ``x0`` (P, 2n).

    ``sensor_noise`` (steps, 2n): an error added to the state every robot's feedback
    measures at each step (the same sequence for all, so that they are compared on the
    same noise); ``torque_delay``: the torque computed at step ``k`` acts at step
    ``k + torque_delay`` (zero torque before the first arrives). ``push``: a force push
    the controller acts in (``push_mode="actuated"``), on from step 0 for its duration
    (:func:`~posture_gym.task.push_force_time`), of its own size or ``magnitudes`` (P,).
    """
    d = model.state_dim
    noise = np.zeros((0, d)) if sensor_noise is None else np.asarray(sensor_noise, dtype=np.float64)
    if sensor_noise is not None and noise.shape != (steps, d):
        raise ValueError(f"sensor_noise must have shape ({steps}, {d}), got {noise.shape}")
    integer("torque_delay", torque_delay, minimum=0)
    x0 = np.atleast_2d(np.asarray(x0, dtype=np.float64))
    if x0.shape != (len(plan.x), d):
        raise ValueError(f"x0 must have shape ({len(plan.x)}, {d}) to match the plan, got {x0.shape}")
    P = len(x0)
    force, force_time = _push_schedule(push, magnitudes, P, steps, dt)
    X, U = np.empty((P, steps + 1, d)), np.empty((P, steps, model.n))
    args = (
        model.data,
        kernel_array(x0),
        kernel_array(plan.x, dtype=np.float64),
        kernel_array(plan.u, dtype=np.float64),
        kernel_array(plan.K, dtype=np.float64),
        kernel_array(np.broadcast_to(plan.limits[0], (model.n,)), dtype=np.float64),
        kernel_array(np.broadcast_to(plan.limits[1], (model.n,)), dtype=np.float64),
        plan.loop == "closed",
        dt / substeps,
        int(substeps),
        kernel_array(noise),
        int(torque_delay),
        force,
        force_time,
        X,
        U,
    )
    # every robot is hundreds of steps of work: threads pay from two robots on
    threads.over_rows(ki.tracking_rollout_range, P, args, 2)
    return Trajectory(X, U, dt)


def _push_schedule(
    push: PushSpec | None, magnitudes: ArrayLike | None, P: int, steps: int, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The replay kernel's push: each robot's force (P,) and the seconds of each step the
    force acts in (as many steps as it lasts; none without a force push)."""
    if push is None or push.kind != "force":
        if magnitudes is not None:
            raise ValueError("magnitudes need a force push")
        return np.zeros(P), np.zeros(0)
    force = np.broadcast_to(np.asarray(push.magnitude if magnitudes is None else magnitudes, float), (P,))
    pushed = min(steps, int(np.ceil(push.duration / dt - 1e-9)))
    return kernel_array(force), kernel_array(push_force_time(push.duration, dt, np.arange(pushed)))


def replay_in_plan_model(
    dynamics: ModelDynamics, plan: Plan, x0: NDArray[np.float64], steps: int
) -> Trajectory:
    """Every robot under ``plan`` in the discrete model the ILQR planned with
    (``dynamics.step``: semi-implicit Euler or RK4 at one step of ``dt``), not in the env's
    RK4: the replay a reading of the paper takes when its simulation was its planning model.
    A robot whose state stops being finite stays NaN from there (a diverged replay)."""
    x0 = np.atleast_2d(np.asarray(x0, dtype=np.float64))
    P, d, m = len(x0), dynamics.state_dim, dynamics.control_dim
    X, U = np.full((P, steps + 1, d), np.nan), np.full((P, steps, m), np.nan)
    X[:, 0] = x0
    for k in range(steps):
        live = np.all(np.isfinite(X[:, k]), axis=-1)
        if not live.any():
            break
        rows = np.flatnonzero(live)
        U[rows, k] = plan.torque(k, X[rows, k], rows)
        with np.errstate(all="ignore"):
            X[rows, k + 1] = dynamics.step(X[rows, k], U[rows, k])
    return Trajectory(X, U, dynamics.dt)
