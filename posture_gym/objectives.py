"""The paper's three objectives (eq. 15) and the extra metrics, from trajectories.

For trajectories of P robots of an ``n``-link chain (states (P, T+1, 2n), torques
(P, T, n), step ``dt``):

* ``f1``: RMSE of the ``n`` joint angles at the final step against the upright
  target ``q*`` (the chain's ``upright_q``), in degrees: ``sqrt(mean_i (q_i(T) - q*_i)^2)``.
* ``f2``: mean applied torque, N*m: the sum over joints of ``|tau|``, averaged over
  the T steps.
* ``f3``: recovery time, s: the first time after which every joint angle stays
  within ``tolerance_deg`` of the target until the end; ``T * dt`` if never.

Other readings of the paper's f1-f3 (its text leaves them open) are an
:class:`ObjectiveDefinition`: f1 of the absolute link angles, or the RMSE over the last
``f1_window`` seconds; f2 the mean over joints or the RMS; f3 also asking the joint speeds
to settle. The default definition is the one above.

Extras: ``peak_torque`` (N*m), ``zmp_excursion`` (m the zero-moment point strays
outside the foot, 0 if never), ``range_excursion_deg`` (how far a joint went past its
range, 0 if never), ``fell`` (the env's fall: a joint more than 10 degrees past its
range, the centre of mass off the foot, a joint faster than ``max_velocity``, or a
state that stopped being finite),
``fall_time`` (s, NaN if standing) and ``diverged`` (non-finite states).

A fallen or diverged rollout gets finite, clearly worse objectives and its flag:
``f1 = 180`` degrees, ``f2 = the sum of the torque limits`` (the largest mean torque
possible) and ``f3 = T dt + (T dt - fall_time)``, so that a later fall ranks better
than an earlier one. Never NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from posture_gym.model import PlanarChain
from posture_gym.task import FallLimits, standing
from posture_gym.trajectory import Trajectory

FALL_F1_DEG = 180.0
F1_ANGLES = ("joint", "absolute")
"""f1 of the joint angles (relative, as the state holds them) or of the links' absolute angles."""
F2_KINDS = ("sum", "mean", "rms", "integral")
"""The kinds of f2, in order, the time mean of the sum over joints of ``|tau|``, of their
mean, the RMS ``sqrt(mean_t sum_i tau_i^2)``, or the integral ``sum_t sum_i |tau_i| dt``
(N m s)."""


@dataclass(frozen=True)
class ObjectiveDefinition:
    """How f1-f3 are read off a trajectory (the defaults are the module docstring's).

    Args:
        f1_angles: ``"joint"`` (the state's relative angles) or ``"absolute"`` (each
            link's angle from the horizontal, the running sum of the joint angles).
        f1_window: seconds before the end over which f1's RMSE runs, over time and
            joints (0: the final sample alone).
        f2: ``"sum"``, ``"mean"``, ``"rms"`` or ``"integral"`` (see :data:`F2_KINDS`).
        f3_velocity: with a number (deg/s), f3 also waits for every joint speed to stay
            under it; ``None``: angles only.
        f3_offset: seconds added to f3 (the time before the trajectory starts that a
            reading counts, e.g. the push's duration when f3 counts from the push's start).
    """

    f1_angles: str = "joint"
    f1_window: float = 0.0
    f2: str = "sum"
    f3_velocity: float | None = None
    f3_offset: float = 0.0

    def __post_init__(self) -> None:
        for name, value, kinds in (("f1_angles", self.f1_angles, F1_ANGLES), ("f2", self.f2, F2_KINDS)):
            if value not in kinds:
                raise ValueError(f"{name} must be one of {', '.join(kinds)}, got {value!r}")
        object.__setattr__(self, "f1_window", _seconds("f1_window", self.f1_window, "finite and >= 0 s"))
        object.__setattr__(self, "f3_offset", _seconds("f3_offset", self.f3_offset, "finite and >= 0 s"))
        if self.f3_velocity is not None:
            v = _seconds("f3_velocity", self.f3_velocity, "a positive number of deg/s or None")
            if v == 0:
                raise ValueError(
                    f"f3_velocity must be a positive number of deg/s or None, got {self.f3_velocity!r}"
                )
            object.__setattr__(self, "f3_velocity", v)

    @classmethod
    def parse(cls, value: ObjectiveDefinition | dict[str, Any] | None) -> ObjectiveDefinition:
        """A definition from itself, a dict of its fields (as :meth:`to_dict` gives) or None
        (the default); an unknown field is a ``ValueError`` naming it."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if not isinstance(value, dict):
            raise ValueError(f"objectives must be a dict of {', '.join(cls.fields())}, got {value!r}")
        unknown = sorted(set(value) - set(cls.fields()))
        if unknown:
            raise ValueError(f"unknown objectives field {unknown[0]!r} (expected {', '.join(cls.fields())})")
        return cls(**value)

    @staticmethod
    def fields() -> tuple[str, ...]:
        return tuple(f.name for f in fields(ObjectiveDefinition))

    def to_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.fields()}


@dataclass
class Objectives:
    """Per-robot objectives and metrics, each an array of shape (P,)."""

    f1: NDArray[np.float64]
    f2: NDArray[np.float64]
    f3: NDArray[np.float64]
    peak_torque: NDArray[np.float64]
    zmp_excursion: NDArray[np.float64]
    range_excursion_deg: NDArray[np.float64]
    fell: NDArray[np.bool_]
    fall_time: NDArray[np.float64]
    diverged: NDArray[np.bool_]

    @property
    def F(self) -> NDArray[np.float64]:
        """``[f1, f2, f3]`` stacked: (P, 3), for pymoo."""
        return np.column_stack([self.f1, self.f2, self.f3])

    def row(self, i: int) -> dict[str, Any]:
        """Robot ``i``'s values as plain Python numbers (for reports and JSON)."""
        return {f.name: getattr(self, f.name)[i].item() for f in fields(self)}


def _seconds(name: str, value: Any, what: str) -> float:
    """A non-negative finite number (numpy scalars too) as a float, or a ``ValueError``."""
    try:
        number = float(value) if isinstance(value, (int, float, np.integer, np.floating)) else np.nan
    except OverflowError:
        number = np.nan
    if isinstance(value, (bool, np.bool_)) or not (np.isfinite(number) and number >= 0):
        raise ValueError(f"{name} must be {what}, got {repr(value)[:40]}")
    return number


def _readings(
    err: NDArray[np.float64],
    x: NDArray[np.float64],
    u: NDArray[np.float64],
    dt: float,
    tolerance_deg: float,
    d: ObjectiveDefinition,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """f1, f2 and where f3's tolerance holds, (P, T+1), under definition ``d``."""
    n = err.shape[-1]
    angles = np.cumsum(err, axis=-1) if d.f1_angles == "absolute" else err
    last = round(d.f1_window / dt) + 1
    f1 = np.sqrt(np.mean(angles[:, -last:] ** 2, axis=(-1, -2)))
    if d.f2 == "sum":
        f2 = np.abs(u).sum(axis=-1).mean(axis=-1)
    elif d.f2 == "mean":
        f2 = np.abs(u).mean(axis=-1).mean(axis=-1)
    elif d.f2 == "rms":
        f2 = np.sqrt((u**2).sum(axis=-1).mean(axis=-1))
    else:
        f2 = np.abs(u).sum(axis=(-1, -2)) * dt
    within = np.all(np.abs(err) <= tolerance_deg, axis=-1)  # (P, T+1)
    if d.f3_velocity is not None:
        within &= np.all(np.abs(np.rad2deg(x[..., n:])) <= d.f3_velocity, axis=-1)
    return f1, f2, within


def _worst_f2(limits: NDArray[np.float64], d: ObjectiveDefinition, horizon: float) -> float:
    """The largest f2 of definition ``d`` (every torque at its limit): a fall's f2."""
    worst = {"sum": limits.sum(), "mean": limits.mean(), "rms": np.sqrt((limits**2).sum())}
    return float(worst.get(d.f2, limits.sum() * horizon))


def evaluate(
    trajectory: Trajectory,
    model: PlanarChain,
    tolerance_deg: float = 5.0,
    max_velocity: float = 25.0,
    definition: ObjectiveDefinition | None = None,
) -> Objectives:
    """Objectives of each robot's trajectory (see module docstring for definitions;
    ``definition`` another reading of them, default the paper's text)."""
    if not (np.isfinite(tolerance_deg) and tolerance_deg > 0):
        raise ValueError(f"tolerance_deg must be positive, got {tolerance_deg}")
    x, u, dt = np.asarray(trajectory.x), np.asarray(trajectory.u), trajectory.dt
    n, d = model.n, model.state_dim
    if x.ndim == 2:  # one robot: (T+1, 2n) and (T, n)
        x, u = x[None], u[None]
    if x.ndim != 3 or x.shape[-1] != d or u.shape[:-1] != (x.shape[0], x.shape[1] - 1) or u.shape[-1] != n:
        raise ValueError(
            f"expected states (P, T+1, {d}) and torques (P, T, {n}), got {x.shape} and {u.shape}"
        )
    steps = u.shape[1]
    horizon = steps * dt
    with np.errstate(all="ignore"):
        err = np.rad2deg(x[..., :n] - model.upright_q)
        d = definition or ObjectiveDefinition()
        f1, f2, within = _readings(err, x, u, dt, tolerance_deg, d)
        stays = np.flip(np.logical_and.accumulate(np.flip(within, -1), axis=-1), -1)
        f3 = np.where(stays.any(-1), np.argmax(stays, axis=-1) * dt, horizon) + d.f3_offset
        peak = np.abs(u).max(axis=(-1, -2))
        zmp = trajectory.zmp(model) if x.shape[0] else np.zeros((0, steps))
        outside = np.maximum(np.maximum(-model.foot_heel - zmp, zmp - model.foot_toe), 0.0)
        excursion = np.where(np.isfinite(outside), outside, np.inf).max(axis=-1)
        lo, hi = model.joint_ranges[:, 0], model.joint_ranges[:, 1]
        past = np.maximum(np.maximum(lo - x[..., :n], x[..., :n] - hi), 0.0)
        range_excursion = np.rad2deg(np.where(np.isfinite(past), past, np.inf).max(axis=(-1, -2)))
        upright = standing(model, FallLimits.of(model, max_velocity), x)  # False for non-finite states
    diverged = ~np.all(np.isfinite(x), axis=(-1, -2))
    fell = ~np.all(upright, axis=-1)
    fall_time = np.where(fell, np.argmin(upright, axis=-1) * dt, np.nan)
    bad = fell | diverged | ~np.isfinite(f1) | ~np.isfinite(f2)
    f1 = np.where(bad, FALL_F1_DEG, f1)
    f2 = np.where(bad, _worst_f2(model.torque_limits, d, horizon), f2)
    f3 = np.where(bad, horizon + (horizon - np.nan_to_num(fall_time, nan=0.0)), f3)
    peak = np.where(np.isfinite(peak), peak, float(model.torque_limits.max()))
    excursion = np.where(np.isfinite(excursion), excursion, 1e3)
    range_excursion = np.where(np.isfinite(range_excursion), range_excursion, 360.0)
    return Objectives(f1, f2, f3, peak, excursion, range_excursion, fell | diverged, fall_time, diverged)
