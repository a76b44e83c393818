"""``MPCPolicy``: a receding-horizon ILQR that replans from the measured state.

:class:`~posture_gym.control.policy.ILQRPolicy` plans once, from the post-push state, and
then tracks that plan with fixed gains: on a robot that is not exactly the model (a real
foot, other masses, sensor noise) the state drifts from the one planned for. ``MPCPolicy``
solves a short-horizon ILQR from the measured state every ``period`` control steps,
warm-started, as crocoddyl's MPC examples and MuJoCo MPC do, by shifting the last solution
one step and repeating its last control; between replans it follows its plan with the
plan's feedback gains. A batch of observations (a vector env, or a population of robots)
replans in one batched solve.

    >>> import gymnasium as gym, posture_gym
    >>> from posture_gym.control import MPCPolicy
    >>> env = gym.make("FourLinkImpulse-v0")
    >>> policy = MPCPolicy()
    >>> obs, _ = env.reset(seed=0)
    >>> action, state = policy.predict(obs, episode_start=True)
    >>> policy.timing()["starts"]
    1

A tuned pick of a run record as an MPC is :func:`posture_gym.tuning.load_mpc_policy`
(the tuning layer reads records; this module does not import it).

The time of every replan is kept (:meth:`MPCPolicy.timing`), to be read beside the
control period.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import choice, flag, integer, positive
from posture_gym.control.cost import CostTerm, TerminalQuadratic
from posture_gym.control.discretization import SCHEMES, discretize
from posture_gym.control.feasibility import Feasibility, FeasibilityPenalty
from posture_gym.control.ilqr import BOX_RULES, ILQR, ITERATION_LIMIT
from posture_gym.control.lqr import lqr_about_upright
from posture_gym.control.observer import PushObserver
from posture_gym.control.policy import LOOPS, Plan, cost_weights, predict_inputs
from posture_gym.model import FourLinkModel, PlanarChain

DEFAULT_WEIGHTS = (2824.4, 2506.8, 1613.7, 2640.5, 2.75, 0.2, 0.79, 0.16, 3e-4, 1.6e-3, 1.6e-4, 7.3e-3)
"""The four-link robot's default weights ``[q_angle (4), q_velocity (4), r_torque (4)]``: the
feasible experiment's Case 1 (belief) pick of ``docs/reproduction/run.json``, rounded."""

DEFAULT_FEASIBILITY = Feasibility()
"""The contact constraints an MPC plans with by default: :class:`Feasibility`'s margins."""

DEFAULT_OBSERVER = PushObserver()
"""The push observer an MPC replans with by default (:class:`PushObserver`'s defaults)."""

TERMINALS = ("lqr", "weights")
"""The costs an MPC puts beyond its horizon (see :class:`MPCPolicy`'s ``terminal``)."""

EPISODE_SECONDS = 5.0
"""The env's episode (500 steps of 10 ms): the longest horizon an MPC may plan over."""


class MPCPolicy:
    """A receding-horizon ILQR controller, usable like an SB3 model.

    Args:
        weights: the ``3n`` weights of the paper's cost ``[q_angle (n), q_velocity (n),
            r_torque (n)]`` (default :data:`DEFAULT_WEIGHTS` for the four-link robot); or
            ``(P, 3n)``, one row per robot of a batch of ``P`` (a population of controllers
            replanning together: every observation batch must then hold ``P`` robots).
        model: the robot it plans with (default the paper's four-link robot).
        dt: the control step (s), the env's.
        horizon: the planning horizon (s), a whole number of steps, at most the episode
            (``episode_seconds``). Under about 0.5 s it plans too short to recover from the
            paper's push: measured, 0.2 s falls sooner than zero torque does.
        iterations: ILQR iterations of each warm-started replan.
        start_iterations: ILQR iterations of the first plan of an episode (cold, from
            ``init="hold"``).
        tol: with it, a solve stops early once an accepted step lowers the cost by less
            than ``tol`` relatively (see :meth:`ILQR.solve`).
        period: control steps between replans (1: every step); ``None`` plans once per
            episode, as :class:`~posture_gym.control.policy.ILQRPolicy` does.
        warm_start: start each replan from the last solution shifted by the steps since
            it (the last control repeated); without it every replan starts cold.
        loop: ``"closed"`` (the plan's feedback gains between replans) or ``"open"``.
        feasibility: the real foot's constraints (ZMP margin, friction cone, joint
            ranges) as a penalty in the cost (:class:`FeasibilityPenalty`; default
            :class:`Feasibility`'s margins); ``None`` for none (a pinned ankle).
        cost_terms: further :class:`~posture_gym.control.cost.CostTerm` objects.
        box: the torque box's rule in the backward pass: ``"qp"`` (box QP) or ``"clamp"``.
        running_scale, terminal_scale: the paper's cost factors (1 and 2).
        scheme: the discretisation the plan uses (``"euler"`` or ``"rk4"``).
        normalize_actions: return actions as fractions of the torque limits, as the
            env expects by default.
        episode_seconds: the episode length the horizon must fit in.
        terminal: the cost beyond the horizon: ``"lqr"`` (default) adds to the paper's
            ``Qf`` the infinite-horizon LQR value about upright of the same weights (the
            discrete Riccati solution of the plan's linearised dynamics), so that a short
            horizon sees where a slow drift ends; ``"weights"``: the paper's ``Qf`` alone.
            Measured (``docs/mpc.md``): with ``"weights"`` the robust experiment's
            Case 1 (belief) weights, replanning over 0.5 s, fall on all ten held-out pushes
            in the twin (their one-shot plan stands on seven), with ``"lqr"`` they stand
            on seven.
        observer: a :class:`~posture_gym.control.observer.PushObserver` (default
            :data:`DEFAULT_OBSERVER`; ``True`` for its defaults, or a dict of its
            fields): every control step it estimates the horizontal force at the push
            point that the robot felt over the last step, and every replan plans as if
            that force persisted over the horizon. ``None``: plans for a robot that is
            not pushed. Measured in the twin (``docs/mpc.md``): with it the default
            stands on 0.5 s pushes at the shoulder of up to 94 N forward and 42 N
            backward while it acts (an ankle strategy's estimate for such pushes: 91 and
            46 N), without it up to 74 and 32 N; where it cannot act during the push (the
            paper's reading), or under sensor noise alone, it changes nothing measured.

    Raises:
        ValueError: a horizon of zero or longer than the episode, a period under one
            step, weights of the wrong shape, negative or not finite, and so on.
    """

    def __init__(
        self,
        weights: ArrayLike | None = None,
        model: PlanarChain | None = None,
        dt: float = 0.01,
        horizon: float = 0.5,
        iterations: int = 2,
        start_iterations: int = 3,
        tol: float | None = None,
        period: int | None = 1,
        warm_start: bool = True,
        loop: str = "closed",
        feasibility: Feasibility | None = DEFAULT_FEASIBILITY,
        cost_terms: Sequence[CostTerm] = (),
        box: str = "qp",
        running_scale: float = 1.0,
        terminal_scale: float = 2.0,
        scheme: str = "euler",
        normalize_actions: bool = True,
        episode_seconds: float = EPISODE_SECONDS,
        terminal: str = "lqr",
        observer: PushObserver | dict[str, Any] | bool | None = DEFAULT_OBSERVER,
    ) -> None:
        self.model = FourLinkModel() if model is None else model
        if not isinstance(self.model, PlanarChain):
            raise ValueError(f"model must be a posture_gym.model.PlanarChain, got {type(model).__name__}")
        self.dt = positive("dt", dt)
        positive("episode_seconds", episode_seconds)
        positive("horizon", horizon)
        steps = round(horizon / self.dt)
        if steps >= 1 and abs(steps * self.dt - horizon) > 1e-9 * max(horizon, self.dt):
            raise ValueError(
                f"horizon must be a whole number of control steps of {self.dt:g} s, got {horizon:g} s"
            )
        if steps < 1:
            raise ValueError(f"horizon must be at least one control step ({self.dt:g} s), got {horizon:g} s")
        if horizon > episode_seconds * (1 + 1e-9):
            raise ValueError(
                f"horizon must be at most the episode ({episode_seconds:g} s), got {horizon:g} s"
            )
        self.horizon_steps = steps
        self.iterations = integer("iterations", iterations, minimum=1, maximum=ITERATION_LIMIT)
        self.start_iterations = integer(
            "start_iterations", start_iterations, minimum=1, maximum=ITERATION_LIMIT
        )
        self.tol = None if tol is None else positive("tol", tol, allow_zero=True)
        self.period = None if period is None else integer("period", period, minimum=1)
        self.warm_start = flag("warm_start", warm_start)
        flag("normalize_actions", normalize_actions)
        _check_cost_terms(cost_terms)
        self.loop = choice("loop", loop, LOOPS)
        choice("box", box, sorted(BOX_RULES))
        choice("scheme", scheme, sorted(SCHEMES))
        if feasibility is not None and not isinstance(feasibility, Feasibility):
            raise ValueError(f"feasibility must be a Feasibility or None, got {type(feasibility).__name__}")
        self.feasibility = feasibility
        self.terminal = choice("terminal", terminal, TERMINALS)
        self.observer = PushObserver.parse(observer)
        terms = self._cost_terms(cost_terms)
        self.ilqr = ILQR(
            discretize(self.model, self.dt, scheme),
            horizon=steps,
            running_scale=running_scale,
            terminal_scale=terminal_scale,
            cost_terms=terms,
            box=box,
        )
        n = self.ilqr.n + self.ilqr.m
        self.weights = _weights(weights, n, self.model.n)
        self._values = self._lqr_values(running_scale) if terminal == "lqr" else None
        lo, hi = self.ilqr.limits if self.ilqr.limits is not None else (None, None)
        self.limits = (lo, hi)
        self.action_scale = hi if normalize_actions else np.ones(self.ilqr.m)
        self._no_batch_yet()

    def _no_batch_yet(self) -> None:
        """The state of a controller that has seen no observation."""
        self.plan: Plan | None = None
        self._since = np.zeros(0, dtype=np.int64)  # steps each robot has followed its plan
        self.diverged = np.zeros(0, dtype=bool)  # whose cold plan diverged (zero torque since)
        self.force_estimate = np.zeros(0)  # each robot's push as its observer sees it (N)
        self._fits = np.zeros((0, 1, 2))  # each robot's observer's fit history
        self._last: tuple[NDArray, NDArray] | None = None  # the last step's (states, torques)
        self.replan_seconds: list[float] = []  # the wall time of every warm replan
        self.start_seconds: list[float] = []  # and of every cold plan (an episode's first)
        self.observer_seconds: list[float] = []  # and of every push observer's update

    # ---------------------------------------------------------------- planning
    def _cost_terms(self, cost_terms: Sequence[CostTerm]) -> list[CostTerm]:
        """The terms beside the paper's quadratic: the given ones, the contact penalty of
        ``self.feasibility`` and, with ``terminal="lqr"``, the value beyond the horizon
        (its matrices set per solve)."""
        terms = list(cost_terms)
        if self.feasibility is not None:
            terms.append(FeasibilityPenalty(self.model, self.feasibility))
        d = 2 * self.model.n
        self._terminal = TerminalQuadratic(np.zeros((d, d)), self.model.upright_state)
        if self.terminal == "lqr":
            terms.append(self._terminal)
        return terms

    def _lqr_values(self, running_scale: float) -> NDArray[np.float64]:
        """The infinite-horizon LQR value matrices about upright of each weight row (or of
        the one row): ``P`` of the discrete Riccati equation of the plan's own linearised
        dynamics and running cost, ``(d, d)`` or ``(P, d, d)``
        (:func:`~posture_gym.control.lqr.lqr_about_upright`). A row whose Riccati
        equation has no solution (weights of zero) gets the zero matrix: its terminal cost
        is then the paper's ``Qf`` alone."""
        values = lqr_about_upright(self.ilqr.dynamics, self.weights, running_scale)[0]
        return values[0] if self.weights.ndim == 1 else values

    def _weights_of(self, rows: NDArray[np.intp] | None, count: int) -> NDArray[np.float64]:
        """The weights of robots ``rows`` of the batch (all ``count`` if None)."""
        if self.weights.ndim == 1:
            return np.broadcast_to(self.weights, (count, len(self.weights)))
        if rows is None and count != len(self.weights):
            raise ValueError(
                f"this MPCPolicy holds {len(self.weights)} controllers (weights of shape "
                f"{self.weights.shape}); it got a batch of {count} observations"
            )
        return self.weights if rows is None else self.weights[rows]

    def _solve(
        self,
        obs: NDArray,
        warm: tuple[NDArray, NDArray] | None,
        iterations: int,
        rows: NDArray[np.intp] | None = None,
    ) -> Plan:
        """One batched solve from ``obs`` (of the batch's ``rows``, all if None), cold or
        ``warm`` (shifted states and controls), timed into :attr:`start_seconds` or
        :attr:`replan_seconds`."""
        weights = self._weights_of(rows, len(obs))
        if self._values is not None:  # each robot's LQR value beyond the horizon
            self._terminal.P = (
                self._values
                if self._values.ndim == 2
                else self._values[np.arange(len(obs)) if rows is None else rows]
            )
        x_init, u_init = (None, None) if warm is None else warm
        force = None
        if self.observer is not None:
            force = np.zeros((len(obs), 2))
            force[:, 0] = self.force_estimate if rows is None else self.force_estimate[rows]
        started = time.perf_counter()
        res = self.ilqr.solve(
            obs,
            weights,
            max_iter=iterations,
            tol=self.tol,
            u_init=u_init,
            init="hold",
            x_init=x_init,
            external_force=force,
        )
        (self.start_seconds if warm is None else self.replan_seconds).append(time.perf_counter() - started)
        return Plan.from_result(res, self.ilqr.limits, self.loop)

    def _shifted(self, rows: NDArray[np.intp]) -> tuple[NDArray, NDArray]:
        """The plans (states, controls) of ``rows`` shifted by the steps each has followed,
        the last state and control repeated: the warm start of their replans (its first
        state becomes the measured one, and the solve closes the gap)."""
        x, u = self.plan.x[rows], self.plan.u[rows]
        N = u.shape[1]
        k = np.arange(N + 1)[None, :] + self._since[rows, None]
        x = np.take_along_axis(x, np.minimum(k, N)[:, :, None], axis=1)
        u = np.take_along_axis(u, np.minimum(k[:, :N], N - 1)[:, :, None], axis=1)
        return x, u

    def replan(self, obs: ArrayLike, rows: NDArray[np.intp] | None = None, cold: bool = False) -> None:
        """Plan for the robots ``rows`` (default all) from their states ``obs`` (len(rows),
        n) in one batched solve: cold (``init="hold"``, ``start_iterations``) for a new
        batch, with ``cold`` (a new episode) or without ``warm_start``, else warm from the
        shifted last plans. A solve that diverges is not a crash: a warm replan keeps the
        robot on its last plan, a cold one gives it zero torque (it falls, and its
        objectives say so)."""
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        if self.plan is None or (rows is None and len(obs) != len(self.plan.x)):
            self.force_estimate = np.zeros(len(obs))
            self._fits = self.observer.history(len(obs)) if self.observer is not None else self._fits
            self._last = None
            self.plan = self._solve(obs, None, self.start_iterations, None)
            self._since = np.zeros(len(obs), dtype=np.int64)
            self.diverged = np.zeros(len(obs), dtype=bool)
            self._zero_where_diverged(np.arange(len(obs)), obs)
            return
        rows = np.arange(len(obs)) if rows is None else np.asarray(rows, dtype=np.intp)
        if cold:  # a new episode: no push felt yet
            self.force_estimate[rows] = 0.0
            if self.observer is not None:
                self._fits[rows] = 0.0
        cold = cold or not self.warm_start
        iterations = self.start_iterations if cold else self.iterations
        new = self._solve(obs, None if cold else self._shifted(rows), iterations, rows)
        ok = _finite(new.u, new.K)
        kept = rows if cold else rows[ok]
        take = slice(None) if cold else ok
        self.plan.x[kept], self.plan.u[kept], self.plan.K[kept] = new.x[take], new.u[take], new.K[take]
        self._since[kept] = 0
        if cold:
            self._zero_where_diverged(rows, obs)

    def _zero_where_diverged(self, rows: NDArray[np.intp], obs: NDArray) -> None:
        """Zero torque for the robots whose cold plan diverged, flagged in :attr:`diverged`."""
        bad = ~_finite(self.plan.u[rows], self.plan.K[rows])
        if bad.any():
            r = rows[bad]
            self.diverged[r] = True
            self.plan.x[r] = obs[bad][:, None]
            self.plan.u[r], self.plan.K[r] = 0.0, 0.0

    # ------------------------------------------------------------------ acting
    def predict(
        self,
        observation: ArrayLike,
        state: NDArray | None = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        """SB3-style: the actions for ``observation`` and the next state.

        Args:
            observation: one state ``(2n,)`` or a batch ``(n_envs, 2n)``.
            state: each env's step count in its episode, as the previous call returned it
                (``None`` on the first call).
            episode_start: True for an env starting an episode: a cold plan from its
                observation; otherwise each env replans, warm, every ``period`` steps and
                follows its plan in between. If None: every env starts when ``state`` is
                None, none when a ``state`` is passed back (as SB3's recurrent policies
                read it). Pass True with the first observation of each new episode (a
                reset read as one more step reaches the push observer as a jump in the
                velocities): in an SB3 ``VecEnv``, which resets within the step that
                ends an episode, ``episode_start=dones``; in a Gymnasium vector env with
                its default next-step autoreset, the ``dones`` of the step before.
            deterministic: accepted for compatibility; the controller is deterministic.

        Returns:
            The actions ``(n,)`` or ``(n_envs, n)`` and the next state, to pass back.

        Raises:
            ValueError: an observation of the wrong shape, or NaN or infinite.
        """
        obs, single, steps, starts = predict_inputs(observation, state, episode_start, self.ilqr.n)
        n_envs = len(obs)
        self._observe(obs, starts)
        if self.plan is None or len(self.plan.x) != n_envs:
            self.replan(obs)  # a new batch: every robot planned cold
            steps[:] = 0
        else:
            if starts.any():
                rows = np.flatnonzero(starts)
                self.replan(obs[rows], rows, cold=True)
                steps[rows] = 0
            due = (
                ~starts & (self._since >= self.period) if self.period is not None else np.zeros(n_envs, bool)
            )
            if due.any():
                rows = np.flatnonzero(due)
                self.replan(obs[rows], rows)
        torque = self.plan.torque(self._since, obs)
        if self.observer is not None:
            self._last = (np.array(obs, dtype=np.float64), np.array(torque, dtype=np.float64))
        self._since += 1
        action = (torque / self.action_scale).astype(np.float32)
        return (action[0] if single else action), steps + 1

    def _observe(self, obs: NDArray, starts: NDArray[np.bool_]) -> None:
        """The observer's update from the last step (its states and torques) to ``obs``, for
        the robots continuing an episode."""
        if self.observer is None or self._last is None or len(self._last[0]) != len(obs):
            return
        going = np.flatnonzero(~starts)
        if going.size:
            started = time.perf_counter()
            x_prev, tau = self._last[0][going], self._last[1][going]
            self.force_estimate[going], self._fits[going] = self.observer.step(
                self.force_estimate[going], self._fits[going], self.ilqr.dynamics, x_prev, tau, obs[going]
            )
            self.observer_seconds.append(time.perf_counter() - started)

    @property
    def batch_size(self) -> int | None:
        """How many robots its weights are for (``(P, 3n)`` weights), or None (any batch)."""
        return len(self.weights) if self.weights.ndim == 2 else None

    def torque(self, k: int, x: ArrayLike) -> NDArray[np.float64]:
        """The torques (P, n), N*m, for the states ``x`` (P, 2n) of a batch at step ``k`` of
        its episode (``k == 0`` starts it: a cold plan): a
        :class:`~posture_gym.control.policy.Plan`'s face, so that the replays that run a
        plan (in the MuJoCo twin, say) run a replanning controller too."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        start = np.full(len(x), k == 0)
        action, _ = self.predict(x, episode_start=start)
        return np.asarray(action, dtype=np.float64) * self.action_scale

    def timing(self) -> dict[str, Any]:
        """The wall time of the warm replans so far, to read beside the control period:
        ``replans`` (how many), ``median``, ``p99`` and ``worst`` (s; NaN before the
        first), ``dt`` (s); of the cold plans that start episodes: ``starts`` and
        ``start_worst`` (s); and of the push observer's updates (one a control step, before
        the replan): ``observer_median`` (s; NaN without an observer)."""
        t = np.asarray(self.replan_seconds)
        stats = (np.median(t), np.quantile(t, 0.99), t.max()) if t.size else (math.nan,) * 3
        return {
            "replans": int(t.size),
            "median": float(stats[0]),
            "p99": float(stats[1]),
            "worst": float(stats[2]),
            "dt": self.dt,
            "starts": len(self.start_seconds),
            "start_worst": max(self.start_seconds, default=math.nan),
            "observer_median": float(np.median(self.observer_seconds)) if self.observer_seconds else math.nan,
        }


def _weights(weights: ArrayLike | None, n: int, links: int) -> NDArray[np.float64]:
    """The ``n`` cost weights (:data:`DEFAULT_WEIGHTS` if None, for four links), or a
    ``(P, n)`` population of them, checked as
    :func:`~posture_gym.control.policy.cost_weights` checks them."""
    if weights is None:
        if n != len(DEFAULT_WEIGHTS):
            raise ValueError(f"a {links}-link robot has no default weights: pass weights ({n},)")
        weights = DEFAULT_WEIGHTS
    if np.ndim(weights) == 2 and len(weights) >= 1:  # a population: checked as one vector
        rows = np.shape(weights)[0]
        if np.shape(weights)[1] != n:
            raise ValueError(f"weights must have shape ({n},) or (P, {n}), got {np.shape(weights)}")
        return cost_weights(np.reshape(weights, -1), rows * n).reshape(rows, n)
    return cost_weights(weights, n)


def _check_cost_terms(cost_terms: Any) -> None:
    """A sequence of :class:`~posture_gym.control.cost.CostTerm`, or a ``ValueError``."""
    if isinstance(cost_terms, (str, bytes)) or not hasattr(cost_terms, "__iter__"):
        raise ValueError(f"cost_terms must be a sequence of CostTerm, got {cost_terms!r:.60}")
    if not all(isinstance(c, CostTerm) for c in cost_terms):
        raise ValueError("cost_terms must hold posture_gym.control.cost.CostTerm objects")


def _finite(u: NDArray, K: NDArray) -> NDArray[np.bool_]:
    """Which robots' plans (controls ``u`` (P, N, m), gains ``K`` (P, N, m, n)) are finite."""
    return np.all(np.isfinite(u), axis=(1, 2)) & np.all(np.isfinite(K), axis=(1, 2, 3))
