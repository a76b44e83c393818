"""A population of replanning controllers run closed loop together, in the model or the twin.

:func:`~posture_gym.control.replay.replay` replays fixed plans in one compiled call; a
receding-horizon controller (:class:`~posture_gym.control.mpc.MPCPolicy`) chooses each
torque from the state it measures, so its episodes are stepped: every control step is one
batched replan of the whole population and one batched env step (the task kernel of
``FourLinkImpulse-v0``, or the MuJoCo twin through
:func:`~posture_gym.twin.replay.replay_in_twin`). The trajectories are scored exactly as
the plans' replays are.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from posture_gym.control.mpc import MPCPolicy
from posture_gym.control.observer import PushObserver
from posture_gym.model import PlanarChain
from posture_gym.push import PushSpec
from posture_gym.task import BalanceTask, push_force_time
from posture_gym.trajectory import Trajectory


def run_closed_loop(
    model: PlanarChain,
    policy: MPCPolicy,
    x0: NDArray[np.float64],
    steps: int,
    dt: float,
    substeps: int = 1,
    push: PushSpec | None = None,
    sensor_noise: NDArray[np.float64] | None = None,
    torque_delay: int = 0,
    magnitudes: NDArray[np.float64] | None = None,
) -> Trajectory:
    """``steps`` env steps of the robots ``x0`` (P, 2n) under ``policy`` (its batch of P).

    Each step the policy sees every robot's state (plus ``sensor_noise[k]``, (steps, 2n),
    the same for all), its torques act ``torque_delay`` steps later (zero before), and the
    env's step kernel integrates them (RK4, ``substeps`` per ``dt``) with ``push``'s force
    for its first steps when the controller acts in it (``push_mode="actuated"``; each
    robot's own force ``magnitudes`` (P,) if given, for envelopes). A robot
    that falls (the env's fall test) is held where it fell with zero torque, as an episode
    ends there; the trajectory (P, steps + 1, 2n) is scored by
    :func:`~posture_gym.objectives.evaluate` as a replay's is.
    """
    task = BalanceTask.build(model=model, push=None, dt=dt, substeps=substeps)
    x = np.array(x0, dtype=np.float64, ndmin=2)
    P, n = len(x), model.n
    X, U = np.empty((P, steps + 1, 2 * n)), np.zeros((P, steps, n))
    X[:, 0] = x
    down = np.zeros(P, dtype=bool)
    queue: list[NDArray[np.float64]] = [np.zeros((P, n))] * int(torque_delay)
    if push is None:
        force = None
    else:
        size = push.magnitude if magnitudes is None else magnitudes
        force = np.broadcast_to(np.asarray(size, dtype=np.float64), (P,)).copy()
    for k in range(steps):
        seen = x if sensor_noise is None else x + sensor_noise[k]
        queue.append(policy.torque(k, seen))
        tau = np.where(down[:, None], 0.0, queue.pop(0))
        force_time = None if push is None else np.full(P, float(push_force_time(push.duration, dt, k)))
        new, _, fell, _, _ = task.step(x, tau, down, force, force_time)
        x = np.where(down[:, None], x, new)  # a fallen robot stays where it fell
        down |= fell
        X[:, k + 1], U[:, k] = x, tau
    return Trajectory(X, U, dt)


def mpc_settings(settings: Any) -> dict[str, Any]:
    """The receding-horizon settings of an MPC experiment, checked (``horizon`` s,
    ``iterations``, ``period``, ``start_iterations``, ``terminal``, ``observer``: None or
    a :class:`~posture_gym.control.observer.PushObserver`'s fields, True (default) for
    its defaults), with :class:`MPCPolicy`'s defaults for what is left out; unknown keys are a
    ``ValueError``."""
    known = {
        "horizon": 0.5,
        "iterations": 2,
        "period": 1,
        "start_iterations": None,
        "terminal": "lqr",
        "observer": True,
    }
    if settings is None:
        settings = {}
    if not isinstance(settings, dict):
        raise ValueError(f"mpc settings must be a dict of {sorted(known)}, got {settings!r:.60}")
    unknown = sorted(set(settings) - set(known))
    if unknown:
        raise ValueError(f"unknown mpc setting(s) {unknown}; expected among {sorted(known)}")
    out = {**known, **settings}
    observer = PushObserver.parse(out["observer"])
    out["observer"] = None if observer is None else observer.to_dict()
    return out
