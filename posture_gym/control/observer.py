"""``PushObserver``: the push a replanning controller feels, estimated from what it measures.

A replanning controller (:class:`~posture_gym.control.mpc.MPCPolicy`) plans with the
robot's model, which knows no push. While a force acts on the robot (the ``"actuated"``
reading of :class:`~posture_gym.envs.env.FourLinkImpulseEnv`, where the controller acts
during the push), every plan is made for a robot that is not being pushed, and the
controller answers the push only after it has moved the robot. A disturbance observer,
as the offset-free MPC of process control and the external-force estimators of legged
robots have it, closes that gap: after each control step it compares the state measured
with the one its model predicted from the last state and torque, and takes the
horizontal force at the push point that explains the difference (least squares over the
joint velocities; exact for the semi-implicit Euler model, where the velocities are
affine in that force). A step whose velocity error that force explains poorly (less
than ``min_fit`` of its square, the R^2 of the fit) is read as no push: a real foot that
rocks, or a robot folded by the paper's unactuated push, moves the joints in patterns a
push at the shoulder does not make (measured in the twin: R^2 of 0-0.5 there, 0.99-1.0
under a push, also with masses 10 % off). The estimate is low-pass filtered (``gain``
per step) and clipped (``limit``); the controller then plans as if it persisted over its
horizon (:meth:`~posture_gym.control.ilqr.ILQR.solve`'s ``external_force``).

    >>> import numpy as np
    >>> from posture_gym.control import PushObserver, discretize
    >>> from posture_gym.model import FourLinkModel
    >>> model = FourLinkModel()
    >>> dynamics = discretize(model, 0.01)
    >>> x, tau = model.upright_state[None], np.zeros((1, 4))
    >>> pushed = dynamics.step(x, tau, np.array([[80.0, 0.0]]))
    >>> round(float(PushObserver().measure(dynamics, x, tau, pushed)[0]), 6)
    80.0
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from posture_gym._checks import positive

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PushObserver:
    """A horizontal force at the push point, estimated every control step.

    Args:
        gain: the low-pass filter's step, in (0, 1]: the estimate moves this fraction of
            the way to each step's measurement (1: the last measurement alone; 0.5, the
            default: a time constant of about two control steps). Measured in the twin
            (``benchmarks/mpc_envelope.py``), the largest 0.5 s push
            :class:`~posture_gym.control.mpc.MPCPolicy` stands on while it acts: 88, 90
            and 94 N with gains 0.1, 0.2 and 0.5, against 74 N without an observer.
        limit: the largest estimate (N), either way.
        min_fit: the least fraction of a step's squared velocity error (R^2) that the
            fitted push must explain to count; below it the step counts as no push.
    """

    gain: float = 0.5
    limit: float = 500.0
    min_fit: float = 0.9

    def __post_init__(self) -> None:
        positive("gain", self.gain)
        if self.gain > 1:
            raise ValueError(f"gain must be in (0, 1], got {self.gain:g}")
        positive("limit", self.limit)
        positive("min_fit", self.min_fit, allow_zero=True)
        if self.min_fit > 1:
            raise ValueError(f"min_fit must be in [0, 1], got {self.min_fit:g}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def parse(cls, value: PushObserver | dict[str, Any] | bool | None) -> PushObserver | None:
        """``None``/``False``: no observer; ``True``: the defaults; a dict of fields."""
        if value is None or (isinstance(value, (bool, np.bool_)) and not value):
            return None
        if isinstance(value, (bool, np.bool_)):
            return cls()
        if isinstance(value, PushObserver):
            return value
        if isinstance(value, dict):
            names = sorted(cls.__dataclass_fields__)
            unknown = set(value) - set(names)
            if unknown:
                raise ValueError(f"unknown observer option(s) {sorted(unknown)}; expected {names}")
            return cls(**value)
        raise ValueError(f"observer must be a PushObserver, a dict, True or None, got {value!r:.60}")

    def measure(self, dynamics: Any, x_prev: Array, tau: Array, x: Array) -> Array:
        """The horizontal force (P,) at the push point under which ``dynamics`` step the
        states ``x_prev`` (P, 2n) under the torques ``tau`` (P, n) closest to the measured
        ``x`` (P, 2n), in the least-squares sense over the joint velocities; 0 where it
        explains less than ``min_fit`` of the velocity error."""
        n = x.shape[-1] // 2
        unit = np.zeros((len(x), 2))
        free = dynamics.step(x_prev, tau, unit)
        unit[:, 0] = 1.0
        per_newton = (dynamics.step(x_prev, tau, unit) - free)[:, n:]
        error = (x - free)[:, n:]
        along = np.einsum("pi,pi->p", per_newton, error)
        size = np.einsum("pi,pi->p", per_newton, per_newton)
        with np.errstate(all="ignore"):
            out = along / size
            fit = along**2 / (size * np.einsum("pi,pi->p", error, error))
        return np.where(np.isfinite(out) & (np.nan_to_num(fit, nan=1.0) >= self.min_fit), out, 0.0)

    def update(self, estimate: Array, measured: Array) -> Array:
        """The filtered estimate after a step's ``measured`` force, clipped to the limit."""
        return np.clip(estimate + self.gain * (measured - estimate), -self.limit, self.limit)
