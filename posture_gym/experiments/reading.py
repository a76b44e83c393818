"""A reading of the paper: one named set of the choices its text leaves open.

The paper fixes the robot, the push and the optimizer, but not how its ILQR starts, how
many iterations it takes, its cost convention, where the masses sit, how the plan is
replayed, or how exactly f1-f3 are measured. A :class:`Reading` is one answer to each,
as data: it builds the paper experiment's :class:`~posture_gym.tuning.problem.PostureProblem`
(:meth:`Reading.problem`), is recorded in ``run.json``, and reads from and writes to a TOML
file of its fields::

    # my-reading.toml
    name = "short push, mid-link"
    com_fraction = 0.5
    push_duration = 0.1

``posture-gym reproduce --reading NAME_OR_FILE`` runs one end to end; the built-in set is
:data:`BUILT_IN` and :data:`SPACE` lists the values each choice may take in a search
(``posture-gym readings``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from posture_gym._checks import is_integer, is_number
from posture_gym.control.policy import LOOPS
from posture_gym.experiments.toml_files import from_table, loads, read_toml
from posture_gym.objectives import F1_ANGLES, F2_KINDS
from posture_gym.push import PUSH_MODES
from posture_gym.tuning.problem import (
    FEASIBLE_WEIGHT_UPPER,
    PAPER_WEIGHT_UPPER,
    PROBLEM_INITS,
    REPLAYS,
    PostureProblem,
)

COSTS = ("eq8", "dt-scaled")
"""The cost convention: eq. (8) as printed (``0.5 (sum x'Qx + u'Ru) + x_N' Qf x_N``), or
crocoddyl's (the running cost times ``dt``, the terminal one once: ``0.5 x_N' Qf x_N``)."""
SCHEMES = ("euler", "rk4")
F3_ORIGINS = ("control", "push")
CONVERGED_ITERATIONS, CONVERGED_TOL = 30, 1e-6
MAX_ITERATIONS = 100


@dataclass(frozen=True)
class Reading:
    """The paper's open choices, one value each (the defaults are the text's reading).

    Args:
        name, description: what the reading is called and says (free text).
        init: the ILQR start (``"hold"``, ``"target"``, ``"rollout"`` of zero torque,
            ``"gravity"``, ``"lqr"``; :class:`~posture_gym.tuning.problem.PostureProblem`).
        iterations: ILQR iterations per solve (the text: 3); converged: iterate to a
            relative cost decrease of 1e-6 instead (at most ``iterations``).
        line_search: the ILQR's backtracking line search.
        cost: the cost convention, one of :data:`COSTS`.
        weight_upper: the upper bounds of the angle, velocity and torque weights.
        com_fraction: where each point mass sits along its link (1: the distal end).
        push_force, push_duration, push_link: the push (N, s) and the link whose distal
            end it acts on (2: the shoulder, the top of the torso; 3: the hand).
        push_mode: ``"unactuated"`` (control starts after the push) or ``"actuated"``.
        loop: the replay, ``"closed"`` (plan plus feedback) or ``"open"``.
        replay: where the plan is replayed and measured: ``"env"`` (the env's RK4) or
            ``"plan"`` (the ILQR's own model, ``scheme`` at one ``dt``: with ``"euler"``,
            an Euler replay); not with an actuated push.
        scheme: the ILQR's discretisation (``"euler"`` or ``"rk4"``); substeps: RK4 steps
            per control step in the replay; dt: the control step (s).
        horizon: the episode and the plan (s).
        f1_angles, f1_window, f2, f3_velocity: how f1-f3 are read
            (:class:`~posture_gym.objectives.ObjectiveDefinition`; ``f1_window`` equal to
            ``horizon`` is the RMSE over the whole episode); f3_tolerance: the recovery
            band of f3 (degrees); f3_from: ``"control"`` (f3 counts from when control
            starts) or ``"push"`` (from the push's start: an unactuated push's duration
            added).
        feasibility: the contact constraints of a real foot (the feasible experiment).
    """

    name: str = "paper"
    description: str = "the text: distal masses, 20 N x 0.5 s, 3 ILQR iterations, closed loop"
    init: str = "hold"
    iterations: int = 3
    converged: bool = False
    line_search: bool = True
    cost: str = "eq8"
    weight_upper: tuple[float, float, float] = PAPER_WEIGHT_UPPER
    com_fraction: float = 1.0
    push_force: float = 20.0
    push_duration: float = 0.5
    push_link: int = 2
    push_mode: str = "unactuated"
    loop: str = "closed"
    replay: str = "env"
    scheme: str = "euler"
    substeps: int = 1
    dt: float = 0.01
    horizon: float = 5.0
    f1_angles: str = "joint"
    f1_window: float = 0.0
    f2: str = "sum"
    f3_tolerance: float = 5.0
    f3_velocity: float | None = None
    f3_from: str = "control"
    feasibility: bool = False

    def __post_init__(self) -> None:
        """Each field checked; a ``ValueError`` names the first bad one."""
        for key in ("name", "description"):
            if not isinstance(getattr(self, key), str):
                raise ValueError(f"reading {key} must be a string, got {getattr(self, key)!r}")
        for key, kinds in CHOICES.items():
            if getattr(self, key) not in kinds:
                raise ValueError(
                    f"reading {key} must be one of {', '.join(kinds)}, got {getattr(self, key)!r}"
                )
        for key in ("converged", "line_search", "feasibility"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"reading {key} must be true or false, got {getattr(self, key)!r}")
        for key, (low, high) in INTEGER_RANGES.items():
            value = getattr(self, key)
            if not is_integer(value) or not low <= value <= high:
                raise ValueError(f"reading {key} must be an integer in [{low}, {high}], got {_short(value)}")
            object.__setattr__(self, key, int(value))
        for key, (low, high, open_low) in NUMBER_RANGES.items():
            object.__setattr__(self, key, _number(key, getattr(self, key), low, high, open_low))
        upper = self.weight_upper
        if not isinstance(upper, (list, tuple)) or len(upper) != 3:
            raise ValueError(
                f"reading weight_upper must be three numbers (angle, velocity, torque), got {upper!r:.80}"
            )
        bounds = tuple(_number("weight_upper", v, 0.0, 1e12, True) for v in upper)
        object.__setattr__(self, "weight_upper", bounds)
        if self.replay == "plan" and self.push_mode == "actuated":
            raise ValueError("reading replay 'plan' replays after the push; it takes push_mode 'unactuated'")
        if self.f3_velocity is not None:
            object.__setattr__(self, "f3_velocity", _number("f3_velocity", self.f3_velocity, 0.0, 1e6, True))
        steps = self.horizon / self.dt
        if round(steps) < 1 or not math.isclose(round(steps) * self.dt, self.horizon, rel_tol=1e-9):
            raise ValueError(
                f"reading horizon {self.horizon:g} s is not a whole number of dt = {self.dt:g} s"
            )

    # ------------------------------------------------------------ what it builds
    def problem_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :class:`PostureProblem` this reading gives."""
        steps = round(self.horizon / self.dt)
        running, terminal = (1.0, 2.0) if self.cost == "eq8" else (self.dt, 1.0)
        kwargs: dict[str, Any] = {
            "model_kwargs": {"com_fractions": self.com_fraction, "push_link": self.push_link},
            "push": {"force": self.push_force, "duration": self.push_duration},
            "push_mode": self.push_mode,
            "horizon": steps,
            "dt": self.dt,
            "substeps": self.substeps,
            "max_iter": self.iterations,
            "tol": CONVERGED_TOL if self.converged else None,
            "scheme": self.scheme,
            "running_scale": running,
            "terminal_scale": terminal,
            "init": self.init,
            "loop": self.loop,
            "replay": self.replay,
            "line_search": self.line_search,
            "tolerance_deg": self.f3_tolerance,
            "weight_upper": self.weight_upper,
            "objectives": {
                "f1_angles": self.f1_angles,
                "f1_window": self.f1_window,
                "f2": self.f2,
                "f3_velocity": self.f3_velocity,
                "f3_offset": self.push_duration
                if self.f3_from == "push" and self.push_mode == "unactuated"
                else 0.0,
            },
        }
        if self.feasibility:
            kwargs["feasibility"] = True
        return kwargs

    def problem(self, **overrides: Any) -> PostureProblem:
        """The paper experiment's problem under this reading (``overrides`` win)."""
        try:
            return PostureProblem(**{**self.problem_kwargs(), **overrides})
        except ValueError as exc:
            raise ValueError(f"reading {self.name!r}: {exc}") from None

    # ------------------------------------------------------------ as data
    def to_dict(self) -> dict[str, Any]:
        """Every field (JSON-ready; ``weight_upper`` a list)."""
        data = asdict(self)
        data["weight_upper"] = list(self.weight_upper)
        return data

    def choices(self) -> dict[str, Any]:
        """The fields that differ from the text's reading (what makes this one itself)."""
        default, mine = Reading().to_dict(), self.to_dict()
        return {k: v for k, v in mine.items() if k not in ("name", "description") and v != default[k]}

    @classmethod
    def from_dict(cls, data: Any, source: str = "reading") -> Reading:
        """A reading from a dict of its fields (missing ones take the text's values); an
        unknown field or a bad value is a ``ValueError`` naming ``source`` and it."""
        names = [f.name for f in fields(cls)]
        listing = f"the choices: {', '.join(names[2:])}"
        return from_table(cls, data, names, source, "a reading is a table of its choices", "choice", listing)

    def to_toml(self) -> str:
        """The reading as a TOML file (``f3_velocity = None`` is left out: the default)."""
        lines = []
        for key, value in self.to_dict().items():
            if value is None:
                continue
            lines.append(f"{key} = {_toml_value(value)}")
        return "\n".join(lines) + "\n"

    @classmethod
    def from_toml(cls, text: str, source: str = "reading") -> Reading:
        return cls.from_dict(loads(text, source), source)

    @classmethod
    def load(cls, name_or_file: str | Path) -> Reading:
        """A built-in reading by name (:data:`BUILT_IN`), or one read from a TOML file."""
        key = str(name_or_file)
        if key in BUILT_IN:
            return BUILT_IN[key]
        path = Path(key)
        if not path.is_file():
            raise ValueError(
                f"no built-in reading or TOML file {key!r}; the built-in ones: {', '.join(BUILT_IN)}"
            )
        data = read_toml(path, "reading")
        reading = cls.from_dict(data, f"reading file {key}")
        return reading if "name" in data else replace(reading, name=path.stem)


INTEGER_RANGES = {"iterations": (1, MAX_ITERATIONS), "substeps": (1, 100), "push_link": (0, 3)}
"""The integer choices and their ranges (``push_link``: a link of the four-link robot)."""
NUMBER_RANGES = {
    "com_fraction": (0.0, 1.0, True),
    "push_force": (-1e4, 1e4, False),
    "push_duration": (0.0, 60.0, False),
    "dt": (1e-4, 1.0, False),
    "horizon": (0.0, 1000.0, True),
    "f1_window": (0.0, 1000.0, False),
    "f3_tolerance": (0.0, 180.0, True),
}
"""The number choices: ``(low, high, low excluded)``."""


def _short(value: Any) -> str:
    """A value for a message, cut to 40 characters (a 400-digit integer is not a message)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _number(key: str, value: Any, low: float, high: float, open_low: bool) -> float:
    """``value`` as a float within ``[low, high]`` (``(low, high]`` with ``open_low``), or a
    ``ValueError`` naming ``key`` (also for a bool, a string, NaN or an integer too large
    for a float)."""
    bound = f"{'(' if open_low else '['}{low:g}, {high:g}]"
    try:
        number = float(value) if is_number(value) else math.nan
    except OverflowError:
        number = math.nan
    if not math.isfinite(number) or number < low or number > high or (open_low and number == low):
        raise ValueError(f"reading {key} must be a number in {bound}, got {_short(value)}")
    return number


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):  # a JSON string is a TOML basic string (control characters escaped)
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value)) if isinstance(value, float) else repr(int(value))


CHOICES: dict[str, tuple[Any, ...]] = {
    "init": PROBLEM_INITS,
    "cost": COSTS,
    "push_mode": PUSH_MODES,
    "loop": LOOPS,
    "replay": REPLAYS,
    "scheme": SCHEMES,
    "f1_angles": F1_ANGLES,
    "f2": F2_KINDS,
    "f3_from": F3_ORIGINS,
}
"""The choices that take one of a fixed set of words."""


SPACE: dict[str, tuple[Any, ...]] = {
    "init": ("hold", "rollout", "gravity", "lqr"),
    "iterations": (1, 2, 3),
    "line_search": (True, False),
    "cost": COSTS,
    "weight_upper": (PAPER_WEIGHT_UPPER, FEASIBLE_WEIGHT_UPPER),
    "com_fraction": (1.0, 0.5),
    "push_duration": (0.5, 0.1),
    "push_link": (2, 3),
    "push_mode": PUSH_MODES,
    "loop": LOOPS,
    "replay": REPLAYS,
    "scheme": SCHEMES,
    "substeps": (1, 4),
    "dt": (0.01, 0.02),
    "horizon": (5.0, 3.0),
    "f1_angles": F1_ANGLES,
    "f1_window": (0.0, 1.0, 5.0),
    "f2": F2_KINDS,
    "f3_tolerance": (5.0, 2.0),
    "f3_velocity": (None, 5.0),
    "f3_from": F3_ORIGINS,
}
"""The values a search gives each open choice: those the text allows (the first is the
text's own reading). A ``f1_window`` of 5 s (the default horizon) is the RMSE over the whole
episode. 4 x 4 x 3^2 x 2^17 ~ 19 million readings: a search samples them."""


def _built_in() -> dict[str, Reading]:
    """The readings tried by hand, and the closest one a search found."""
    readings = [
        Reading(),
        Reading("one-iteration", "1 ILQR iteration", iterations=1),
        Reading("converged", "converged ILQR", iterations=CONVERGED_ITERATIONS, converged=True),
        Reading("open-loop", "open-loop replay of the planned torques", loop="open"),
        Reading("mid-link-short-push", "mid-link masses, 20 N x 0.1 s", com_fraction=0.5, push_duration=0.1),
        Reading("mid-link", "mid-link masses, 20 N x 0.5 s", com_fraction=0.5),
        Reading(
            "feasible",
            "feasible: contact constraints, torque weights to 1e-2, converged ILQR",
            feasibility=True,
            weight_upper=FEASIBLE_WEIGHT_UPPER,
            iterations=20,
            converged=True,
        ),
        Reading(
            "closest",
            "closest (a search's): f1 over the episode, f2 the torque's integral, f3 from the push",
            init="lqr",
            iterations=2,
            weight_upper=FEASIBLE_WEIGHT_UPPER,
            scheme="rk4",
            dt=0.02,
            f1_angles="absolute",
            f1_window=5.0,
            f2="integral",
            f3_tolerance=2.0,
            f3_velocity=5.0,
            f3_from="push",
        ),
    ]
    return {r.name: r for r in readings}


BUILT_IN: dict[str, Reading] = _built_in()
"""The built-in readings by name (``posture-gym reproduce --reading NAME``)."""
