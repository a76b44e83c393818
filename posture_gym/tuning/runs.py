"""Run records (``run.json`` of ``posture-gym reproduce``): their experiments and controllers.

A record holds one or more *experiments*, each the settings of a
:class:`~posture_gym.tuning.problem.PostureProblem` and PSSA's selected weights:
``"paper"`` (the paper-faithful one; also the record's top-level ``settings`` and
``selections``), ``"one_iteration"`` (the same with 1 ILQR iteration) and
``"feasible"`` (contact constraints, wider weight bounds, converged ILQR). A record
rebuilds each experiment's robot, problem and controllers::

    >>> run = RunRecord.load("docs/reproduction/run.json")          # doctest: +SKIP
    >>> policy = run.policy("Case 1 (belief)", experiment="feasible")  # doctest: +SKIP

Anything missing or malformed is a ``ValueError`` whose message names the record (and
the experiment and controller concerned), in one line; so is a record written by a newer
posture-gym than this one, or one with a setting this one does not know.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym._checks import is_integer, is_number, known, real
from posture_gym._version import __version__
from posture_gym.control.mpc import MPCPolicy
from posture_gym.control.policy import ILQRPolicy
from posture_gym.tuning.problem import PostureProblem

PAPER = "paper"
SETTING_KEYS = (
    "model", "push", "horizon", "dt", "substeps", "max_iter", "tol", "scheme", "running_scale",
    "terminal_scale", "init", "box", "loop", "tolerance_deg", "weight_upper", "feasibility",
    "simulator", "scenarios", "push_mode", "controller", "mpc", "line_search", "objectives", "replay",
)  # fmt: skip
"""The settings of an experiment: what ``PostureProblem.settings`` records and
:meth:`PostureProblem.from_settings` reads."""
OLDER_SETTING_KEYS = ("ilqr_iterations",)
"""Settings of records older than 0.1 (``max_iter`` once was ``ilqr_iterations``): not
unknown, refused for what they lack."""


def _release(version: str) -> tuple[int, ...] | None:
    """The release numbers of a version string (``"0.2.0rc1"`` -> ``(0, 2, 0)``), or None."""
    match = re.match(r"\d+(\.\d+)*", version.strip()) if isinstance(version, str) else None
    return None if match is None else tuple(int(part) for part in match.group().split("."))


def _check_version(data: dict[str, Any], source: str) -> None:
    """A record written by a newer posture-gym is refused: this one may misread it. Records
    without a version (hand-made, or older than the versions' record) load."""
    versions = data.get("versions")
    if versions is None:
        return
    if not isinstance(versions, dict):
        raise ValueError(f"{source}: 'versions' must map packages to versions, got {versions!r:.60}")
    written = versions.get("posture-gym")
    if written is None:
        return
    release = _release(written)
    if release is None:
        raise ValueError(f"{source}: 'versions' records posture-gym {written!r:.40}, which is no version")
    if release > (_release(__version__) or ()):
        raise ValueError(
            f"{source}: written by posture-gym {written}, newer than this one ({__version__}); "
            "read it with that version"
        )


def _too_large(value: Any) -> int | None:
    """The first integer in ``value`` (nested dicts and lists) past a float's range, or None."""
    todo = [value]
    while todo:
        v = todo.pop()
        if isinstance(v, (dict, list)):
            todo += reversed(list(v.values()) if isinstance(v, dict) else v)
        elif is_integer(v) and not math.isfinite(real("value", v)):
            return int(v)
    return None


@dataclass
class RunRecord:
    """A loaded run record; ``source`` names it in error messages."""

    data: dict[str, Any]
    source: str
    _robots: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, run: str | Path | Mapping[str, Any] | RunRecord) -> RunRecord:
        """Read a record from a path, or take an already loaded one."""
        if isinstance(run, RunRecord):
            return run
        if isinstance(run, Mapping):
            return cls._checked(dict(run), "the run record")
        if not isinstance(run, (str, Path)):
            raise ValueError(
                f"a run record is a path to run.json or its loaded dict, got {type(run).__name__}"
            )
        path = Path(run)
        if not path.is_file():
            raise ValueError(f"no run record at {path}")
        try:
            data = json.loads(path.read_text(encoding="utf-8-sig"))  # a BOM is no error
        except (ValueError, RecursionError) as exc:  # not JSON, not UTF-8, or too deep
            raise ValueError(f"{path} is not a posture-gym run record (not JSON: {exc})") from None
        return cls._checked(data, str(path))

    @classmethod
    def _checked(cls, data: Any, source: str) -> RunRecord:
        if not isinstance(data, dict) or not ("settings" in data and "selections" in data):
            raise ValueError(
                f"{source} is not a posture-gym run record (needs 'settings' and 'selections' dicts)"
            )
        _check_version(data, source)
        experiments = data.get("experiments")
        if experiments is not None and not isinstance(experiments, dict):
            raise ValueError(
                f"{source}: 'experiments' must map names to dicts with 'settings' and 'selections'"
            )
        record = cls(data, source)
        for name, exp in record.experiments().items():
            where = f"{source}: experiment {name!r}"
            if not isinstance(exp, dict):
                raise ValueError(f"{where} must be a dict with 'settings' and 'selections', got {exp!r:.60}")
            settings, selections = exp.get("settings"), exp.get("selections")
            if not isinstance(settings, dict):
                raise ValueError(f"{where}: 'settings' must be a dict, got {settings!r:.60}")
            try:
                known("setting", [k for k in settings if k not in OLDER_SETTING_KEYS], SETTING_KEYS)
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
            for key, value in settings.items():
                if (huge := _too_large(value)) is not None:
                    raise ValueError(
                        f"{where}: setting {key!r} holds a number too large for a float "
                        f"({len(str(abs(huge)))} digits)"
                    )
            if selections is not None and not isinstance(selections, dict):
                raise ValueError(
                    f"{where}: 'selections' must map controller names to their picks, got {selections!r:.60}"
                )
        return record

    # ---------------------------------------------------------------- experiments
    def experiments(self) -> dict[str, dict[str, Any]]:
        """Every experiment of the record: name -> ``{"settings", "selections", ...}``."""
        found: dict[str, Any] = {
            PAPER: {"settings": self.data["settings"], "selections": self.data["selections"]}
        }
        recorded = self.data.get("experiments")
        if isinstance(recorded, dict):
            for name, exp in recorded.items():
                if name != PAPER:  # the top-level settings and selections are the paper's
                    found[name] = exp
        old = self.data.get("one_iteration_reading")  # records from before experiments were named
        if "one_iteration" not in found and isinstance(old, dict) and isinstance(old.get("selections"), dict):
            settings = self.data["settings"]
            found["one_iteration"] = {
                "settings": {**settings, "max_iter": 1} if isinstance(settings, dict) else settings,
                "selections": old["selections"],
            }
        return found

    def experiment(self, name: str = PAPER) -> dict[str, Any]:
        if not isinstance(name, str):
            raise ValueError(f"an experiment is named by a string, got {name!r}")
        experiments = self.experiments()
        if name not in experiments:
            raise ValueError(f"{self.source} has no experiment {name!r}; it has {sorted(experiments)}")
        exp = experiments[name]
        if not isinstance(exp.get("selections"), dict) or not exp["selections"]:
            raise ValueError(f"{self.source}: experiment {name!r} has no selected controllers")
        return exp

    def problem(self, experiment: str = PAPER, **overrides: Any) -> PostureProblem:
        """The experiment's problem (robot, push, solver, measures) rebuilt from its settings."""
        settings = self.experiment(experiment)["settings"]
        key = json.dumps(settings.get("model"), sort_keys=True, default=str)
        try:
            if key in self._robots:  # experiments on one robot share one model object
                overrides.setdefault("model", self._robots[key])
            problem = PostureProblem.from_settings(settings, record_history=False, **overrides)
            self._robots.setdefault(key, problem.model)
            return problem
        except ValueError as exc:
            raise ValueError(f"{self.source}: experiment {experiment!r}: {exc}") from None

    def selections(self, experiment: str = PAPER) -> dict[str, dict[str, Any]]:
        return self.experiment(experiment)["selections"]

    def weights(
        self, experiment: str = PAPER, problem: PostureProblem | None = None
    ) -> dict[str, np.ndarray]:
        """Each selected controller's weights, checked against the experiment's problem:
        ``3n`` numbers, finite, within its weight bounds (a weight outside them is refused,
        not clipped: the record would describe another controller than the one replayed)."""
        problem = self.problem(experiment) if problem is None else problem
        out = {}
        for name, sel in self.selections(experiment).items():
            where = f"{self.source}: experiment {experiment!r}, controller {name!r}"
            if not isinstance(sel, dict):
                raise ValueError(f"{where}: a pick must be a dict with 'weights', got {sel!r:.60}")
            w = sel.get("weights")
            if not isinstance(w, list) or not all(is_number(v) for v in w):
                raise ValueError(f"{where}: 'weights' must be a list of numbers, got {w!r:.80}")
            arr = np.array([real("weight", v) for v in w], dtype=np.float64)  # past float's range: inf
            if arr.shape != (problem.n_var,):
                raise ValueError(f"{where}: {problem.n_var} weights expected, got {arr.size}")
            if not np.all(np.isfinite(arr)):
                i = int(np.flatnonzero(~np.isfinite(arr))[0])
                shown = (
                    f"a number too large for a float ({len(str(w[i]))} digits)"
                    if is_integer(w[i])
                    else repr(w[i])
                )
                raise ValueError(f"{where}: weight {i} must be a finite number, got {shown:.60}")
            bad = np.flatnonzero((arr < problem.xl) | (arr > problem.xu))
            if bad.size:
                i = int(bad[0])
                raise ValueError(
                    f"{where}: weight {i} = {arr[i]:g} is outside the experiment's bounds "
                    f"[{problem.xl[i]:g}, {problem.xu[i]:g}]"
                )
            out[name] = arr
        return out

    def policy(self, name: str, experiment: str = PAPER, problem: PostureProblem | None = None) -> ILQRPolicy:
        """Selected controller ``name`` of ``experiment`` with its robot's solver and settings."""
        problem = self.problem(experiment) if problem is None else problem
        weights = self.weights(experiment, problem)
        if name not in weights:
            raise ValueError(
                f"{self.source}: experiment {experiment!r} has no controller {name!r}; "
                f"it has {sorted(weights)}"
            )
        try:
            return problem.policy(weights[name])
        except ValueError as exc:
            where = f"{self.source}: experiment {experiment!r}, controller {name!r}"
            raise ValueError(f"{where}: {exc}") from None


def load_mpc_policy(
    run: str | Path | Mapping[str, Any] | RunRecord, name: str, experiment: str = PAPER, **settings: Any
) -> MPCPolicy:
    """Selected controller ``name`` of a run record's ``experiment`` as a receding-horizon
    :class:`~posture_gym.control.mpc.MPCPolicy`: its weights, robot, control step,
    discretisation, torque-box rule, cost factors, contact constraints, loop and first-plan
    iterations. An MPC experiment's picks replan as they were tuned (its horizon,
    iterations, period, terminal cost and push observer); the picks of a one-shot
    experiment replan with ``MPCPolicy``'s defaults, its push observer included.
    ``settings`` (``horizon``, ``iterations``, ``period``, ``observer=None``, ...) override
    either, as for ``MPCPolicy``::

        >>> mpc = load_mpc_policy("out/run.json", "Case 1 (belief)", "feasible")  # doctest: +SKIP
    """
    record = RunRecord.load(run)
    if not isinstance(name, str):
        raise ValueError(f"the controller's name must be a string such as 'Case 1 (belief)', got {name!r}")
    problem = record.problem(experiment)
    weights = record.weights(experiment, problem)
    if name not in weights:
        raise ValueError(
            f"{record.source}: experiment {experiment!r} has no controller {name!r}; it has {sorted(weights)}"
        )
    s = problem.settings
    options: dict[str, Any] = {
        "model": problem.model,
        "dt": problem.dt,
        "box": s["box"],
        "scheme": s["scheme"],
        "running_scale": s["running_scale"],
        "terminal_scale": s["terminal_scale"],
        "feasibility": problem.feasibility,
        "loop": problem.loop,
        "start_iterations": problem.max_iter,
        "tol": problem.tol,
        "episode_seconds": problem.horizon * problem.dt,
    }
    if problem.mpc is not None:  # an MPC experiment: its picks as they were tuned
        mpc = problem.mpc
        options.update(horizon=mpc["horizon"], iterations=mpc["iterations"], period=mpc["period"])
        options.update(terminal=mpc["terminal"], start_iterations=mpc["start_iterations"] or problem.max_iter)
        options.update(observer=mpc["observer"])
    options.update(settings)
    try:
        return MPCPolicy(weights[name], **options)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{record.source}: experiment {experiment!r}, controller {name!r}: {exc}") from None


def load_policy(
    run: str | Path | Mapping[str, Any] | RunRecord, name: str, experiment: str = PAPER
) -> ILQRPolicy:
    """Selected controller ``name`` of a run record (a path to ``run.json``, the loaded
    record or a :class:`RunRecord`) and its ``experiment`` (``"paper"``,
    ``"one_iteration"``, ``"feasible"``, ``"robust"``), with the run's robot, cost terms and
    solver settings; ``policy.model`` and ``policy.dt`` say which robot and control step it
    was tuned for::

        >>> policy = load_policy("docs/reproduction/run.json", "Case 1 (belief)")  # doctest: +SKIP
    """
    return RunRecord.load(run).policy(name, experiment)
