"""``PostureProblem``: the paper's multi-objective problem as a vectorised pymoo Problem.

Decision variables: the ``3n`` ILQR weights ``[q_angle (n), q_velocity (n), r_torque (n)]``
of an ``n``-link chain (12 for the paper's robot) within the paper's bounds (angles
[0, 3000], velocities [0, 5], torques [0, 1e-5]);
``Q = Qf = diag(q)``, ``R = diag(r)``. Objectives (minimised): f1 final-angle RMSE (deg),
f2 mean torque (N*m), f3 recovery time (s); see :mod:`posture_gym.objectives`.

``_evaluate`` takes the whole population: one batched ILQR solve from the post-push
state, then the plans replayed in the env's own dynamics (RK4; closed loop by
default), then the objectives on those trajectories. Besides ``F`` each individual
carries ``fell``, ``peak_torque``, ``zmp_excursion``, ``range_excursion_deg`` and
``fall_time`` (``res.pop.get("fell")``), and every evaluation is appended to
``history`` for the run record. A diverging or falling individual gets penalised
objectives and its flag; it never stops the run.

    >>> from pymoo.optimize import minimize
    >>> from optimizers import MQEA
    >>> res = minimize(PostureProblem(), MQEA(), ("n_eval", 550), seed=1)  # doctest: +SKIP
"""

from __future__ import annotations

import copy
import inspect
import warnings
from collections.abc import Mapping
from difflib import get_close_matches
from typing import Any

import numpy as np
from gymnasium.utils.seeding import np_random
from numpy.typing import ArrayLike, NDArray
from pymoo.core.problem import Problem

from posture_gym._checks import article, choice, flag, integer, is_integer, is_number, positive
from posture_gym.cluster.client import n_workers
from posture_gym.control.discretization import discretize
from posture_gym.control.feasibility import (
    CONSTRAINTS,
    Feasibility,
    FeasibilityPenalty,
    constraint_values,
    range_constraints,
)
from posture_gym.control.ilqr import ILQR, INITS, ITERATION_LIMIT, ILQRResult  # noqa: F401 (INITS: posture_gym.problem)
from posture_gym.control.lqr import GUESSES, STARTS, solve_started
from posture_gym.control.mpc import MPCPolicy
from posture_gym.control.policy import LOOPS, ILQRPolicy, Plan
from posture_gym.control.replay import replay, replay_in_plan_model
from posture_gym.model import PlanarChain, check_step
from posture_gym.objectives import ObjectiveDefinition, Objectives, evaluate
from posture_gym.push import PAPER_PUSH, PushSpec, acts_during, check_push_mode
from posture_gym.task import build_model, post_push
from posture_gym.tuning.closed_loop import mpc_settings, run_closed_loop
from posture_gym.tuning.scenarios import ScenarioSet
from posture_gym.twin.foot import SLIP_M, TIP_DEG
from posture_gym.twin.replay import TwinTrial, replay_in_twin

ANGLE_WEIGHT_MAX, VELOCITY_WEIGHT_MAX, TORQUE_WEIGHT_MAX = 3000.0, 5.0, 1e-5
"""The paper's weight bounds (each weight's lower bound is 0)."""


PAPER_WEIGHT_UPPER = (ANGLE_WEIGHT_MAX, VELOCITY_WEIGHT_MAX, TORQUE_WEIGHT_MAX)
FEASIBLE_WEIGHT_UPPER = (ANGLE_WEIGHT_MAX, VELOCITY_WEIGHT_MAX, 1e-2)
"""The bounds of the feasible experiment: torque weights up to 1e-2 (the paper's 1e-5
lets the ILQR ask for bang-bang torques that no foot can hold)."""


def weight_bounds(
    n: int, upper: ArrayLike = PAPER_WEIGHT_UPPER
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower (0) and upper bounds of the ``3n`` weights of an ``n``-link chain.

    ``upper``: three numbers (angle, velocity and torque weights; the paper's by
    default) or all ``3n``; each > 0 and finite.
    """
    values = np.asarray(upper, dtype=object)
    if values.dtype == object and not all(is_number(v) for v in values.ravel()):
        raise ValueError(f"weight_upper must be numbers, got {upper!r}")
    try:
        up = values.astype(np.float64)
    except OverflowError:  # an integer past float's range (10**400)
        raise ValueError(
            f"weight_upper must be finite numbers, got one past float's range in {upper!r:.80}"
        ) from None
    if up.shape == (3,):
        up = np.repeat(up, n)
    if up.shape != (3 * n,):
        raise ValueError(f"weight_upper must have 3 or {3 * n} entries, got shape {up.shape}")
    if not np.all(np.isfinite(up) & (up > 0)):
        raise ValueError(f"weight_upper must be finite and > 0, got {up.tolist()}")
    return np.zeros(3 * n), up


def weight_names(n: int) -> list[str]:
    """The ``3n`` decision variables' names: ``q_angle[i]``, ``q_velocity[i]``, ``r_torque[i]``."""
    return [f"{kind}[{i}]" for kind in ("q_angle", "q_velocity", "r_torque") for i in range(n)]


LOWER, UPPER = weight_bounds(4)
EXTRAS = ("fell", "peak_torque", "zmp_excursion", "range_excursion_deg", "fall_time")
SIMULATORS = ("model", "mujoco")
REPLAYS = ("env", "plan")
"""Where a plan is replayed and measured: the env's RK4 (``substeps`` per step), or the
discrete model the ILQR planned with (``scheme`` at one step of ``dt``)."""
PROBLEM_INITS = STARTS
"""The ILQR starts a problem takes: the solver's own and the guesses built for it."""
CONTROLLERS = ("ilqr", "mpc")
"""What an individual's weights set: a one-shot ILQR plan tracked by its gains, or a
receding-horizon ILQR (:class:`~posture_gym.control.mpc.MPCPolicy`) replanning every step."""
MAX_HORIZON = 100_000
MIN_DT = 1e-4
"""Sanity limits: a horizon of 100,000 steps is 1,000 s at the paper's 10 ms, and a step
below 0.1 ms would make the push alone millions of integration steps."""


_SETTING_TYPES = {
    "horizon": "integer", "max_iter": "integer", "substeps": "integer",
    "dt": "number", "running_scale": "number", "terminal_scale": "number", "tolerance_deg": "number",
    "tol": "number or null", "scheme": "string", "init": "string", "box": "string", "loop": "string",
    "simulator": "string", "push": "dict", "weight_upper": "list of numbers", "push_mode": "string",
    "feasibility": "dict, true or null", "scenarios": "dict or null",
    "controller": "string", "mpc": "dict or null", "line_search": "bool", "objectives": "dict or null",
    "replay": "string",
}  # fmt: skip


def _check_setting_types(settings: Mapping[str, Any]) -> None:
    """Each recorded setting of the right kind, or a ValueError naming it."""

    checks = {
        "integer": is_integer,
        "number": is_number,
        "number or null": lambda v: v is None or is_number(v),
        "string": lambda v: isinstance(v, str),
        "dict": lambda v: isinstance(v, Mapping),
        "list of numbers": lambda v: isinstance(v, (list, tuple)) and all(is_number(x) for x in v),
        "dict, true or null": lambda v: v is None or v is True or v is False or isinstance(v, Mapping),
        "dict or null": lambda v: v is None or isinstance(v, Mapping),
        "bool": lambda v: isinstance(v, bool),
    }
    for key, kind in _SETTING_TYPES.items():
        if key in settings and not checks[kind](settings[key]):
            raise ValueError(f"setting {key!r} must be {article(kind)}, got {settings[key]!r}")
    if settings.get("simulator", "model") not in SIMULATORS:
        raise ValueError(f"setting 'simulator' must be one of {SIMULATORS}, got {settings['simulator']!r}")


PYMOO_KEYWORDS = tuple(
    name
    for name in inspect.signature(Problem.__init__).parameters
    if name
    not in (
        *("self", "n_var", "n_obj", "n_ieq_constr", "n_eq_constr", "xl", "xu", "kwargs"),
        # the problem evaluates a whole population in one batched call, of real weights
        *("elementwise", "elementwise_func", "elementwise_runner", "vtype", "vars"),
    )
)
"""What :class:`PostureProblem` hands on to pymoo's ``Problem`` (its own arguments aside)."""


def _refuse_unknown(kwargs: Mapping[str, Any]) -> None:
    """A ``TypeError`` naming keyword arguments that neither the problem nor pymoo takes (a
    misspelt ``feasibility=`` would otherwise vanish into pymoo's ``**kwargs``)."""
    unknown = [k for k in kwargs if k not in PYMOO_KEYWORDS]
    if unknown:
        known = [*inspect.signature(PostureProblem.__init__).parameters, *PYMOO_KEYWORDS]
        hints = [
            f"{k!r}" + "".join(f" (did you mean {m!r}?)" for m in get_close_matches(k, known, 1))
            for k in unknown
        ]
        raise TypeError(f"PostureProblem got unexpected keyword argument(s) {', '.join(hints)}")


class PostureProblem(Problem):
    """Tune the ``3n`` ILQR weights for final-angle error, mean torque and recovery time.

    Args:
        model: the robot, any :class:`PlanarChain` (default the paper's
            :class:`FourLinkModel`: Table I, distal point masses); or ``model_kwargs``.
        push: the disturbance (default: the paper's 20 N for 0.5 s at the shoulder).
        horizon: control steps N (paper: 500 of dt = 0.01 s).
        dt: time step (s); substeps: RK4 steps per dt in the replay.
        max_iter: ILQR iterations per solve (paper: 3); with ``tol``, a
            convergence limit instead.
        tol: stop each solve when its relative cost decrease is below this.
        scheme: the ILQR's discretisation (``"euler"``, as crocoddyl; or ``"rk4"``).
        running_scale, terminal_scale: the cost convention (paper eq. 8: 1 and 2).
        init: the ILQR start: ``"hold"``, ``"target"`` or ``"rollout"`` (of zero torque), as
            :class:`ILQR` takes them, or ``"gravity"`` (the start posture's gravity torque
            held) or ``"lqr"`` (each individual's own LQR about upright, closed loop), see
            :func:`~posture_gym.control.lqr.initial_guess`.
        box: the ILQR's torque-box rule (``"clamp"`` or ``"qp"``, see :class:`ILQR`).
        loop: ``"closed"`` (planned torque plus feedback) or ``"open"`` replay.
        tolerance_deg: the recovery-time tolerance of f3.
        record_history: keep every evaluated point in ``history``.
        weight_upper: the weights' upper bounds (see :func:`weight_bounds`; the paper's by
            default, :data:`FEASIBLE_WEIGHT_UPPER` for the feasible experiment).
        feasibility: a :class:`~posture_gym.control.feasibility.Feasibility` (or ``True`` for the
            defaults, or a dict of its fields): the ILQR gets its penalty term and every
            individual three inequality constraints ``G`` (:data:`CONSTRAINTS`: the
            foot's tipping and sliding impulses and the joint-range excursion, ``<= 0``
            when feasible), which every pymoo algorithm honours.
        simulator: ``"model"`` (the chain, pinned ankle) or ``"mujoco"``: the plans
            replayed closed loop in the MuJoCo twin on a real foot, the objectives
            measured there, and (with ``feasibility``) ``G`` the twin's own foot tilt over
            ``TIP_DEG``, foot slide over ``SLIP_M`` (both minus 1) and joint excursion.
        executor: where to evaluate a population: ``None`` (here, one batched solve), a
            :class:`dask.distributed.Client` or a ``concurrent.futures`` executor. Each
            generation is split into ``chunks`` contiguous chunks, each solved as one
            batched ILQR on a worker, and ``F``, ``G`` and the extras are put back in
            order: the results equal the serial ones bit for bit (each individual's solve
            does not depend on its batch-mates). The executor is not pickled (a
            checkpoint holds none); set ``problem.executor`` again after loading one.
        chunks: chunks per generation (default: one per Dask worker, or the executor's
            ``_max_workers``, else 2).
        scenarios: evaluate every individual on a set of pushes and robot variations
            instead of the one ``push`` (:class:`~posture_gym.tuning.scenarios.ScenarioSet`, a
            named set such as ``"robust"``, a dict or a list of scenarios). The ILQR plans
            with the nominal ``model`` from each scenario's post-push state (one batched
            solve of every individual on every scenario); each plan is replayed on its
            scenario's robot; each objective is aggregated over the scenarios by the
            set's ``aggregate`` (falls count with today's penalty), each constraint by
            its worst case. The extras become: ``fell`` the fraction of scenarios fallen,
            ``peak_torque``, ``zmp_excursion`` and ``range_excursion_deg`` their worst,
            ``fall_time`` the earliest fall. A set of the paper's push alone gives
            exactly the problem without scenarios.
        push_mode: ``"unactuated"`` (the paper's: control starts from the post-push state)
            or ``"actuated"``: control starts upright at rest before a force push, the
            ILQR plans from there without knowing the push, and its plan's feedback acts
            while the force is on (in the model and in the twin); the objectives count
            from the push's start, as ``FourLinkImpulse-v0(push_mode="actuated")``'s
            episode does.
        controller: ``"ilqr"`` (one plan from the start state, tracked by its gains) or
            ``"mpc"``: each individual is a receding-horizon ILQR
            (:class:`~posture_gym.control.mpc.MPCPolicy`, :meth:`mpc_policy`) replanning
            from the measured state every ``period`` steps; the population replans together
            (one batched solve per control step), closed loop in the model or the twin.
        mpc: with ``controller="mpc"``, its ``horizon`` (s, default 0.5), ``iterations``
            per replan (2), ``period`` (1), ``start_iterations`` (default ``max_iter``),
            ``terminal`` (``"lqr"``) and ``observer`` (default on: ``MPCPolicy()``'s
            :class:`~posture_gym.control.observer.PushObserver`; ``False`` or ``None`` for
            none), see :class:`~posture_gym.control.mpc.MPCPolicy`.
        line_search: the ILQR's backtracking line search (off: every step taken whole).
        replay: ``"env"`` (the env's RK4) or ``"plan"`` (the ILQR's own discrete model,
            e.g. semi-implicit Euler at ``dt``; one push in the chain, after the push).
        objectives: another reading of f1-f3
            (:class:`~posture_gym.objectives.ObjectiveDefinition` or a dict of its fields;
            default the paper's text).
    """

    def __init__(
        self,
        model: PlanarChain | None = None,
        push: PushSpec | Mapping[str, Any] | None = PAPER_PUSH,
        horizon: int = 500,
        dt: float = 0.01,
        substeps: int = 1,
        max_iter: int = 3,
        tol: float | None = None,
        scheme: str = "euler",
        running_scale: float = 1.0,
        terminal_scale: float = 2.0,
        init: str = "hold",
        box: str = "clamp",
        loop: str = "closed",
        tolerance_deg: float = 5.0,
        record_history: bool = True,
        model_kwargs: Mapping[str, Any] | None = None,
        weight_upper: ArrayLike = PAPER_WEIGHT_UPPER,
        feasibility: Feasibility | Mapping[str, Any] | bool | None = None,
        simulator: str = "model",
        executor: Any = None,
        chunks: int | None = None,
        scenarios: Any = None,
        push_mode: str = "unactuated",
        controller: str = "ilqr",
        mpc: Mapping[str, Any] | None = None,
        line_search: bool = True,
        objectives: ObjectiveDefinition | Mapping[str, Any] | None = None,
        replay: str = "env",
        **kwargs: Any,
    ) -> None:
        choice("loop", loop, LOOPS)
        self.push_mode = check_push_mode(push_mode)
        self.controller, self.mpc = _controller(controller, mpc)
        choice("simulator", simulator, SIMULATORS)
        self.model = build_model(model, model_kwargs or {})
        self.horizon = integer("horizon", horizon, minimum=1, maximum=MAX_HORIZON)
        self.dt, self.substeps = check_step(dt, substeps)
        if self.dt < MIN_DT:
            raise ValueError(f"dt must be at least {MIN_DT:g} s, got {dt:g}")
        self.feasibility = Feasibility.parse(
            dict(feasibility) if isinstance(feasibility, Mapping) else feasibility
        )
        if self.feasibility is not None:
            self.feasibility.check(self.model)
        lower, upper = weight_bounds(self.model.n, weight_upper)
        n_constr = len(CONSTRAINTS) if self.feasibility is not None else 0
        _refuse_unknown(kwargs)
        super().__init__(n_var=3 * self.model.n, n_obj=3, n_ieq_constr=n_constr, xl=lower, xu=upper, **kwargs)
        self.simulator = simulator
        self.executor, self.chunks = _checked_executor(executor, chunks)
        self._set_up_push(push, scenarios)
        if self.controller == "mpc" and (init in GUESSES or not flag("line_search", line_search)):
            raise ValueError(
                "an MPC starts each episode held and keeps its line search: init='gravity' or 'lqr' and "
                "line_search=False are readings of one-shot plans"
            )
        self.ilqr = self._solver(scheme, running_scale, terminal_scale, box, flag("line_search", line_search))
        self.max_iter = integer("max_iter", max_iter, minimum=1, maximum=ITERATION_LIMIT)
        self.tol = None if tol is None else positive("tol", tol, allow_zero=True)
        self.init, self.loop = choice("init", init, PROBLEM_INITS), loop
        self.tolerance_deg = positive("tolerance_deg", tolerance_deg)
        self.replay = self._check_replay(replay)
        self.definition = ObjectiveDefinition.parse(
            dict(objectives) if isinstance(objectives, Mapping) else objectives
        )
        self.record_history = flag("record_history", record_history)
        self.history: list[dict[str, NDArray]] = []
        self.settings = self._settings(scheme, running_scale, terminal_scale, box)
        if self.mpc is not None:  # its horizon, period and iterations checked now, not mid-run
            self.mpc_policy(self.xl)

    def _set_up_push(self, push: Any, scenarios: Any) -> None:
        """The push (or the scenario set and its first push) and where control starts."""
        self.scenarios = None if scenarios is None else ScenarioSet.parse(scenarios)
        if self.scenarios is not None:
            if PushSpec.parse(push) != PAPER_PUSH:  # the default, however it is spelt
                raise ValueError("pass push or scenarios, not both (a scenario set carries its pushes)")
            self._set_up_scenarios(self.simulator)
            push = self.scenarios.scenarios[0].push
        # a push with ranges is drawn once, as an env's reset(seed=0) draws it
        self.push = PushSpec.parse(push).drawn(np_random(0)[0])
        x0, fell = self._start(self.model, self.push)
        if not np.all(np.isfinite(x0)):
            raise ValueError(f"the push {self.push.label()} leaves the robot in a non-finite state")
        self.x0, self.fell_during_push = x0[0], bool(fell[0])

    def _check_replay(self, replay: str) -> str:
        """``replay`` checked: ``"plan"`` (the ILQR's own model) is for one push in the
        chain, the controller acting after it."""
        choice("replay", replay, REPLAYS)
        if replay == "plan":
            clash = {
                "simulator='mujoco'": self.simulator == "mujoco",
                "scenarios": self.scenarios is not None,
                "controller='mpc'": self.controller == "mpc",
                "push_mode='actuated'": self._acting(self.push) is not None,
            }
            named = [k for k, v in clash.items() if v]
            if named:
                raise ValueError(
                    f"replay='plan' replays one plan after the push in the chain, not with {named[0]}"
                )
        return replay

    def _set_up_scenarios(self, simulator: str) -> None:
        """Each scenario's robot, post-push start, sensor noise; the set refused where it
        cannot be simulated, and a warning for scenarios that topple the robot."""
        scenarios = self.scenarios.scenarios
        self.scenario_models = [sc.robot(self.model) for sc in scenarios]
        starts = [self._start(m, sc.push) for sc, m in zip(scenarios, self.scenario_models, strict=True)]
        self.scenario_x0 = np.concatenate([x for x, _ in starts])
        self.scenario_fell_during_push = np.concatenate([f for _, f in starts])
        self.scenarios.check_delays(self.horizon, "horizon")
        self.scenario_noise = [sc.noise(self.horizon, self.model.n) for sc in scenarios]
        toppled = [sc.name for sc, f in zip(scenarios, self.scenario_fell_during_push, strict=True) if f]
        if toppled:
            warnings.warn(
                "these scenarios topple the robot during the push, before control starts; every "
                f"controller falls on them: {toppled}",
                stacklevel=3,
            )
        if simulator == "mujoco" and any(sc.noisy or sc.torque_delay for sc in scenarios):
            raise ValueError(
                "sensor noise and torque delay are simulated in the chain model only, not in the twin"
            )

    def _solver(
        self, scheme: str, running_scale: float, terminal_scale: float, box: str, line_search: bool
    ) -> ILQR:
        """The batched ILQR of the problem's robot and step, with the contact penalty if any."""
        return ILQR(
            discretize(self.model, self.dt, scheme),
            horizon=self.horizon,
            running_scale=running_scale,
            terminal_scale=terminal_scale,
            box=box,
            line_search=line_search,
            cost_terms=[] if self.feasibility is None else [FeasibilityPenalty(self.model, self.feasibility)],
        )

    def _acting(self, push: PushSpec) -> PushSpec | None:
        """``push`` if the controller acts in it (``push_mode="actuated"``, a force push)."""
        return push if acts_during(self.push_mode, push) else None

    def _start(self, model: PlanarChain, push: PushSpec) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Where control starts on ``push`` and whether the push toppled the robot: the
        post-push state, or upright at rest when the controller acts in the push."""
        if self._acting(push) is not None:
            return model.upright_state[None].copy(), np.zeros(1, dtype=bool)
        return post_push(model, push, self.dt, self.substeps)

    def _settings(self, scheme: str, running_scale: float, terminal_scale: float, box: str) -> dict[str, Any]:
        """What :meth:`from_settings` rebuilds the problem from (JSON-ready)."""
        return {
            "model": self.model.to_dict(),
            "push": self.push.to_dict(),
            "horizon": self.horizon,
            "dt": self.dt,
            "substeps": self.substeps,
            "max_iter": self.max_iter,
            "tol": self.tol,
            "scheme": scheme,
            "running_scale": running_scale,
            "terminal_scale": terminal_scale,
            "init": self.init,
            "box": box,
            "loop": self.loop,
            "tolerance_deg": self.tolerance_deg,
            "weight_upper": self.xu.tolist(),
            "feasibility": None if self.feasibility is None else self.feasibility.to_dict(),
            "simulator": self.simulator,
            "scenarios": None if self.scenarios is None else self.scenarios.to_dict(),
            "push_mode": self.push_mode,
            "controller": self.controller,
            "mpc": self.mpc,
            "line_search": self.ilqr.line_search,
            "objectives": None if self.definition == ObjectiveDefinition() else self.definition.to_dict(),
            "replay": self.replay,
        }

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any], **overrides: Any) -> PostureProblem:
        """The problem a run recorded (its ``settings``): the same robot, push, solver and
        measures. Raises ``ValueError`` naming what is missing or malformed."""
        if not isinstance(settings, Mapping):
            raise ValueError(f"settings must be a dict, got {type(settings).__name__}")
        if not isinstance(settings.get("model"), Mapping):
            raise ValueError("settings do not record the robot ('model'); made by an older posture-gym?")
        model = overrides.pop("model", None)
        if model is None:
            try:
                model = PlanarChain.from_dict(settings["model"])
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(f"cannot rebuild the robot: {exc}") from None
        required = ("push", "horizon", "dt", "max_iter", "scheme", "running_scale", "terminal_scale")
        missing = [k for k in required if k not in settings]
        if missing:
            raise ValueError(f"settings lack {', '.join(missing)}")
        _check_setting_types(settings)
        kwargs = {k: settings[k] for k in required}
        optional = ("substeps", "tol", "init", "box", "loop", "tolerance_deg", "weight_upper", "simulator")
        for key in (*optional, "push_mode", "controller", "mpc", "line_search", "objectives", "replay"):
            if settings.get(key) is not None:
                kwargs[key] = settings[key]
        if settings.get("feasibility") is not None:
            kwargs["feasibility"] = settings["feasibility"]
        if isinstance(kwargs.get("mpc"), Mapping) and "observer" not in kwargs["mpc"]:
            kwargs["mpc"] = {**kwargs["mpc"], "observer": None}  # recorded before MPCs had one
        if settings.get("scenarios") is not None:
            kwargs["scenarios"] = settings["scenarios"]
        kwargs.update(overrides)
        if kwargs.get("scenarios") is not None and "push" not in overrides:
            kwargs.pop("push")  # the scenarios carry the pushes
        try:
            return cls(model=model, **kwargs)
        except TypeError as exc:
            raise ValueError(f"malformed settings: {exc}") from None

    def _checked_weights(self, weights: NDArray[np.float64]) -> NDArray[np.float64]:
        """Weights (P, 3n) within the bounds, or a ValueError naming the first outside."""
        W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        if W.ndim != 2 or W.shape[-1] != self.n_var:
            raise ValueError(f"weights must have shape (P, {self.n_var}), got {W.shape}")
        bad = np.argwhere(~((W >= self.xl) & (W <= self.xu)))  # NaN too
        if len(bad):
            row, col = bad[0]
            name = weight_names(self.model.n)[col]
            raise ValueError(
                f"weight {name} of individual {row} is {W[row, col]:g}, outside its bounds "
                f"[{self.xl[col]:g}, {self.xu[col]:g}] ({len(bad)} value(s) out of bounds)"
            )
        return W

    def _nearly_within(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """``X`` if every weight is within the bounds up to a millionth of their span (a
        rounding stray of an operator, clipped afterwards); a weight further out (a
        negative one, 1e300) is a ``ValueError`` naming it, not silently clipped."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        if X.ndim == 2 and X.shape[-1] == self.n_var:
            slack = 1e-6 * (self.xu - self.xl)
            far = np.argwhere((X < self.xl - slack) | (X > self.xu + slack))
            if len(far):
                self._checked_weights(X)  # names the first, with its bounds
        return X

    def simulate(self, weights: NDArray[np.float64]) -> tuple[Objectives, Any, Any]:
        """Solve, replay and score weight vectors (P, 3n): (objectives, ILQR result, trajectory).

        A weight outside the bounds or NaN is a ``ValueError`` naming it (pymoo's own
        operators go through ``_evaluate``, which clips a weight within a millionth of
        the bounds' span to them, so a rounding stray cannot end a long run, and refuses
        one further out). With ``scenarios`` this is the first
        scenario's push on the nominal robot (``push``, ``x0`` and ``fell_during_push``
        are that scenario's too); :meth:`simulate_scenarios` scores the whole set.
        """
        W = self._checked_weights(weights)
        x0 = np.tile(self.x0, (len(W), 1))
        if self.controller == "mpc":
            return self._simulate_mpc(W, self.model, self.push, x0)
        res = self._solve(x0, W)
        plan = Plan.from_result(res, self.ilqr.limits, self.loop)
        if self.simulator == "mujoco":
            trial = replay_in_twin(
                self.model, plan, self.push, self.horizon, self.dt, push_mode=self.push_mode
            )
            objectives = self.measure(trial)
            objectives.diverged |= res.diverged
            return objectives, res, trial
        acting = self._acting(self.push)
        if self.replay == "plan":
            traj = replay_in_plan_model(self.ilqr.dynamics, plan, x0, self.horizon)
        else:
            traj = replay(self.model, plan, x0, self.horizon, self.dt, self.substeps, push=acting)
        objectives = self.measure(traj)
        objectives.diverged |= res.diverged
        return objectives, res, traj

    def _solve(self, x0: NDArray[np.float64], W: NDArray[np.float64]) -> ILQRResult:
        """The batched ILQR solve of weights ``W`` from states ``x0`` (a row each), started
        as ``init`` says (an ILQR start of its own, or a guess of :data:`GUESSES`)."""
        return solve_started(self.ilqr, x0, W, self.init, self.max_iter, self.tol)

    def measure(self, trajectory: Any, model: PlanarChain | None = None) -> Objectives:
        """f1-f3 and the extras of a trajectory of ``model`` (default the problem's robot),
        by the problem's tolerance and objective definition, in the model or the twin."""
        model = self.model if model is None else model
        if isinstance(trajectory, TwinTrial):
            return trajectory.objectives(model, self.tolerance_deg, self.definition)
        return evaluate(trajectory, model, tolerance_deg=self.tolerance_deg, definition=self.definition)

    def policy(self, weights: ArrayLike) -> ILQRPolicy:
        """The one-shot controller of ``weights`` as this problem runs it: its robot's
        solver (step, scheme, cost terms, torque box), iterations, start and loop, for the
        env of the same robot (``gym.make("FourLinkImpulse-v0", model=problem.model)``).

        Args:
            weights: the ``3n`` weights of one individual (a row of ``res.X``).

        Returns:
            An :class:`~posture_gym.control.ILQRPolicy` with ``model`` and ``dt`` set::

            >>> problem = PostureProblem(horizon=50)
            >>> problem.policy(np.full(12, 1.0)).ilqr is problem.ilqr
            True
        """
        policy = ILQRPolicy(
            weights, ilqr=self.ilqr, max_iter=self.max_iter, tol=self.tol, loop=self.loop, init=self.init
        )
        policy.model, policy.dt = self.model, self.dt
        return policy

    def mpc_policy(self, weights: ArrayLike) -> MPCPolicy:
        """The receding-horizon controllers of weights (P, 3n) (or one (3n,)) as this problem
        runs them (``controller="mpc"``): its robot, step, solver and contact terms, with its
        ``mpc`` settings; the first plan of an episode takes ``max_iter`` iterations."""
        if self.mpc is None:
            raise ValueError("this problem tunes one-shot ILQR plans (controller='ilqr'), not an MPC")
        s, mpc = self.settings, self.mpc
        return MPCPolicy(
            weights,
            self.model,
            self.dt,
            horizon=mpc["horizon"],
            iterations=mpc["iterations"],
            start_iterations=mpc["start_iterations"] or self.max_iter,
            tol=self.tol,
            period=mpc["period"],
            terminal=mpc["terminal"],
            observer=mpc["observer"],
            loop=self.loop,
            feasibility=self.feasibility,
            box=s["box"],
            running_scale=s["running_scale"],
            terminal_scale=s["terminal_scale"],
            scheme=s["scheme"],
            episode_seconds=self.horizon * self.dt,
        )

    def _simulate_mpc(
        self,
        W: NDArray[np.float64],
        model: PlanarChain,
        push: PushSpec,
        x0: NDArray[np.float64],
        noise: NDArray[np.float64] | None = None,
        delay: int = 0,
    ) -> tuple[Objectives, Any, Any]:
        """:meth:`simulate` for ``controller="mpc"``: the population replanning together, on
        ``model`` (the nominal one plans) under ``push`` from ``x0``; the ``res`` returned
        carries ``diverged`` (a cold plan that diverged) and the policy itself."""
        policy = self.mpc_policy(W)
        if self.simulator == "mujoco":
            trajectory: Any = replay_in_twin(
                model, policy, push, self.horizon, self.dt, push_mode=self.push_mode
            )
            objectives = self.measure(trajectory, model)
        else:
            trajectory = run_closed_loop(
                model, policy, x0, self.horizon, self.dt, self.substeps,
                push=self._acting(push), sensor_noise=noise, torque_delay=delay,
            )  # fmt: skip
            objectives = self.measure(trajectory, model)
        objectives.diverged |= policy.diverged
        return objectives, MPCRun(policy.diverged.copy(), policy), trajectory

    def constraints(self, trajectory: Any) -> NDArray[np.float64]:
        """``G`` (P, 3) of what :meth:`simulate` returned as its trajectory (model or twin)."""
        if self.feasibility is None:
            raise ValueError("this problem has no feasibility constraints (pass feasibility=)")
        return self._constraints_on(self.model, trajectory)

    def _constraints_on(self, model: PlanarChain, trajectory: Any) -> NDArray[np.float64]:
        if isinstance(trajectory, TwinTrial):
            with np.errstate(all="ignore"):
                joints = range_constraints(model, trajectory.x).max(axis=(-1, -2))
            G = np.column_stack(
                [trajectory.max_tilt_deg / TIP_DEG - 1.0, trajectory.max_slip_m / SLIP_M - 1.0, joints]
            )
            return np.where(np.isfinite(G), G, 1e3)
        return constraint_values(model, self.feasibility, trajectory.x, trajectory.u, self.dt)

    def __getstate__(self) -> dict[str, Any]:
        """No live executor in a pickle (a checkpoint, a copy shipped to a worker)."""
        state = self.__dict__.copy()
        state["executor"] = None
        return state

    def evaluate_batch(self, X: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """``F``, ``G`` (with constraints), the extras and ``ilqr_diverged`` of a batch of
        weights, solved here as one batch (clipped to the bounds; nothing recorded)."""
        X = self._nearly_within(X)
        if self.scenarios is not None:
            return self._evaluate_scenarios(np.clip(X, self.xl, self.xu))
        objectives, res, trajectory = self.simulate(np.clip(X, self.xl, self.xu))
        out = {"F": objectives.F}
        if self.feasibility is not None:
            out["G"] = self.constraints(trajectory)
        for key in EXTRAS:
            out[key] = getattr(objectives, key).astype(np.float64)
        out["ilqr_diverged"] = res.diverged.astype(np.float64)
        return out

    def simulate_scenarios(
        self, weights: NDArray[np.float64]
    ) -> tuple[list[Objectives], list[NDArray[np.float64]] | None, NDArray[np.bool_]]:
        """Every weight vector (P, 3n) on every scenario: the objectives of each scenario
        (a list of S, each over P), their constraints ``G`` (each (P, 3), with
        feasibility) and whether each ILQR solve diverged, (P, S)."""
        if self.scenarios is None:
            raise ValueError("this problem has no scenarios (pass scenarios=)")
        W = self._checked_weights(weights)
        P, S = len(W), len(self.scenarios)
        x0 = np.repeat(self.scenario_x0, P, axis=0)  # scenario-major: row s * P + p
        if self.controller == "mpc":
            return self._mpc_scenarios(W, x0)
        res = self._solve(x0, np.tile(W, (S, 1)))
        plan = Plan.from_result(res, self.ilqr.limits, self.loop)
        objectives, constraints = [], [] if self.feasibility is not None else None
        for s, (scenario, model) in enumerate(
            zip(self.scenarios.scenarios, self.scenario_models, strict=True)
        ):
            rows = slice(s * P, (s + 1) * P)
            part = Plan(plan.x[rows], plan.u[rows], plan.K[rows], plan.limits, plan.loop)
            if self.simulator == "mujoco":
                trajectory: Any = replay_in_twin(
                    model, part, scenario.push, self.horizon, self.dt, push_mode=self.push_mode
                )
                obj = self.measure(trajectory, model)
            else:
                trajectory = replay(
                    model,
                    part,
                    x0[rows],
                    self.horizon,
                    self.dt,
                    self.substeps,
                    sensor_noise=self.scenario_noise[s],
                    torque_delay=scenario.torque_delay,
                    push=self._acting(scenario.push),
                )
                obj = self.measure(trajectory, model)
            obj.diverged |= res.diverged[rows]
            objectives.append(obj)
            if constraints is not None:
                constraints.append(self._constraints_on(model, trajectory))
        return objectives, constraints, np.asarray(res.diverged).reshape(S, P).T

    def _mpc_scenarios(
        self, W: NDArray[np.float64], x0: NDArray[np.float64]
    ) -> tuple[list[Objectives], list[NDArray[np.float64]] | None, NDArray[np.bool_]]:
        """:meth:`simulate_scenarios` for ``controller="mpc"``: each scenario one closed-loop
        run of the whole population."""
        P = len(W)
        objectives, constraints, diverged = [], [] if self.feasibility is not None else None, []
        for s, (scenario, model) in enumerate(
            zip(self.scenarios.scenarios, self.scenario_models, strict=True)
        ):
            obj, run, trajectory = self._simulate_mpc(
                W,
                model,
                scenario.push,
                x0[s * P : (s + 1) * P],
                self.scenario_noise[s],
                scenario.torque_delay,
            )
            objectives.append(obj)
            diverged.append(run.diverged)
            if constraints is not None:
                constraints.append(self._constraints_on(model, trajectory))
        return objectives, constraints, np.stack(diverged, axis=1)

    def _evaluate_scenarios(self, W: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        objectives, constraints, diverged = self.simulate_scenarios(W)
        per = lambda key: np.stack([getattr(o, key) for o in objectives], axis=1).astype(np.float64)  # noqa: E731
        F = np.stack([o.F for o in objectives], axis=1)  # (P, S, 3)
        out = {"F": self.scenarios.reduce(F)}
        if constraints is not None:
            out["G"] = np.stack(constraints, axis=1).max(axis=1)
        out["fell"] = per("fell").mean(axis=1)
        for key in ("peak_torque", "zmp_excursion", "range_excursion_deg"):
            out[key] = per(key).max(axis=1)
        fall_time = per("fall_time")
        never = np.isnan(fall_time).all(axis=1)
        out["fall_time"] = np.where(
            never, np.nan, np.nanmin(np.where(never[:, None], 0.0, fall_time), axis=1)
        )
        out["ilqr_diverged"] = diverged.any(axis=1).astype(np.float64)
        return out

    def _chunk_count(self) -> int:
        if self.chunks is not None:
            return self.chunks
        if hasattr(self.executor, "scheduler_info"):  # a Dask client
            return n_workers(self.executor)
        return int(getattr(self.executor, "_max_workers", 2) or 2)

    def _evaluate_chunked(self, X: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        parts = [c for c in np.array_split(X, min(len(X), self._chunk_count())) if len(c)]
        shipped = copy.copy(self)  # light: no history, no executor
        shipped.history, shipped.record_history, shipped.executor = [], False, None
        futures = [self.executor.submit(_evaluate_chunk, shipped, part) for part in parts]
        results = [f.result() for f in futures]
        return {key: np.concatenate([r[key] for r in results]) for key in results[0]}

    def _evaluate(self, X: NDArray[np.float64], out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        if self.executor is not None and len(X) > 1:
            out.update(self._evaluate_chunked(X))
        else:
            out.update(self.evaluate_batch(X))
        if self.record_history:
            extra = {"G": out["G"]} if self.feasibility is not None else {}
            self.history.append({"X": X.copy(), "F": out["F"], **extra, **{k: out[k] for k in EXTRAS}})


def _checked_executor(executor: Any, chunks: int | None) -> tuple[Any, int | None]:
    """An executor with a ``submit`` method (or None) and a positive chunk count (or None)."""
    if chunks is not None:
        integer("chunks", chunks, minimum=1)
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise ValueError(
            "executor must have a submit() method (a Dask Client or an Executor), "
            f"got {type(executor).__name__}"
        )
    return executor, chunks


def _controller(controller: str, mpc: Mapping[str, Any] | None) -> tuple[str, dict[str, Any] | None]:
    """The checked ``controller`` and its ``mpc`` settings (with the defaults; None for a
    one-shot ILQR, which takes none)."""
    choice("controller", controller, CONTROLLERS)
    if mpc is not None and controller != "mpc":
        raise ValueError("mpc settings are for controller='mpc'")
    if controller != "mpc":
        return controller, None
    return controller, mpc_settings(dict(mpc) if isinstance(mpc, Mapping) else mpc)


class MPCRun:
    """What :meth:`PostureProblem.simulate` returns in place of an ILQR result for
    ``controller="mpc"``: ``diverged`` (P,) (a cold plan that diverged: zero torque, a
    fall) and the ``policy`` that ran (its :meth:`~MPCPolicy.timing`)."""

    def __init__(self, diverged: NDArray[np.bool_], policy: MPCPolicy) -> None:
        self.diverged, self.policy = diverged, policy


def _evaluate_chunk(problem: PostureProblem, X: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """A worker's share of a generation (module-level, so that it pickles by name)."""
    return problem.evaluate_batch(X)
