"""The external disturbance: a horizontal push at the shoulder, sustained or instantaneous.

A push is given as a dict, the way ``reset(options=...)`` and env kwargs take it:

* ``{"force": 20.0, "duration": 0.5}``: a horizontal force (N, + toward the toes)
  held for ``duration`` seconds while the joints are unactuated (the paper's push;
  ``duration`` defaults to 0.5 s);
* ``{"impulse": 10.0}``: an instantaneous impulse (N*s), ``dq+ = dq- + M^-1 J^T p``;
* ``None`` or ``{}``: no push.

Any number may instead be a ``(low, high)`` pair, drawn uniformly with the env's
``np_random`` at each reset (randomised pushes for RL).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from posture_gym.model import FourLinkModel

PAPER_PUSH: dict[str, float] = {"force": 20.0, "duration": 0.5}
"""The paper's push: 20 N at the shoulder for 0.5 s under zero joint torque."""

_KEYS = ("force", "duration", "impulse")
Number = float | tuple[float, float]


def _number(name: str, value: Any, *, nonnegative: bool = False) -> Number:
    if isinstance(value, (tuple, list, np.ndarray)):
        if len(value) != 2:
            raise ValueError(f"push {name} must be a number or a (low, high) pair, got {value!r}")
        lo, hi = (float(v) for v in value)
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise ValueError(f"push {name} range must be finite with low <= high, got {value!r}")
        if nonnegative and lo < 0:
            raise ValueError(f"push {name} must be >= 0, got {value!r}")
        return (lo, hi)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"push {name} must be a number or a (low, high) pair, got {value!r}") from None
    if not math.isfinite(v) or (nonnegative and v < 0):
        raise ValueError(f"push {name} must be finite{' and >= 0' if nonnegative else ''}, got {v}")
    return v


@dataclass(frozen=True)
class PushSpec:
    """A validated push description; numbers or ``(low, high)`` ranges."""

    kind: str = "none"  # "force", "impulse" or "none"
    magnitude: Number = 0.0
    duration: Number = 0.0

    @classmethod
    def parse(cls, push: Mapping[str, Any] | PushSpec | None) -> PushSpec:
        """Validate a push dict; unknown keys or mixed kinds raise ``ValueError``."""
        if isinstance(push, PushSpec):
            return push
        if push is None:
            return cls()
        if not isinstance(push, Mapping):
            raise ValueError(f"push must be a dict like {PAPER_PUSH} or None, got {push!r}")
        unknown = set(push) - set(_KEYS)
        if unknown:
            raise ValueError(f"unknown push option(s) {sorted(unknown)}; expected keys among {_KEYS}")
        if "impulse" in push:
            if "force" in push or "duration" in push:
                raise ValueError("a push is either {'impulse': p} or {'force': f, 'duration': d}, not both")
            return cls("impulse", _number("impulse", push["impulse"]), 0.0)
        if "force" in push:
            duration = _number("duration", push.get("duration", PAPER_PUSH["duration"]), nonnegative=True)
            return cls("force", _number("force", push["force"]), duration)
        if "duration" in push:
            raise ValueError("push 'duration' given without 'force'")
        return cls()

    def sample(self, rng: np.random.Generator, size: int | None = None) -> tuple[Any, Any]:
        """Draw ``(magnitude, duration)``: floats, or arrays of ``size`` values."""

        def draw(v: Number) -> Any:
            if isinstance(v, tuple):
                return float(rng.uniform(*v)) if size is None else rng.uniform(v[0], v[1], size)
            return v if size is None else np.full(size, v)

        return draw(self.magnitude), draw(self.duration)


def apply_push(
    model: FourLinkModel,
    x: list[Any],
    kind: str,
    magnitude: Any,
    duration: Any,
    dt: float,
    substeps: int = 1,
    trig: Any = math,
    standing: Callable[[Sequence[Any]], Any] | None = None,
) -> list[Any]:
    """Apply a push to state components ``x`` (8 floats, or 8 arrays of one batch shape).

    A force push integrates RK4 under zero torque for exactly ``duration``
    (whole steps of ``dt / substeps`` then one shorter step), the force acting
    throughout. Arrays of magnitudes and durations push each robot of a batch
    differently. With ``standing`` (state components -> bool or bool array), a
    robot that falls during the push stops there: the returned state is the first
    fallen one, not a tumble through the rest of the push.
    """
    if kind == "none":
        return list(x)
    if kind == "impulse":
        q = np.stack(np.broadcast_arrays(*x[:4]), axis=-1)
        dq = np.stack(np.broadcast_arrays(*x[4:]), axis=-1)
        p = np.stack(np.broadcast_arrays(magnitude, 0.0 * magnitude), axis=-1)
        dq_new = model.apply_impulse(q, dq, p)
        out = list(x[:4]) + [dq_new[..., i] for i in range(4)]
        return [float(v) for v in out] if trig is math else out
    zero = (0.0, 0.0, 0.0, 0.0)
    h = dt / substeps
    n_full = np.floor(np.asarray(duration) / h + 1e-9).astype(int)
    rest = np.asarray(duration) - n_full * h
    state = tuple(x)
    scalar = trig is math
    alive: Any = True
    for k in range(int(np.max(n_full, initial=0)) + 1):
        step = h if k < n_full.max() else rest  # the last, shorter step
        if scalar:
            if float(step) <= 1e-12:
                break
            state = model.rk4_components(state, zero, float(step), magnitude, trig)[0]
            if standing is not None and not standing(state):
                break
        else:
            step = np.where(k < n_full, h, np.where(k == n_full, rest, 0.0)) * alive
            if not np.any(step > 1e-12):
                break
            state = model.rk4_components(state, zero, step, magnitude, trig)[0]
            if standing is not None:
                alive = alive & standing(state)
    return list(state)
