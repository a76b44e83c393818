"""Run records (``run.json`` of ``posture-gym reproduce``): their experiments and controllers.

A record holds one or more *experiments*, each the settings of a
:class:`~posture_gym.problem.PostureProblem` and PSSA's selected weights:
``"paper"`` (the paper-faithful one; also the record's top-level ``settings`` and
``selections``), ``"one_iteration"`` (the same with 1 ILQR iteration) and
``"feasible"`` (contact constraints, wider weight bounds, converged ILQR). A record
rebuilds each experiment's robot, problem and controllers::

    >>> run = RunRecord.load("docs/reproduction/run.json")          # doctest: +SKIP
    >>> policy = run.policy("Case 1 (belief)", experiment="feasible")  # doctest: +SKIP

Anything missing or malformed is a ``ValueError`` whose message names the record and
the problem, in one line.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym.policy import ILQRPolicy
from posture_gym.problem import PostureProblem

PAPER = "paper"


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
        path = Path(run)
        if not path.is_file():
            raise ValueError(f"no run record at {path}")
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path} is not a posture-gym run record (not JSON: {exc})") from None
        return cls._checked(data, str(path))

    @classmethod
    def _checked(cls, data: Any, source: str) -> RunRecord:
        if not isinstance(data, dict) or not (
            isinstance(data.get("settings"), dict) and isinstance(data.get("selections"), dict)
        ):
            raise ValueError(
                f"{source} is not a posture-gym run record (needs 'settings' and 'selections' dicts)"
            )
        return cls(data, source)

    # ---------------------------------------------------------------- experiments
    def experiments(self) -> dict[str, dict[str, Any]]:
        """Every experiment of the record: name -> ``{"settings", "selections", ...}``."""
        found: dict[str, dict[str, Any]] = {
            PAPER: {"settings": self.data["settings"], "selections": self.data["selections"]}
        }
        recorded = self.data.get("experiments")
        if isinstance(recorded, dict):
            for name, exp in recorded.items():
                if isinstance(exp, dict) and isinstance(exp.get("settings"), dict):
                    found[name] = exp
        old = self.data.get("one_iteration_reading")  # records from before experiments were named
        if "one_iteration" not in found and isinstance(old, dict) and isinstance(old.get("selections"), dict):
            found["one_iteration"] = {
                "settings": {**self.data["settings"], "max_iter": 1},
                "selections": old["selections"],
            }
        return found

    def experiment(self, name: str = PAPER) -> dict[str, Any]:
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

    def weights(self, experiment: str = PAPER) -> dict[str, np.ndarray]:
        """Each selected controller's weights."""
        out = {}
        for name, sel in self.selections(experiment).items():
            w = sel.get("weights") if isinstance(sel, dict) else None
            try:
                out[name] = np.asarray(w, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"{self.source}: {name!r} has no numeric weights") from None
        return out

    def policy(self, name: str, experiment: str = PAPER, problem: PostureProblem | None = None) -> ILQRPolicy:
        """Selected controller ``name`` of ``experiment`` with its robot's solver and settings."""
        weights = self.weights(experiment)
        if name not in weights:
            raise ValueError(
                f"{self.source}: experiment {experiment!r} has no controller {name!r}; "
                f"it has {sorted(weights)}"
            )
        problem = self.problem(experiment) if problem is None else problem
        try:
            policy = ILQRPolicy(
                weights[name], ilqr=problem.ilqr, max_iter=problem.max_iter, tol=problem.tol,
                loop=problem.loop, init=problem.init,
            )  # fmt: skip
        except ValueError as exc:
            raise ValueError(f"{self.source}: {name!r}: {exc}") from None
        policy.model, policy.dt = problem.model, problem.dt
        return policy
