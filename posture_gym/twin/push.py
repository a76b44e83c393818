"""The push in the twin: a horizontal force at the push point, stepped at the control step.

The chain model integrates a push with its own kernel (:func:`posture_gym.task.post_push`);
in the twin the push is physics too, a force on the push link (``xfrc_applied``) while
MuJoCo steps, with the foot free to tip or slide under it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym.control.policy import Plan
from posture_gym.push import PushSpec
from posture_gym.twin.simulator import MuJoCoTwin

IMPULSE_PULSE_S = 0.01
"""An instantaneous impulse is applied in the twin as a force pulse this long (soft
contacts have no instantaneous impulse); the chain model applies it at once."""


def push_in_twin(
    twin: MuJoCoTwin,
    push: PushSpec,
    dt: float,
    magnitudes: ArrayLike | None = None,
    plan: Plan | None = None,
    fallen: Callable[[], NDArray[np.bool_]] | None = None,
) -> tuple[int, NDArray[np.bool_]]:
    """Push every robot of ``twin`` with the fixed ``push``, in control steps of ``dt`` (the
    last one shorter if the duration is not a whole number of them): a force (N) for its
    duration, or an impulse (N s) as a force pulse of :data:`IMPULSE_PULSE_S`, in whole
    MuJoCo steps (at least one) with the force scaled so that force x time is exact.
    ``magnitudes`` (P,) gives each robot a push of its own size (of the same kind and
    duration). The joints are unactuated, or ``plan``'s control law acts from its step 0.
    With ``fallen`` (which robots have fallen, after each step) the push stops once all have.

    Returns the control steps taken and which robots fell during the push.
    """
    P, n = twin.copies, twin.chain.n
    fell = np.zeros(P, dtype=bool)
    if push.kind == "none":
        return 0, fell
    pulse = push.kind == "impulse"
    size = push.magnitude if magnitudes is None else magnitudes
    mags = np.broadcast_to(np.asarray(size, dtype=np.float64), (P,))
    duration = IMPULSE_PULSE_S if pulse else float(push.duration)
    twin.schedule_push(mags, duration, 1 / IMPULSE_PULSE_S if pulse else 1)
    per_control = max(1, round(dt / twin.timestep))
    steps = 0
    while twin.pushing and not fell.all():
        tau = np.zeros((P, n)) if plan is None else plan.torque(steps, twin.chain_state())
        twin.step(tau, min(per_control, twin.push_steps) * twin.timestep)  # the push's steps only
        steps += 1
        if fallen is not None:
            fell |= fallen()
    twin.cancel_push()  # a push stopped where every robot fell
    return steps, fell
