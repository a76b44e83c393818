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
affine in that force). A measurement counts only while a push at the shoulder explains
most of the velocity error of the last ``window`` steps together (at least ``min_fit``
of its squares, each step fitted with its own force); otherwise the step reads as no
push. A real foot that rocks, or a robot folded by the paper's unactuated push, moves
the joints in patterns a push at the shoulder does not make (measured in the twin: a
fit of 0-0.5 there, 0.99-1.0 under a push, also with masses 10 % off), and sensor noise
in no pattern at all: one noisy step can fit a push by chance (and, differentiated over
10 ms, read as hundreds of newtons), five together hardly ever do. In an episode's first
``window - 1`` steps the pool holds the steps so far, so that a push that starts with the
episode (the actuated reading) is seen at once; there noise passes the gate more often
(about 1 % of steps at 0.05 rad/s, against 0.01 % later). The estimate is
low-pass filtered (``gain`` per step) and clipped (``limit``); the controller then plans
as if it persisted over its horizon (:meth:`~posture_gym.control.ilqr.ILQR.solve`'s
``external_force``).

    >>> import numpy as np
    >>> from posture_gym.control import PushObserver, discretize
    >>> from posture_gym.model import FourLinkModel
    >>> model = FourLinkModel()
    >>> dynamics = discretize(model, 0.01)
    >>> x, tau = model.upright_state[None], np.zeros((1, 4))
    >>> pushed = dynamics.step(x, tau, np.array([[80.0, 0.0]]))
    >>> force, explained, total = PushObserver().measure(dynamics, x, tau, pushed)
    >>> round(float(force[0]), 6), round(float(explained[0] / total[0]), 6)
    (80.0, 1.0)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from posture_gym._checks import finite, integer, positive

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PushObserver:
    """A horizontal force at the push point, estimated every control step.

    Args:
        gain: the low-pass filter's step, in (0, 1]: the estimate moves this fraction of
            the way to each step's measurement (1: the last measurement alone; 0.5, the
            default: a time constant of about two control steps). Measured in the twin
            (``benchmarks/mpc_envelope.py``), the largest 0.5 s push
            :class:`~posture_gym.control.mpc.MPCPolicy` stands on while it acts: 86, 90
            and 94 N with gains 0.1, 0.2 and 0.5, against 74 N without an observer.
        limit: the largest estimate (N), either way.
        min_fit: the least fraction, in [0, 1], of the squared velocity error of the
            last ``window`` steps that a push explains for a measurement to count.
        window: how many steps that fit pools, 1-1000 (1: each step alone).
    """

    gain: float = 0.5
    limit: float = 500.0
    min_fit: float = 0.9
    window: int = 5

    def __post_init__(self) -> None:
        checked = {  # plain Python numbers: the settings go to JSON
            "gain": finite("gain", self.gain, minimum=0.0, maximum=1.0, strict=True),
            "limit": positive("limit", self.limit),
            "min_fit": finite("min_fit", self.min_fit, minimum=0.0, maximum=1.0),
            "window": integer("window", self.window, minimum=1, maximum=1000),
        }
        for name, value in checked.items():
            object.__setattr__(self, name, value)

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

    @staticmethod
    def measure(dynamics: Any, x_prev: Array, tau: Array, x: Array) -> tuple[Array, Array, Array]:
        """One step's measurement for states ``x_prev`` (P, 2n) stepped under the torques
        ``tau`` (P, n) to the measured ``x`` (P, 2n): the horizontal force (P,) at the
        push point under which ``dynamics`` come closest to ``x`` (least squares over the
        joint velocities; 0 where not finite), the squared velocity error it explains
        and the whole squared velocity error (P,)."""
        n = x.shape[-1] // 2
        unit = np.zeros((len(x), 2))
        free = dynamics.step(x_prev, tau, unit)
        unit[:, 0] = 1.0
        per_newton = (dynamics.step(x_prev, tau, unit) - free)[:, n:]
        error = (x - free)[:, n:]
        along = np.einsum("pi,pi->p", per_newton, error)
        size = np.einsum("pi,pi->p", per_newton, per_newton)
        with np.errstate(all="ignore"):
            force = along / size
            explained = along * force
        total = np.einsum("pi,pi->p", error, error)
        ok = np.isfinite(force) & np.isfinite(explained) & np.isfinite(total)
        return np.where(ok, force, 0.0), np.where(ok, explained, 0.0), np.where(ok, total, 0.0)

    def history(self, count: int) -> Array:
        """An empty fit history of ``count`` robots: ``(count, window, 2)``, each step's
        explained and whole squared velocity error."""
        return np.zeros((count, self.window, 2))

    def step(
        self, estimate: Array, history: Array, dynamics: Any, x_prev: Array, tau: Array, x: Array
    ) -> tuple[Array, Array]:
        """The estimates (P,) and fit histories (P, window, 2) after one more step (see
        :meth:`measure`): the step's force counts where the window's pooled fit reaches
        ``min_fit``, else it reads as no push; the estimate is low-pass filtered and clipped."""
        force, explained, total = self.measure(dynamics, x_prev, tau, x)
        history = np.concatenate([history[:, 1:], np.stack([explained, total], axis=-1)[:, None]], axis=1)
        pooled = history.sum(axis=1)
        with np.errstate(all="ignore"):
            fit = np.where(pooled[:, 1] > 0, pooled[:, 0] / pooled[:, 1], 1.0)
        measured = np.where(fit >= self.min_fit, force, 0.0)
        return self.update(estimate, measured), history

    def update(self, estimate: Array, measured: Array) -> Array:
        """The filtered estimate after a step's ``measured`` force, clipped to the limit."""
        return np.clip(estimate + self.gain * (measured - estimate), -self.limit, self.limit)
