"""The balance task shared by the single and the vector env: settings, reward, fall test, spaces.

The functions work on state components, so the same lines serve one robot
(Python floats, ``math``) and thousands (numpy arrays).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from posture_gym.model import UPRIGHT_STATE, FourLinkModel
from posture_gym.push import PushSpec

TARGET_Q = tuple(float(v) for v in UPRIGHT_STATE[:4])


@dataclass(frozen=True)
class RewardWeights:
    """``r = alive + (1 - alive) exp(-(angle |q - q*|^2 + velocity |dq|^2 + torque |tau / tau_max|^2))``.

    Units: ``angle`` per rad^2, ``velocity`` per (rad/s)^2, ``torque`` per squared
    fraction of the torque limit; ``alive`` in [0, 1] is earned every step that ends
    standing. The reward lies in (alive, 1] while standing (1 is upright, still and
    unforced) and below ``alive`` for the step that falls. The alive part
    makes every step standing worth more than falling, and the weights are gentle
    enough that the shaping term still varies right after the push (with the
    paper's push it starts near 0.02 of its range, not at 1e-6), so that an agent
    feels the way to upright.
    """

    angle: float = 5.0
    velocity: float = 0.1
    torque: float = 0.5
    alive: float = 0.5

    @classmethod
    def parse(cls, value: RewardWeights | Mapping[str, float] | None) -> RewardWeights:
        if value is None:
            return cls()
        if isinstance(value, RewardWeights):
            weights = value
        else:
            names = {f.name for f in fields(cls)}
            unknown = set(value) - names
            if unknown:
                raise ValueError(f"unknown reward weight(s) {sorted(unknown)}; expected {sorted(names)}")
            weights = cls(**{k: float(v) for k, v in value.items()})
        for f in fields(weights):
            v = getattr(weights, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"reward weight {f.name!r} must be finite and >= 0, got {v}")
        if weights.alive > 1:
            raise ValueError(f"reward weight 'alive' must lie in [0, 1], got {weights.alive}")
        return weights


def step_reward(
    q: Sequence[Any],
    dq: Sequence[Any],
    tau_fraction: Sequence[Any],
    w: RewardWeights,
    exp: Any,
    standing: Any = True,
) -> Any:
    """The reward of :class:`RewardWeights` on components (``exp`` is ``math.exp`` or ``np.exp``);
    the alive part only where ``standing`` (a bool, or an array of them)."""
    e0, e1, e2, e3 = q[0] - TARGET_Q[0], q[1] - TARGET_Q[1], q[2] - TARGET_Q[2], q[3] - TARGET_Q[3]
    angle = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
    speed = dq[0] * dq[0] + dq[1] * dq[1] + dq[2] * dq[2] + dq[3] * dq[3]
    u0, u1, u2, u3 = tau_fraction
    effort = u0 * u0 + u1 * u1 + u2 * u2 + u3 * u3
    return w.alive * standing + (1.0 - w.alive) * exp(
        -(w.angle * angle + w.velocity * speed + w.torque * effort)
    )


JOINT_MARGIN_DEG = 10.0
"""How far past its range a joint may go before it counts as a fall. The ranges are a
reading of the paper's garbled table; an aggressive controller overshoots the knee's
-5 degree stop by a degree or two while it recovers perfectly well, and such small
excursions are reported (``range_excursion_deg``), not counted as falls."""


@dataclass(frozen=True)
class FallLimits:
    """What standing means, as Python floats for the per-step check.

    Standing: every joint inside the model's ``joint_ranges`` widened by
    ``joint_margin_deg``, the centre of mass over the foot ``[-foot_heel, foot_toe]``
    and no joint faster than ``max_velocity``.
    """

    heel: float
    toe: float
    low: tuple[float, float, float, float]
    high: tuple[float, float, float, float]
    max_velocity: float

    @classmethod
    def of(
        cls, model: FourLinkModel, max_velocity: float, joint_margin_deg: float = JOINT_MARGIN_DEG
    ) -> FallLimits:
        if not (math.isfinite(max_velocity) and max_velocity > 0):
            raise ValueError(f"max_velocity must be positive and finite, got {max_velocity}")
        if not (math.isfinite(joint_margin_deg) and joint_margin_deg >= 0):
            raise ValueError(f"joint_margin_deg must be finite and >= 0, got {joint_margin_deg}")
        margin = math.radians(joint_margin_deg)
        low = tuple(float(v) - margin for v in model.joint_ranges[:, 0])
        high = tuple(float(v) + margin for v in model.joint_ranges[:, 1])
        return cls(model.foot_heel, model.foot_toe, low, high, float(max_velocity))  # type: ignore[arg-type]

    def standing(self, q: Sequence[Any], dq: Sequence[Any], com_x: Any) -> Any:
        """True while standing (False for any NaN); floats give a bool, arrays an array."""
        lo, hi, v = self.low, self.high, self.max_velocity
        return (
            (com_x >= -self.heel)
            & (com_x <= self.toe)
            & (q[0] >= lo[0])
            & (q[0] <= hi[0])
            & (q[1] >= lo[1])
            & (q[1] <= hi[1])
            & (q[2] >= lo[2])
            & (q[2] <= hi[2])
            & (q[3] >= lo[3])
            & (q[3] <= hi[3])
            & (dq[0] >= -v)
            & (dq[0] <= v)
            & (dq[1] >= -v)
            & (dq[1] <= v)
            & (dq[2] >= -v)
            & (dq[2] <= v)
            & (dq[3] >= -v)
            & (dq[3] <= v)
        )


def observation_bounds(model: FourLinkModel, max_velocity: float) -> tuple[NDArray, NDArray]:
    """Box bounds: joint ranges widened by 1 rad, velocities to twice ``max_velocity``.

    An episode ends when a joint leaves its range (plus the fall margin) or a velocity
    exceeds ``max_velocity``, so every observation returned lies inside these bounds.
    """
    low = np.concatenate([model.joint_ranges[:, 0] - 1.0, np.full(4, -2.0 * max_velocity)])
    high = np.concatenate([model.joint_ranges[:, 1] + 1.0, np.full(4, 2.0 * max_velocity)])
    return low, high


def action_to_torque(action: Any, bound: float, scale: Sequence[float], batch: int | None = None) -> Any:
    """Validate an action and turn it into torques (N*m).

    ``bound`` is the admissible absolute value (1 for normalised actions), ``scale``
    the per-joint factor to N*m. One robot: returns 4 floats. A batch: ``(batch, 4)``.
    Raises ``ValueError`` for a wrong shape, NaN, inf or a value out of range.
    """
    tol = bound * 1e-6
    arr = np.asarray(action, dtype=np.float64)
    if batch is None:
        if arr.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {arr.shape}")
        a0, a1, a2, a3 = arr.tolist()
        lo, hi = -bound - tol, bound + tol
        if not (lo <= a0 <= hi and lo <= a1 <= hi and lo <= a2 <= hi and lo <= a3 <= hi):
            _raise_bad(arr, bound)
        return [a0 * scale[0], a1 * scale[1], a2 * scale[2], a3 * scale[3]]
    if arr.shape != (batch, 4):
        raise ValueError(f"actions must have shape ({batch}, 4), got {arr.shape}")
    if not np.all(np.abs(arr) <= bound + tol):  # False for NaN too
        _raise_bad(arr, bound)
    return arr * np.asarray(scale)


def _raise_bad(arr: NDArray, bound: float) -> None:
    if np.any(np.isnan(arr)):
        raise ValueError(f"action contains NaN: {arr.tolist()}")
    if np.any(np.isinf(arr)):
        raise ValueError(f"action contains inf: {arr.tolist()}")
    raise ValueError(f"action out of range [-{bound:g}, {bound:g}]: max |a| = {np.abs(arr).max():g}")


@dataclass(frozen=True)
class BalanceTask:
    """Everything both envs need besides their state: validated once, at construction."""

    model: FourLinkModel
    push: PushSpec
    dt: float
    substeps: int
    reward_weights: RewardWeights
    limits: FallLimits
    normalize_actions: bool
    terminate_on_zmp: bool

    @classmethod
    def build(
        cls,
        model: FourLinkModel | None,
        model_kwargs: Mapping[str, Any],
        push: Mapping[str, Any] | PushSpec | None,
        dt: float,
        substeps: int,
        normalize_actions: bool,
        reward_weights: RewardWeights | Mapping[str, float] | None,
        max_velocity: float,
        terminate_on_zmp: bool,
    ) -> BalanceTask:
        if model is not None and model_kwargs:
            raise ValueError(
                f"pass either model= or model keyword arguments, not both: {sorted(model_kwargs)}"
            )
        model = model if model is not None else FourLinkModel(**model_kwargs)
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
        if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not normalize_actions and np.ptp(model.torque_limit) > 0:
            raise ValueError("normalize_actions=False needs one torque limit for all joints")
        return cls(
            model,
            PushSpec.parse(push),
            float(dt),
            int(substeps),
            RewardWeights.parse(reward_weights),
            FallLimits.of(model, max_velocity),
            bool(normalize_actions),
            bool(terminate_on_zmp),
        )

    @property
    def action_bound(self) -> float:
        """Largest admissible |action|: 1 when normalised, else the torque limit."""
        return 1.0 if self.normalize_actions else float(self.model.torque_limit.max())

    @property
    def action_scale(self) -> tuple[float, ...]:
        """Per-joint factor from action to N*m."""
        limit = self.model.torque_limit
        return tuple(float(v) for v in (limit if self.normalize_actions else np.ones(4)))

    def action_space(self) -> spaces.Box:
        high = (np.ones(4) if self.normalize_actions else self.model.torque_limit).astype(np.float32)
        return spaces.Box(-high, high, dtype=np.float32)

    def observation_space(self) -> spaces.Box:
        low, high = observation_bounds(self.model, self.limits.max_velocity)
        return spaces.Box(low, high, dtype=np.float64)

    def is_standing(self, state: Sequence[Any], trig: Any = math) -> Any:
        """:meth:`FallLimits.standing` of 8 state components (floats or arrays)."""
        com_x = self.model.com_components(state[:4], trig)[0]
        return self.limits.standing(state[:4], state[4:], com_x)

    def zmp_on_foot(self, zmp: Any) -> Any:
        return (zmp >= -self.model.foot_heel) & (zmp <= self.model.foot_toe)
