"""The external disturbance: a horizontal push at the push point, sustained or instantaneous.

A push is a :class:`PushSpec` everywhere inside posture-gym, from where it enters (a
keyword argument, ``reset(options=...)``, a command-line flag, a TOML file, a recorded
run) to the kernels that simulate it. :meth:`PushSpec.parse` takes every outside form:

* ``{"force": 20.0, "duration": 0.5}``: a horizontal force (N, + toward the toes)
  at the push point (the four-link robot's shoulder) held for ``duration`` seconds
  while the joints are unactuated (the paper's push; ``duration`` defaults to 0.5 s);
* ``{"impulse": 10.0}``: an instantaneous impulse (N*s), ``dq+ = dq- + M^-1 J^T p``;
* ``None`` or ``{}``: no push;
* ``{"kind": "force", "magnitude": 20.0, "duration": 0.5}``: the recorded form
  (:meth:`PushSpec.to_dict`, as ``info["push"]`` and a run's settings hold it).

:meth:`PushSpec.from_text` reads the command line's ``force=20,duration=0.5``. Any
number may instead be a ``(low, high)`` pair, drawn uniformly with the env's
``np_random`` at each reset (randomised pushes for RL). The chain model simulates a
push with :func:`posture_gym.task.post_push` (a compiled kernel), the MuJoCo twin with
:func:`posture_gym.twin.push.push_in_twin`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from posture_gym._checks import is_number

KINDS = ("none", "force", "impulse")
_KEYS = ("force", "duration", "impulse")
_RECORDED_KEYS = ("kind", "magnitude", "duration")
DEFAULT_DURATION = 0.5
"""The duration of a force push that gives none (the paper's 0.5 s)."""
MAX_DURATION = 100.0
"""The longest push, in seconds (a push, not a slope: twenty times the paper's episode)."""
MAX_MAGNITUDE = 1e6
"""The largest push, in N or N s (a 70 kg robot flung at 14 km/s: far past any fall; larger
ones overflow the integrator)."""
Number = float | tuple[float, float]

PUSH_MODES = ("unactuated", "actuated")
"""Two readings of a force push. ``"unactuated"`` (the paper's, the default): the joints
are limp while the force acts and the episode starts when it ends, from the post-push
state. ``"actuated"``: the episode starts before the push and the controller's torques
act while the force is on (a real robot does not go limp when pushed). An impulse is
instantaneous, so it reads the same both ways."""


def acts_during(push_mode: str, push: PushSpec) -> bool:
    """Whether the controller acts during ``push`` in the reading ``push_mode``: a force
    push in the ``"actuated"`` reading (an impulse is instantaneous, so never)."""
    return push_mode == "actuated" and push.kind == "force"


def check_push_mode(push_mode: Any) -> str:
    """``push_mode`` if it is one of :data:`PUSH_MODES`, else a ``ValueError``."""
    if push_mode not in PUSH_MODES:
        raise ValueError(f"push_mode must be one of {list(PUSH_MODES)}, got {push_mode!r}")
    return push_mode


def _number(name: str, value: Any, *, nonnegative: bool = False, maximum: float = MAX_MAGNITUDE) -> Number:
    """A finite number or a ``(low, high)`` pair of them (a range), checked: within
    ``[-maximum, maximum]`` (``[0, maximum]`` if ``nonnegative``)."""
    what = f"push {name} must be a number or a (low, high) pair"
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, (tuple, list, np.ndarray)):
        if len(value) != 2 or not all(is_number(v) for v in value):
            raise ValueError(f"{what}, got {value!r}")
        checked: Number = (_finite(name, value[0]), _finite(name, value[1]))
        if checked[0] > checked[1]:
            raise ValueError(f"push {name} range must be finite with low <= high, got {value!r}")
    elif is_number(value):
        checked = _finite(name, value)
    else:
        raise ValueError(f"{what}, got {value!r}")
    low, high = (checked, checked) if isinstance(checked, float) else checked
    if nonnegative and low < 0:
        raise ValueError(f"push {name} must be >= 0, got {value!r}")
    if max(abs(low), abs(high)) > maximum:
        raise ValueError(f"push {name} must be at most {maximum:g} in size, got {value!r}")
    return checked


def _finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except OverflowError:  # an int past float's range
        v = math.inf
    if not math.isfinite(v):
        raise ValueError(f"push {name} must be a finite number, got {value!r:.40}")
    return v


@dataclass(frozen=True)
class PushSpec:
    """A validated push: its ``kind`` (``"force"``, ``"impulse"`` or ``"none"``), its
    ``magnitude`` (N, or N s) and ``duration`` (s; 0 for an impulse), each a number or a
    ``(low, high)`` range. Build one with :meth:`parse`, :meth:`force`, :meth:`impulse` or
    :meth:`from_text`; equal pushes compare and hash equal."""

    kind: str = "none"
    magnitude: Number = 0.0
    duration: Number = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"push kind must be one of {KINDS}, got {self.kind!r}")
        size = self.kind if self.kind in ("force", "impulse") else "magnitude"
        object.__setattr__(self, "magnitude", _number(size, self.magnitude))
        object.__setattr__(
            self, "duration", _number("duration", self.duration, nonnegative=True, maximum=MAX_DURATION)
        )
        if self.kind != "force" and self.duration != 0.0:
            raise ValueError(f"a push of kind {self.kind!r} has no duration, got {self.duration!r}")
        if self.kind == "none" and self.magnitude != 0.0:
            raise ValueError(f"no push (kind 'none') has no magnitude, got {self.magnitude!r}")

    @classmethod
    def force(cls, force: Number, duration: Number = DEFAULT_DURATION) -> PushSpec:
        """A force ``force`` (N) held for ``duration`` (s)."""
        return cls("force", force, duration)

    @classmethod
    def impulse(cls, impulse: Number) -> PushSpec:
        """An instantaneous impulse (N s)."""
        return cls("impulse", impulse, 0.0)

    @classmethod
    def parse(cls, push: Mapping[str, Any] | PushSpec | None) -> PushSpec:
        """A push from any of its outside forms (module docstring); unknown keys or mixed
        kinds raise ``ValueError``."""
        if isinstance(push, PushSpec):
            return push
        if push is None:
            return cls()
        if not isinstance(push, Mapping):
            raise ValueError(f"push must be a dict like {PAPER_PUSH.to_options()} or None, got {push!r}")
        if "kind" in push:  # the recorded form of a drawn push: info["push"], a run's settings
            return cls._recorded(push)
        unknown = set(push) - set(_KEYS)
        if unknown:
            raise ValueError(f"unknown push option(s) {sorted(unknown)}; expected keys among {_KEYS}")
        if "impulse" in push:
            if "force" in push or "duration" in push:
                raise ValueError("a push is either {'impulse': p} or {'force': f, 'duration': d}, not both")
            return cls.impulse(push["impulse"])
        if "force" in push:
            return cls.force(push["force"], push.get("duration", DEFAULT_DURATION))
        if "duration" in push:
            raise ValueError("push 'duration' given without 'force'")
        return cls()

    @classmethod
    def _recorded(cls, push: Mapping[str, Any]) -> PushSpec:
        if set(push) - set(_RECORDED_KEYS):
            raise ValueError(f"a recorded push has keys {', '.join(_RECORDED_KEYS)}; got {sorted(push)}")
        kind = push["kind"]
        default = DEFAULT_DURATION if kind == "force" else 0.0
        return cls(kind, push.get("magnitude", 0.0), push.get("duration", default))

    @classmethod
    def from_text(cls, text: str) -> PushSpec:
        """A push from ``key=value`` pairs: ``force=20,duration=0.5`` or ``impulse=8``."""
        push: dict[str, float] = {}
        for part in str(text).split(","):
            key, sep, value = part.partition("=")
            try:
                number = float(value)
            except ValueError:
                number = math.nan
            if not sep or not math.isfinite(number) or key.strip() in push:
                raise ValueError(
                    "a push must be key=value pairs like force=20,duration=0.5 or impulse=8, each key "
                    f"once, got {text!r}"
                )
            push[key.strip()] = number
        return cls.parse(push)

    # ------------------------------------------------------------------ forms
    @property
    def is_fixed(self) -> bool:
        """Whether every number is fixed (no ``(low, high)`` range)."""
        return not (isinstance(self.magnitude, tuple) or isinstance(self.duration, tuple))

    def fixed(self, where: str) -> PushSpec:
        """This push, or a ``ValueError`` saying that ``where`` needs fixed numbers."""
        if not self.is_fixed:
            raise ValueError(f"{where} needs a fixed push, not a range; got {self.to_options()}")
        return self

    @property
    def is_push(self) -> bool:
        """Whether the push moves the robot at all (a kind, a non-zero size and, for a force,
        a duration)."""
        if self.kind == "none" or self.magnitude in (0.0, (0.0, 0.0)):
            return False
        return self.kind == "impulse" or self.duration not in (0.0, (0.0, 0.0))

    def to_dict(self) -> dict[str, Any]:
        """The recorded form ``{"kind", "magnitude", "duration"}`` (JSON-ready)."""
        return {"kind": self.kind, "magnitude": _plain(self.magnitude), "duration": _plain(self.duration)}

    def to_options(self) -> dict[str, Any] | None:
        """The form ``reset(options={"push": ...})`` and TOML take: ``{"force", "duration"}``,
        ``{"impulse"}``, or ``None`` for no push."""
        if self.kind == "none":
            return None
        if self.kind == "impulse":
            return {"impulse": _plain(self.magnitude)}
        return {"force": _plain(self.magnitude), "duration": _plain(self.duration)}

    def label(self, exact: bool = False) -> str:
        """``20 N x 0.5 s``, ``impulse 8 N s`` or ``no push``; ``exact``: every digit (so that
        two pushes that differ in the 7th digit stay two)."""

        def f(v: Number) -> str:
            if isinstance(v, tuple):  # a range
                return "-".join(f(x) for x in v)
            return repr(v) if exact else f"{v:g}"

        if self.kind == "none":
            return "no push"
        if self.kind == "impulse":
            return f"impulse {f(self.magnitude)} N s"
        return f"{f(self.magnitude)} N x {f(self.duration)} s"

    def __iter__(self) -> Iterator[str]:
        """Deprecated dict access (see :meth:`keys`)."""
        return iter(self.keys())

    def __contains__(self, key: object) -> bool:
        """Deprecated dict access (see :meth:`keys`)."""
        return key in self.keys()

    def get(self, key: str, default: Any = None) -> Any:
        """Deprecated dict access (see :meth:`keys`)."""
        return self[key] if key in (self.to_options() or {}) else default

    def items(self) -> list[tuple[str, Any]]:
        """Deprecated dict access (see :meth:`keys`)."""
        return [(key, self[key]) for key in self.keys()]

    def keys(self) -> list[str]:
        """Deprecated dict access (``PAPER_PUSH`` was a dict in posture-gym 0.1): the keys of
        :meth:`to_options`, so that ``dict(push)`` and ``push["force"]`` still work until 0.3."""
        warnings.warn(
            "a push is a PushSpec now; read push.magnitude and push.duration, or push.to_options()",
            DeprecationWarning,
            stacklevel=2,
        )
        return list(self.to_options() or {})

    def __getitem__(self, key: str) -> Any:
        """Deprecated dict access (see :meth:`keys`)."""
        options = self.to_options() or {}
        if key not in options:
            raise KeyError(key)
        warnings.warn(
            f"a push is a PushSpec now; push[{key!r}] is push.to_options()[{key!r}]",
            DeprecationWarning,
            stacklevel=2,
        )
        return options[key]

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

    def drawn(self, rng: np.random.Generator) -> PushSpec:
        """One fixed push drawn from this one's ranges (itself if it has none)."""
        if self.is_fixed:
            return self
        magnitude, duration = self.sample(rng)
        return PushSpec(self.kind, magnitude, duration)


def _plain(value: Number) -> float | list[float]:
    return list(value) if isinstance(value, tuple) else value


PAPER_PUSH = PushSpec.force(20.0, 0.5)
"""The paper's push: 20 N at the shoulder for 0.5 s under zero joint torque."""

HELD_OUT_PUSHES: tuple[PushSpec, ...] = (
    *(PushSpec.force(f, d) for f in (10.0, 15.0, 25.0, 30.0) for d in (0.3, 0.7)),
    PushSpec.impulse(4.0),
    PushSpec.impulse(8.0),
)
"""Pushes unlike the paper's and unlike RL training's range (10-30 N for 0.2-0.6 s):
longer and shorter, weaker and stronger, and instantaneous impulses."""
