"""Scenario sets: many pushes and robot variations, scored together.

A :class:`Scenario` is one disturbance on one robot: a push (as
:mod:`posture_gym.push` takes it: a sustained force or an instantaneous impulse, fixed
values) at the top of a chosen link (its height: knee, hip or shoulder on the paper's
robot), factors on the robot's link masses and lengths (model error), sensor noise on
the state the feedback measures, and a torque delay of whole steps. The controller does
not know them: :class:`~posture_gym.tuning.problem.PostureProblem` plans with the nominal robot
and replays the plans on each scenario's robot, with its noise and delay. A
:class:`ScenarioSet` is a tuple of scenarios and how each objective is aggregated over
them: ``"mean"``, ``"worst"`` (the largest, every objective being minimised) or a
quantile in (0, 1] (``0.9``: nine scenarios in ten do at least this well).

Named sets (:data:`SCENARIO_SETS`, pass the name):

* ``"paper"``: the paper's push on the nominal robot (the problem without scenarios);
* ``"held-out"``: the ten held-out pushes of ``compare-controllers``
  (:data:`posture_gym.push.HELD_OUT_PUSHES`), nominal robot;
* ``"robust"``: a training set disjoint from the held-out one: pushes of 12-28 N for
  0.4-0.75 s at the shoulder (two long ones: 12 N for 0.75 s, 22 N for 0.65 s), 8 N for
  0.3 s at the hip (4 N for 0.4 s there already folds the unactuated hip past its range)
  and a 6 N s impulse; the paper's push on a torso 20 % heavier, with sensor noise
  (0.005 rad, 0.05 rad/s) and with a 2-step (20 ms) torque delay; 18 N on a robot 10 %
  lighter.

    >>> s = ScenarioSet.parse("robust")
    >>> len(s), s.aggregate
    (10, 'mean')
    >>> ScenarioSet.parse({"scenarios": [{"push": {"impulse": 5.0}}], "aggregate": 0.9}).aggregate
    0.9
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from posture_gym._checks import article, integer, is_number
from posture_gym.model import PlanarChain
from posture_gym.push import HELD_OUT_PUSHES, PAPER_PUSH, PushSpec

AGGREGATES = ("mean", "worst")
MAX_SCENARIOS = 1000


def _scale(name: str, value: Any) -> float | tuple[float, ...]:
    """A positive factor, or one per link."""
    items = value.tolist() if isinstance(value, np.ndarray) else value
    items = items if isinstance(items, (tuple, list)) else [items]
    if not all(is_number(v) for v in items):
        raise ValueError(f"scenario {name} must be a number or one number per link, got {value!r}")
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim > 1 or arr.size == 0 or not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(f"scenario {name} must be finite factors > 0, got {value!r}")
    return float(arr) if arr.ndim == 0 else tuple(arr.tolist())


@dataclass(frozen=True)
class Scenario:
    """One push on one (possibly perturbed) robot.

    Args:
        push: ``{"force": f, "duration": d}``, ``{"impulse": p}`` or ``None`` (fixed
            numbers; ranges belong to RL training, not to a scenario).
        mass_scale: factor on every link mass, or one per link (1.2 = 20 % heavier).
        length_scale: factor on every link length, or one per link.
        push_link: the link whose top the push acts on (``None``: the robot's own, the
            shoulder on the paper's robot; 0 the knee, 1 the hip).
        sensor_noise: standard deviation of the Gaussian error on the measured angles
            (rad) and velocities (rad/s): one number for both, or ``(angle, velocity)``.
        torque_delay: steps between computing a torque and its acting (0: none).
        seed: the noise's seed (the same noise for every individual, so that they are
            compared on equal terms).
        name: a label for reports (default: made from the settings).
    """

    push: PushSpec | Mapping[str, float] | None = PAPER_PUSH
    mass_scale: float | tuple[float, ...] = 1.0
    length_scale: float | tuple[float, ...] = 1.0
    push_link: int | None = None
    sensor_noise: float | tuple[float, float] = 0.0
    torque_delay: int = 0
    seed: int = 0
    name: str = ""

    def __post_init__(self) -> None:
        spec = PushSpec.parse(self.push)
        if not spec.is_fixed:
            raise ValueError(f"a scenario's push must be fixed numbers, not ranges; got {self.push!r}")
        object.__setattr__(self, "push", spec)
        object.__setattr__(self, "mass_scale", _scale("mass_scale", self.mass_scale))
        object.__setattr__(self, "length_scale", _scale("length_scale", self.length_scale))
        object.__setattr__(
            self, "torque_delay", integer("scenario torque_delay", self.torque_delay, minimum=0)
        )
        object.__setattr__(self, "seed", integer("scenario seed", self.seed, minimum=0))
        if self.push_link is not None:
            object.__setattr__(self, "push_link", integer("scenario push_link", self.push_link, minimum=0))
        raw = self.sensor_noise
        if isinstance(raw, np.ndarray):  # (angle, velocity) as an array, as the factors may be
            raw = raw.tolist()
        items = raw if isinstance(raw, (tuple, list)) else [raw]
        numbers = all(is_number(v) for v in items)
        noise = np.asarray(raw if numbers else np.nan, dtype=float)
        if noise.shape not in ((), (2,)) or not np.all(np.isfinite(noise) & (noise >= 0)):
            raise ValueError(
                f"scenario sensor_noise must be one finite std >= 0 or (angle, velocity), got {raw!r}"
            )
        object.__setattr__(self, "sensor_noise", float(noise) if noise.ndim == 0 else tuple(noise.tolist()))
        if not isinstance(self.name, str):
            raise ValueError(f"scenario name must be a string, got {self.name!r}")
        if not self.name:
            object.__setattr__(self, "name", self.describe())

    @property
    def nominal_robot(self) -> bool:
        """Whether the robot is the nominal one (every factor 1, its own push point)."""
        return bool(
            np.all(np.asarray(self.mass_scale) == 1)
            and np.all(np.asarray(self.length_scale) == 1)
            and self.push_link is None
        )

    @property
    def noisy(self) -> bool:
        return bool(np.any(np.asarray(self.sensor_noise) > 0))

    def noise(self, steps: int, n: int) -> NDArray[np.float64] | None:
        """The sensor error ``(steps, 2n)`` of this scenario (``None`` without noise)."""
        if not self.noisy:
            return None
        std = np.repeat(np.broadcast_to(np.asarray(self.sensor_noise, dtype=float), (2,)), n)
        return np.random.default_rng(self.seed).normal(size=(steps, 2 * n)) * std

    def describe(self) -> str:
        push = self.push
        text = f"{push.magnitude:g} N s" if push.kind == "impulse" else push.label()
        for label, value in (("mass", self.mass_scale), ("length", self.length_scale)):
            if np.any(np.asarray(value) != 1):
                text += f", {label} x {value if isinstance(value, float) else list(value)}"
        if self.push_link is not None:
            text += f", at the top of link {self.push_link}"
        if self.noisy:
            text += f", sensor noise {self.sensor_noise}"
        if self.torque_delay:
            text += f", torque delay {self.torque_delay} steps"
        return text

    def robot(self, nominal: PlanarChain) -> PlanarChain:
        """The scenario's robot: ``nominal`` with its masses and lengths scaled."""
        for label, value in (("mass_scale", self.mass_scale), ("length_scale", self.length_scale)):
            if not isinstance(value, float) and len(value) != nominal.n:
                raise ValueError(
                    f"scenario {label} has {len(value)} factors for {article(f'{nominal.n}-link robot')}"
                )
        if self.nominal_robot:
            return nominal
        if self.push_link is not None and self.push_link >= nominal.n:
            raise ValueError(
                f"scenario push_link {self.push_link} is not a link of {article(f'{nominal.n}-link robot')}"
            )
        data = nominal.to_dict()
        data["masses"] = (np.asarray(data["masses"]) * np.asarray(self.mass_scale)).tolist()
        data["lengths"] = (np.asarray(data["lengths"]) * np.asarray(self.length_scale)).tolist()
        if self.push_link is not None:
            data["push_link"] = self.push_link
        try:
            return PlanarChain.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"scenario {self.name!r} makes an unphysical robot: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        def plain(value: Any) -> Any:
            return list(value) if isinstance(value, tuple) else value

        return {
            "push": self.push.to_options(),
            "mass_scale": plain(self.mass_scale),
            "length_scale": plain(self.length_scale),
            "push_link": self.push_link,
            "sensor_noise": plain(self.sensor_noise),
            "torque_delay": self.torque_delay,
            "seed": self.seed,
            "name": self.name,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        if not isinstance(data, Mapping):
            raise ValueError(f"a scenario must be a dict, got {data!r}")
        keys = (
            "push",
            "mass_scale",
            "length_scale",
            "push_link",
            "sensor_noise",
            "torque_delay",
            "seed",
            "name",
        )
        unknown = set(data) - set(keys)
        if unknown:
            raise ValueError(f"unknown scenario key(s) {sorted(unknown)}; expected {', '.join(keys)}")
        return cls(**{"push": PAPER_PUSH, **data})


@dataclass(frozen=True)
class ScenarioSet:
    """Scenarios scored together, and how each objective is aggregated over them.

    Args:
        scenarios: the :class:`Scenario` s (at least one, at most ``MAX_SCENARIOS``).
        aggregate: ``"mean"``, ``"worst"`` (the largest, every objective being
            minimised) or a quantile in (0, 1].

    Raises:
        ValueError: no scenario, too many, or an unknown aggregate.
    """

    scenarios: tuple[Scenario, ...]
    aggregate: str | float = "mean"

    def __post_init__(self) -> None:
        scenarios = tuple(self.scenarios)
        if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
            raise ValueError("a scenario set needs at least one Scenario")
        if len(scenarios) > MAX_SCENARIOS:
            raise ValueError(f"a scenario set has at most {MAX_SCENARIOS} scenarios, got {len(scenarios)}")
        object.__setattr__(self, "scenarios", scenarios)
        agg = self.aggregate
        if isinstance(agg, str):
            if agg not in AGGREGATES:
                raise ValueError(
                    f"aggregate must be one of {AGGREGATES} or a quantile in (0, 1], got {agg!r}"
                )
        elif not is_number(agg):
            raise ValueError(f"aggregate must be one of {AGGREGATES} or a quantile in (0, 1], got {agg!r}")
        elif not (math.isfinite(agg) and 0 < agg <= 1):
            raise ValueError(f"an aggregate quantile must lie in (0, 1], got {agg}")
        else:
            object.__setattr__(self, "aggregate", float(agg))

    def __len__(self) -> int:
        return len(self.scenarios)

    def check_delays(self, steps: int, span: str) -> None:
        """Refuse scenarios whose torque delay is at least ``steps`` (the ``span``: a
        horizon, an episode): such a delay never lets a torque act."""
        late = [sc.name for sc in self.scenarios if sc.torque_delay >= steps]
        if late:
            raise ValueError(f"a torque delay of at least the {span} ({steps} steps) never acts: {late}")

    def reduce(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Aggregate ``(P, S, ...)`` over the scenario axis 1: ``(P, ...)``."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim < 2 or values.shape[1] != len(self):
            raise ValueError(f"expected values of shape (P, {len(self)}, ...), got {values.shape}")
        if self.aggregate == "mean":
            return values.mean(axis=1)
        if self.aggregate == "worst":
            return values.max(axis=1)
        return np.quantile(values, self.aggregate, axis=1)

    def to_dict(self) -> dict[str, Any]:
        return {"scenarios": [s.to_dict() for s in self.scenarios], "aggregate": self.aggregate}

    @classmethod
    def parse(cls, value: ScenarioSet | str | Mapping[str, Any] | Sequence[Any]) -> ScenarioSet:
        """A set from itself, a name in :data:`SCENARIO_SETS`, a dict
        ``{"scenarios": [...], "aggregate": ...}`` or a sequence of scenarios (dicts or
        :class:`Scenario`); anything else a ``ValueError``."""
        if isinstance(value, ScenarioSet):
            return value
        if isinstance(value, str):
            if value not in SCENARIO_SETS:
                raise ValueError(f"unknown scenario set {value!r}; named sets: {', '.join(SCENARIO_SETS)}")
            return SCENARIO_SETS[value]
        if isinstance(value, Mapping):
            unknown = set(value) - {"scenarios", "aggregate"}
            if unknown or "scenarios" not in value:
                raise ValueError(
                    f"a scenario set dict has 'scenarios' (and 'aggregate'), got keys {sorted(value)}"
                )
            return cls._of(value["scenarios"], value.get("aggregate", "mean"))
        if isinstance(value, Sequence):
            return cls._of(value, "mean")
        raise ValueError(f"scenarios must be a set name, a ScenarioSet, a dict or a list, got {value!r}")

    @classmethod
    def _of(cls, items: Any, aggregate: Any) -> ScenarioSet:
        if isinstance(items, (str, bytes)) or not isinstance(items, Sequence):
            raise ValueError(f"'scenarios' must be a list of scenarios, got {items!r}")
        return cls(tuple(s if isinstance(s, Scenario) else Scenario.from_dict(s) for s in items), aggregate)

    def with_aggregate(self, aggregate: str | float) -> ScenarioSet:
        """The same scenarios under another aggregate."""
        return ScenarioSet(self.scenarios, aggregate)


SCENARIO_SETS: dict[str, ScenarioSet] = {
    "paper": ScenarioSet((Scenario(PAPER_PUSH, name="paper push"),)),
    "held-out": ScenarioSet(tuple(Scenario(p) for p in HELD_OUT_PUSHES)),
    "robust": ScenarioSet(
        (
            Scenario({"force": 20.0, "duration": 0.5}),
            Scenario({"force": 12.0, "duration": 0.75}),
            Scenario({"force": 28.0, "duration": 0.4}),
            Scenario({"force": 22.0, "duration": 0.65}),
            Scenario({"impulse": 6.0}),
            Scenario({"force": 20.0, "duration": 0.5}, mass_scale=(1.0, 1.0, 1.2, 1.0)),
            Scenario({"force": 18.0, "duration": 0.55}, mass_scale=0.9),
            Scenario({"force": 8.0, "duration": 0.3}, push_link=1),
            Scenario({"force": 20.0, "duration": 0.5}, sensor_noise=(0.005, 0.05), seed=1),
            Scenario({"force": 20.0, "duration": 0.5}, torque_delay=2),
        )
    ),
}
"""The sets that ship with the package (module docstring)."""
