"""The external disturbance: a horizontal push at the push point, sustained or instantaneous.

A push is given as a dict, the way ``reset(options=...)`` and env kwargs take it:

* ``{"force": 20.0, "duration": 0.5}``: a horizontal force (N, + toward the toes)
  at the push point (the four-link robot's shoulder) held for ``duration`` seconds
  while the joints are unactuated (the paper's push; ``duration`` defaults to 0.5 s);
* ``{"impulse": 10.0}``: an instantaneous impulse (N*s), ``dq+ = dq- + M^-1 J^T p``;
* ``None`` or ``{}``: no push.

Any number may instead be a ``(low, high)`` pair, drawn uniformly with the env's
``np_random`` at each reset (randomised pushes for RL). The simulation of a push is
:meth:`posture_gym.task.BalanceTask.after_push` (a compiled kernel).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

PAPER_PUSH: dict[str, float] = {"force": 20.0, "duration": 0.5}
"""The paper's push: 20 N at the shoulder for 0.5 s under zero joint torque."""

_KEYS = ("force", "duration", "impulse")
Number = float | tuple[float, float]


def _number(name: str, value: Any, *, nonnegative: bool = False) -> Number:
    items = value if isinstance(value, (tuple, list, np.ndarray)) else [value]
    if any(isinstance(v, (bool, np.bool_, str, bytes)) for v in np.ravel(np.asarray(items, dtype=object))):
        raise ValueError(f"push {name} must be a number or a (low, high) pair, got {value!r}")
    if isinstance(value, (tuple, list, np.ndarray)):
        if len(value) != 2:
            raise ValueError(f"push {name} must be a number or a (low, high) pair, got {value!r}")
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(f"push {name} range must be two numbers, got {value!r}") from None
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
        if "kind" in push:  # the recorded form of a drawn push: info["push"], a run's settings
            return cls._recorded(push)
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

    @classmethod
    def _recorded(cls, push: Mapping[str, Any]) -> PushSpec:
        if set(push) - {"kind", "magnitude", "duration"}:
            raise ValueError(f"a recorded push has keys kind, magnitude, duration; got {sorted(push)}")
        kind = push["kind"]
        if kind == "none":
            return cls()
        if kind == "impulse":
            return cls.parse({"impulse": push.get("magnitude")})
        if kind == "force":
            return cls.parse({"force": push.get("magnitude"), "duration": push.get("duration", 0.5)})
        raise ValueError(f"push kind must be 'force', 'impulse' or 'none', got {kind!r}")

    def sample(self, rng: np.random.Generator, size: int | None = None) -> tuple[Any, Any]:
        """Draw ``(magnitude, duration)``: floats, or arrays of ``size`` values.

        The random parts of each push are drawn together, push after push (magnitude
        then duration), so that ``size`` pushes from one generator are the pushes that
        ``size`` draws of one push in turn would give.
        """
        ranges = [v for v in (self.magnitude, self.duration) if isinstance(v, tuple)]
        u = rng.random((1 if size is None else size, len(ranges)))
        drawn, col = [], 0
        for v in (self.magnitude, self.duration):
            if isinstance(v, tuple):
                value = v[0] + (v[1] - v[0]) * u[:, col]
                col += 1
            else:
                value = np.full(len(u), v)
            drawn.append(float(value[0]) if size is None else value)
        return drawn[0], drawn[1]
