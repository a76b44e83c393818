"""The balance task shared by the single and the vector env: settings, reward, falls, spaces.

:class:`BalanceTask` validates everything once and steps a batch of robots (one for
the single env) through the compiled kernels of :mod:`posture_gym.kernels.task`, so
both envs push, step, reward and terminate with the same code.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from difflib import get_close_matches
from functools import cached_property
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import flag, positive, real
from posture_gym.kernels import kernel_array, threads
from posture_gym.kernels import task as kt
from posture_gym.kernels.first_use import FirstUse
from posture_gym.kernels.integrators import PARALLEL_MIN_BATCH
from posture_gym.model import FourLinkModel, PlanarChain, check_step
from posture_gym.push import MAX_DURATION, MAX_MAGNITUDE, PAPER_PUSH, PushSpec, check_push_mode

ENV_STEP = FirstUse(kt.env_step_serial, "env")
"""The env step of a batch too small for threads: on an empty cache the first single env
steps interpreted while it compiles in the background (:mod:`posture_gym.kernels.first_use`)."""
ENV_STEP_ONE = FirstUse(kt.env_step_fields, "env")
"""The single env's step: :data:`ENV_STEP` with the data as plain tuples (faster to pass)."""
STANDING = FirstUse(kt.standing_batch, "env")
REWARD = FirstUse(kt.reward_batch, "env")
REWARD_TERMS = FirstUse(kt.reward_terms_batch, "env")


def env_step(*args: Any) -> None:
    """:func:`posture_gym.kernels.task.env_step_serial` of a batch (its arguments), from
    :data:`~posture_gym.kernels.integrators.PARALLEL_MIN_BATCH` robots on over numba's
    threads (their layer started keeping PyTorch's thread count:
    :func:`~posture_gym.kernels.threads.start_parallel_layer`).

    ``prange`` rather than Python threads: waking a sleeping thread costs about 50 us
    here, numba's spinning OpenMP threads 1.6 us, which is a quarter of a step of 1024
    robots."""
    if args[2].shape[0] < PARALLEL_MIN_BATCH:
        ENV_STEP(*args)
        return
    threads.start_parallel_layer()
    kt.env_step_parallel(*args)


MAX_PUSH_STEPS = 10**7
"""The most RK4 steps a force push may be integrated in (about ten seconds of compiled
code: a long push at a tiny ``dt`` would otherwise run for minutes where Ctrl-C cannot
reach)."""

MAX_REWARD_WEIGHT = 1e6
"""The largest reward weight: a posture error of a few rad^2 times it stays far inside a
float (a weight of 1e308 made the first reward -inf)."""

Array = NDArray[np.float64]


def _check_batch(n: int, x: Array, tau: Array, fell_before: NDArray, force: Array, force_time: Array) -> None:
    """``ValueError`` unless ``x`` is (B, 2n) and ``tau`` (B, n), ``fell_before``, ``force``
    and ``force_time`` (B,): the kernel reads them without bounds checks."""
    if x.ndim != 2 or x.shape[1] != 2 * n:
        raise ValueError(f"x must be a batch of states of shape (B, {2 * n}), got shape {x.shape}")
    B = x.shape[0]
    for name, a, shape in (
        ("tau", tau, (B, n)),
        ("fell_before", fell_before, (B,)),
        ("force", force, (B,)),
        ("force_time", force_time, (B,)),
    ):
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape} for {B} states, got shape {a.shape}")


REWARD_FORMS = ("exp", "linear")
OPTION_KEYS = ("push", "initial_state")
"""The keys ``reset(options=...)`` takes."""


@dataclass(frozen=True)
class RewardWeights:
    """The env's reward, in one of two forms.

    ``form="exp"`` (the default): ``r = alive + (1 - alive) exp(-(angle |q - q*|^2 +
    velocity |dq|^2 + torque |tau / tau_max|^2))`` for a step that ends standing, without
    the ``alive`` part for the step that falls. Units: ``angle`` per rad^2, ``velocity``
    per (rad/s)^2, ``torque`` per squared fraction of the torque limit; ``alive`` in
    [0, 1]. The reward lies in (alive, 1] while standing (1 is upright, still and
    unforced) and below ``alive`` for the step that falls. The alive part makes every
    step standing worth more than falling, and the weights are gentle enough that the
    shaping term still varies right after the push (with the paper's push it starts near
    0.02 of its range, not at 1e-6), so that an agent feels the way to upright.

    ``form="linear"``: ``r = angle * posture + torque * effort + recovery * recovered``,
    the weighted sum of the per-step terms behind f1-f3 (``posture = -|q - q*|^2``,
    ``effort = -sum |tau / tau_max|``, ``recovered`` 1 while standing with every joint
    within ``tolerance_deg`` of upright, else 0); ``velocity`` and ``alive`` are not
    read. These are the components of ``mo-FourLinkImpulse-v0``'s vector reward, so
    ``mo_gymnasium.LinearReward(weight=[angle, torque, recovery])`` recovers this reward.
    """

    angle: float = 5.0
    velocity: float = 0.1
    torque: float = 0.5
    alive: float = 0.5
    recovery: float = 1.0
    tolerance_deg: float = 5.0
    form: str = "exp"

    @classmethod
    def parse(cls, value: RewardWeights | Mapping[str, Any] | None) -> RewardWeights:
        if value is None:
            return cls()
        if isinstance(value, RewardWeights):
            weights = value
        else:
            if not isinstance(value, Mapping):
                raise ValueError(f"reward_weights must be a dict or RewardWeights, got {value!r}")
            names = {f.name for f in fields(cls)}
            unknown = set(value) - names
            if unknown:
                raise ValueError(f"unknown reward weight(s) {sorted(unknown)}; expected {sorted(names)}")
            weights = cls(
                **{k: v if k == "form" else real(f"reward weight {k!r}", v) for k, v in value.items()}
            )
        if weights.form not in REWARD_FORMS:
            raise ValueError(f"reward form must be one of {REWARD_FORMS}, got {weights.form!r}")
        for f in fields(weights):
            if f.name == "form":
                continue
            positive(
                f"reward weight {f.name!r}",
                getattr(weights, f.name),
                allow_zero=True,
                maximum=MAX_REWARD_WEIGHT,
            )
        if weights.alive > 1:
            raise ValueError(f"reward weight 'alive' must lie in [0, 1], got {weights.alive}")
        if not weights.tolerance_deg > 0:
            raise ValueError(f"reward tolerance_deg must be positive, got {weights.tolerance_deg}")
        return weights


JOINT_MARGIN_DEG = 10.0
"""How far past its range a joint may go before it counts as a fall. The ranges are a
reading of the paper's garbled table; an aggressive controller overshoots the knee's
-5 degree stop by a degree or two while it recovers perfectly well, and such small
excursions are reported (``range_excursion_deg``), not counted as falls."""


def build_model(model: PlanarChain | None, model_kwargs: Mapping[str, Any]) -> PlanarChain:
    """The robot of an env or problem: ``model``, or one built from keyword arguments.

    Keyword arguments change the paper's :class:`FourLinkModel` (whatever they leave out
    keeps its Table I value); ``masses`` of another number than four build a
    :class:`PlanarChain` of that many links (then ``lengths`` is needed too).
    """
    if model is not None and model_kwargs:
        raise ValueError(f"pass either model= or model keyword arguments, not both: {sorted(model_kwargs)}")
    if model is not None:
        if not isinstance(model, PlanarChain):
            raise ValueError(f"model must be a PlanarChain (or FourLinkModel), got {type(model).__name__}")
        return model
    kwargs = dict(model_kwargs)
    generic = "masses" in kwargs and np.ndim(kwargs["masses"]) == 1 and np.size(kwargs["masses"]) != 4
    cls = PlanarChain if generic else FourLinkModel
    if generic and "lengths" not in kwargs:
        raise ValueError(f"a chain of {np.size(kwargs['masses'])} links needs lengths= as well as masses=")
    try:
        return cls(**kwargs)
    except TypeError as exc:  # an unknown keyword, or a value of the wrong kind
        settings = [
            k for k in inspect.signature(BalanceTask.build).parameters if k not in ("cls", "model_kwargs")
        ]
        known = [*inspect.signature(cls.__init__).parameters, *settings, "render_mode", "render_size"]
        hints = "".join(
            f"; did you mean {match[0]!r} for {k!r}?"
            for k in kwargs
            if (match := get_close_matches(k, known, 1))
        )
        raise ValueError(
            f"keyword argument(s) {sorted(kwargs)} are neither env settings ({', '.join(settings)}) "
            f"nor robot parameters of {cls.__name__} ({exc}){hints}"
        ) from None


@dataclass(frozen=True)
class FallLimits:
    """What standing means: every joint inside the model's ``joint_ranges`` widened by
    ``joint_margin_deg``, the centre of mass over the foot ``[-foot_heel, foot_toe]``
    and no joint faster than ``max_velocity`` (rad/s)."""

    low: Array
    high: Array
    heel: float
    toe: float
    max_velocity: float

    @classmethod
    def of(
        cls, model: PlanarChain, max_velocity: float, joint_margin_deg: float = JOINT_MARGIN_DEG
    ) -> FallLimits:
        max_velocity = positive("max_velocity", max_velocity)
        joint_margin_deg = positive("joint_margin_deg", joint_margin_deg, allow_zero=True)
        margin = math.radians(joint_margin_deg)
        return cls(
            model.joint_ranges[:, 0] - margin,
            model.joint_ranges[:, 1] + margin,
            model.foot_heel,
            model.foot_toe,
            float(max_velocity),
        )


def task_data(
    model: PlanarChain,
    limits: FallLimits,
    reward: RewardWeights | None = None,
    terminate_on_zmp: bool = False,
) -> kt.TaskData:
    """The constants the task kernels read."""
    reward = RewardWeights() if reward is None else reward
    return kt.TaskData(
        kernel_array(limits.low),
        kernel_array(limits.high),
        limits.heel,
        limits.toe,
        limits.max_velocity,
        kernel_array(model.upright_q),
        kernel_array(model.torque_limits),
        reward.angle,
        reward.velocity,
        reward.torque,
        reward.alive,
        reward.recovery,
        math.radians(reward.tolerance_deg),
        reward.form == "linear",
        bool(terminate_on_zmp),
    )


def standing(model: PlanarChain, limits: FallLimits, x: ArrayLike) -> NDArray[np.bool_]:
    """Whether each state ``(..., 2n)`` is standing under ``limits`` (False for NaN)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 0 or x.shape[-1] != model.state_dim:
        raise ValueError(f"states must have shape (..., {model.state_dim}), got {x.shape}")
    flat = kernel_array(x.reshape(-1, model.state_dim))
    out = np.empty(len(flat), dtype=np.bool_)
    STANDING(model.data, task_data(model, limits), flat, out)
    return out.reshape(x.shape[:-1])


def observation_bounds(model: PlanarChain, max_velocity: float) -> tuple[Array, Array]:
    """Box bounds: joint ranges widened by 1 rad, velocities to twice ``max_velocity``.

    An episode ends when a joint leaves its range (plus the fall margin) or a velocity
    exceeds ``max_velocity``, so only the last state of an episode can lie beyond these
    bounds, when a single step overshoots them (an extreme push, a huge ``dt``, a very
    light chain under full torque); :meth:`BalanceTask.observe` clips that one to them.
    """
    n = model.n
    low = np.concatenate([model.joint_ranges[:, 0] - 1.0, np.full(n, -2.0 * max_velocity)])
    high = np.concatenate([model.joint_ranges[:, 1] + 1.0, np.full(n, 2.0 * max_velocity)])
    return low, high


def _raise_bad(arr: NDArray, bound: float) -> None:
    for kind, bad in (("NaN", np.isnan(arr)), ("inf", np.isinf(arr))):
        if np.any(bad):
            where = np.argwhere(bad)
            at = "" if arr.ndim == 0 else f" at index {tuple(int(i) for i in where[0])}"
            more = f" (and {len(where) - 1} more)" if len(where) > 1 else ""
            shown = f": {arr.tolist()}" if arr.size <= 16 else ""  # a whole batch would be a page
            raise ValueError(f"action contains {kind}{at}{more}{shown}")
    raise ValueError(f"action out of range [-{bound:g}, {bound:g}]: max |a| = {np.abs(arr).max():g}")


@dataclass(frozen=True)
class BalanceTask:
    """Everything both envs need besides their state: validated once, at construction."""

    model: PlanarChain
    push: PushSpec
    dt: float
    substeps: int
    reward_weights: RewardWeights
    limits: FallLimits
    normalize_actions: bool
    terminate_on_zmp: bool
    data: kt.TaskData
    push_mode: str = "unactuated"

    @classmethod
    def build(
        cls,
        model: PlanarChain | None = None,
        *,
        push: Mapping[str, Any] | PushSpec | None = PAPER_PUSH,
        dt: float = 0.01,
        substeps: int = 1,
        normalize_actions: bool = True,
        reward_weights: RewardWeights | Mapping[str, float] | None = None,
        max_velocity: float = 25.0,
        terminate_on_zmp: bool = False,
        push_mode: str = "unactuated",
        **model_kwargs: Any,
    ) -> BalanceTask:
        """The task of an env, from the env's keyword arguments (their one definition):

        Args:
            model: the robot (default the paper's :class:`~posture_gym.model.FourLinkModel`);
                or ``model_kwargs`` (``masses``, ``lengths``, ``com_fractions``, ...) that
                change the paper's robot or build a :class:`~posture_gym.model.PlanarChain`.
            push: the push after each reset (a :class:`~posture_gym.push.PushSpec` or a dict;
                numbers may be ``(low, high)`` ranges).
            dt: the control step (s); substeps: RK4 steps in each.
            normalize_actions: actions are fractions of the torque limits (else N*m).
            reward_weights: the reward (:class:`RewardWeights` or a dict of its fields).
            max_velocity: a joint faster than this (rad/s) has fallen.
            terminate_on_zmp: also end the episode when the zero-moment point leaves the foot.
            push_mode: ``"unactuated"`` (the paper's: limp joints during a force push, the
                episode starting when it ends) or ``"actuated"`` (the episode starts before
                the push and the controller acts while the force is on); see
                :data:`~posture_gym.push.PUSH_MODES`.

        Every argument is checked (``ValueError`` naming the first bad one)."""
        model = build_model(model, model_kwargs)
        dt, substeps = check_step(dt, substeps)
        normalize_actions = flag("normalize_actions", normalize_actions)
        terminate_on_zmp = flag("terminate_on_zmp", terminate_on_zmp)
        if not normalize_actions and np.ptp(model.torque_limits) > 0:
            raise ValueError("normalize_actions=False needs one torque limit for all joints")
        limits = FallLimits.of(model, max_velocity)
        weights = RewardWeights.parse(reward_weights)
        return cls(
            model,
            PushSpec.parse(push),
            dt,
            substeps,
            weights,
            limits,
            normalize_actions,
            terminate_on_zmp,
            task_data(model, limits, weights, terminate_on_zmp),
            check_push_mode(push_mode),
        )

    # ---------------------------------------------------------------- spaces
    @property
    def action_bound(self) -> float:
        """Largest admissible ``abs(action)``: 1 when normalised, else the torque limit."""
        return 1.0 if self.normalize_actions else float(self.model.torque_limits.max())

    def action_space(self) -> spaces.Box:
        limits = self.model.torque_limits
        high = (np.ones(self.model.n) if self.normalize_actions else limits).astype(np.float32)
        return spaces.Box(-high, high, dtype=np.float32)

    def observation_space(self) -> spaces.Box:
        low, high = self._bounds
        return spaces.Box(low.copy(), high.copy(), dtype=np.float64)

    @cached_property
    def _fields(self) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
        """The chain's and the task's kernel data as plain tuples (see :data:`ENV_STEP_ONE`)."""
        return tuple(self.model.data), tuple(self.data)

    @cached_property
    def _no_force(self) -> Array:
        """No push force on a single robot (the single env's every step outside a push)."""
        return np.zeros(1)

    @cached_property
    def _torque_scale(self) -> Array:
        """The torque limits as a row ``(1, n)``: an action ``(n,)`` times it is ``(1, n)``."""
        return self.model.torque_limits.reshape(1, -1)

    @cached_property
    def _bounds(self) -> tuple[Array, Array]:
        """:func:`observation_bounds` of this task, computed once (every step reads them)."""
        return observation_bounds(self.model, self.limits.max_velocity)

    @cached_property
    def _tiles(self) -> dict[str, Array]:
        """Rows repeated for batches (see :meth:`_rows_for`), by name."""
        return {}

    def _rows_for(self, name: str, row: Array, batch: int) -> Array:
        """``row`` repeated ``batch`` times, ``(batch, len(row))``, kept for the largest batch
        asked for: numpy's elementwise operations against a broadcast row of 4 or 8 cost 6-8
        times those against a whole array (23 against 2.8 us for 4096 robots' states)."""
        tiled = self._tiles.get(name)
        if tiled is None or len(tiled) < batch:
            tiled = self._tiles[name] = np.tile(row.reshape(1, -1), (batch, 1))
        return tiled[:batch]

    def observe(self, x: Array, finite: bool = False) -> Array:
        """The observation of states ``x``: a copy, clipped to :meth:`observation_space`.

        Only a terminal state can lie beyond the bounds (see :func:`observation_bounds`);
        its observation is the nearest point of the box (NaN reads as the box centre), so
        every observation is inside ``observation_space``; ``env.unwrapped.state`` keeps
        the state itself. ``finite``: the caller knows ``x`` holds no NaN (a faster path)."""
        low, high = self._bounds
        if x.ndim == 2 and len(x) > 1:
            low, high = self._rows_for("low", low, len(x)), self._rows_for("high", high, len(x))
        if finite:  # max then min: a state inside the box comes back exactly, as a copy
            return np.minimum(np.maximum(x, low), high)
        if (x >= low).all() and (x <= high).all():  # every step but an episode's last (NaN fails)
            return x.copy()
        with np.errstate(invalid="ignore"):
            return np.clip(np.where(np.isnan(x), 0.5 * (low + high), x), low, high)

    def torques(self, action: ArrayLike, batch: int | None = None) -> Array:
        """Validate an action (``(n,)``, or ``(batch, n)``) and turn it into torques (N*m)
        of shape ``(1, n)`` or ``(batch, n)``.

        Raises ``ValueError`` for a wrong shape, NaN, inf or a value out of range.
        """
        n, bound = self.model.n, self.action_bound
        if np.iscomplexobj(action):
            raise ValueError("actions must be real")
        arr = np.asarray(action, dtype=np.float64)
        expected = (n,) if batch is None else (batch, n)
        if arr.shape != expected:
            what = "action" if batch is None else "actions"
            raise ValueError(f"{what} must have shape {expected}, got {arr.shape}")
        limit = bound * (1.0 + 1e-6)
        if batch is None:  # one action: a check of n floats in Python beats numpy's reductions
            values = arr.tolist()
            total = sum(values)  # NaN or inf anywhere: total - total is NaN
            if not (-limit <= min(values) and max(values) <= limit and total - total == 0.0):
                _raise_bad(arr, bound)
        elif not np.abs(arr).max() <= limit:
            _raise_bad(arr, bound)
        if not self.normalize_actions:
            return arr.reshape(-1, n).copy()
        if batch is None or batch == 1:
            return arr * self._torque_scale
        return arr * self._rows_for("torque scale", self._torque_scale, batch)

    # --------------------------------------------------------------- dynamics
    def step(
        self,
        x: Array,
        tau: Array,
        fell_before: NDArray[np.bool_],
        force: Array | None = None,
        force_time: Array | None = None,
    ) -> tuple[Array, Array, NDArray[np.bool_], Array, Array]:
        """One env step of robots ``x`` (B, 2n) under torques ``tau`` (B, n), with a push
        force ``force`` (B,) (N) at the push point for the step's first ``force_time`` (B,)
        seconds (a push the controller acts in; none if left out).

        Returns the new states, rewards, terminations (a fall; one already during the
        push in ``fell_before``; with ``terminate_on_zmp`` the ZMP off the foot), the
        ZMP of the step's torque at its start state and the centres of mass (B, 2).
        """
        x, tau, fell_before = kernel_array(x), kernel_array(tau), kernel_array(fell_before, np.bool_)
        B = len(x)
        if (force is None) != (force_time is None):
            raise ValueError("force and force_time go together: give both (a push) or neither")
        if force is None:
            force = force_time = self._no_force if B == 1 else np.zeros(B)
        force, force_time = kernel_array(force), kernel_array(force_time)
        _check_batch(self.model.n, x, tau, fell_before, force, force_time)
        out, reward, zmp = np.empty_like(x), np.empty(B), np.empty(B)
        terminated, com = np.empty(B, dtype=np.bool_), np.empty((B, 2))
        env_step(
            self.model.data,
            self.data,
            x,
            tau,
            force,
            force_time,
            fell_before,
            self.dt / self.substeps,
            self.substeps,
            False,
            out,
            reward,
            terminated,
            zmp,
            com,
        )
        if not math.isfinite(out.sum() + reward.sum()):  # one test per step; rows only if it fails
            # the simulation blew up (a tiny robot under a huge push): a fall
            rows = np.flatnonzero(~np.isfinite(reward) | ~np.isfinite(out).all(axis=1))
            self._fall_where_blown_up(out, tau, reward, terminated, rows)
        return out, reward, terminated, zmp, com

    def _fall_where_blown_up(
        self, out: Array, tau: Array, reward: Array, terminated: NDArray[np.bool_], rows: NDArray[np.intp]
    ) -> None:
        """Robots ``rows`` whose simulation blew up (a tiny robot under a huge push) fell:
        their reward is a fallen robot's, their episode over."""
        reward[rows] = self.reward(out[rows], tau[rows], np.zeros(len(rows), dtype=np.bool_))
        terminated[rows] = True

    def step_one(
        self, x: Array, tau: Array, fell_before: NDArray[np.bool_], force: Array, force_time: Array
    ) -> tuple[Array, float, bool, float, Array, bool]:
        """:meth:`step` of one robot for the single env, whose arrays are already the
        kernel's (``x`` (1, 2n), ``tau`` (1, n) float64, ``fell_before`` (1,) bool, ``force``
        and ``force_time`` (1,)): the same kernel call, without the batch's conversions.

        Returns the new state (1, 2n), the reward, terminated, the ZMP, the centre of mass
        (1, 2) and whether the state and reward are finite (if not, :meth:`step`'s repair
        is applied: a blown-up simulation is a fall).
        """
        out, reward, zmp = np.empty_like(x), np.empty(1), np.empty(1)
        terminated, com = np.empty(1, dtype=np.bool_), np.empty((1, 2))
        h, substeps = self.dt / self.substeps, self.substeps
        args = (x, tau, force, force_time, fell_before, h, substeps, False, out, reward, terminated, zmp, com)
        ENV_STEP_ONE(*self._fields, *args)
        finite = math.isfinite(sum(out[0].tolist()) + reward[0])
        if not finite:
            self._fall_where_blown_up(out, tau, reward, terminated, np.zeros(1, dtype=np.intp))
        return out, float(reward[0]), bool(terminated[0]), float(zmp[0]), com, finite

    def reward(self, x: Array, tau: Array, standing: NDArray[np.bool_]) -> Array:
        """The env's reward (B,) for states ``x`` (B, 2n) reached under torques ``tau`` (B, n),
        ``standing`` saying which stand (for a simulator other than the chain's kernels)."""
        return self._per_step(REWARD, x, tau, standing, ())

    def reward_terms(self, x: Array, tau: Array, standing: NDArray[np.bool_]) -> Array:
        """The per-step reward terms (B, 3) behind f1-f3 (see :class:`RewardWeights`,
        ``form="linear"``) of states ``x`` (B, 2n) reached under torques ``tau`` (B, n)."""
        return self._per_step(REWARD_TERMS, x, tau, standing, (3,))

    def _per_step(
        self, kernel: Any, x: Array, tau: Array, standing: NDArray[np.bool_], shape: tuple[int, ...]
    ) -> Array:
        """A per-step kernel of the task's constants, states, torques and standing flags; a
        state that is not finite (the simulation diverged) is scored as its observation, so
        every reward is finite."""
        out = np.empty((len(x), *shape))
        x, tau = kernel_array(x, dtype=np.float64), kernel_array(tau, dtype=np.float64)
        bad = ~np.isfinite(x).all(axis=1)
        if bad.any():  # a diverged state is scored as its observation, the nearest point of the box
            x = x.copy()
            x[bad] = self.observe(x[bad])
        kernel(self.data, x, tau, kernel_array(standing, dtype=np.bool_), out)
        return out


def post_push(
    model: PlanarChain,
    push: PushSpec | Mapping[str, Any] | None,
    dt: float,
    substeps: int = 1,
    start: ArrayLike | None = None,
    *,
    magnitudes: ArrayLike | None = None,
    durations: ArrayLike | None = None,
    limits: FallLimits | None = None,
) -> tuple[Array, NDArray[np.bool_]]:
    """The states just after ``push`` and whether each robot fell during it: the one place the
    chain model simulates a push (the envs, :class:`~posture_gym.tuning.PostureProblem` and
    the envelopes all call it).

    A force push is integrated under zero torque for exactly its duration, in RK4 steps of
    ``dt / substeps``, and stops at the first fallen state (``limits``: the fall test, the
    default :class:`FallLimits` if None); an impulse is applied at once.

    Args:
        model: the robot.
        push: a fixed push (a :class:`~posture_gym.push.PushSpec` or any form it parses).
        dt, substeps: the control step (s) and the RK4 steps in each.
        start: the pre-push states, ``(2n,)`` or ``(B, 2n)`` (default: upright at rest).
        magnitudes, durations: ``(B,)`` sizes and durations of each robot's own push of
            ``push``'s kind (drawn pushes, envelopes); default ``push``'s own.
        limits: the fall test of the push.

    Returns:
        ``(x, fell)``: states ``(B, 2n)`` and flags ``(B,)``.
    """
    if not isinstance(model, PlanarChain):
        raise ValueError(f"model must be a PlanarChain, got {type(model).__name__}")
    spec = PushSpec.parse(push)
    x0 = np.atleast_2d(np.asarray(model.upright_state if start is None else start, dtype=np.float64))
    if x0.ndim != 2 or x0.shape[1] != model.state_dim or not np.all(np.isfinite(x0)):
        raise ValueError(f"start states must be finite, of shape (B, {model.state_dim}); got {x0.shape}")
    if magnitudes is None or durations is None:
        spec = spec.fixed("post_push")
    mag = _per_robot(magnitudes, spec.magnitude, "magnitudes", MAX_MAGNITUDE, nonnegative=False)
    dur = _per_robot(durations, spec.duration, "durations", MAX_DURATION, nonnegative=True)
    if spec.kind == "none" and (np.any(mag) or np.any(dur)):
        raise ValueError("per-robot magnitudes or durations need a push of a kind, not no push")
    if spec.kind == "impulse" and np.any(dur):
        raise ValueError("an impulse has no duration: durations must be 0 or left out")
    given = {len(a) for a, v in ((mag, magnitudes), (dur, durations)) if v is not None}
    if len(given) > 1:
        raise ValueError(f"magnitudes and durations must be as many, got {sorted(given)}")
    B = given.pop() if given else len(x0)
    if len(x0) not in (1, B):
        raise ValueError(f"{len(x0)} start states for {B} pushes")
    x0 = np.broadcast_to(x0, (B, model.state_dim))
    mag, dur = kernel_array(np.broadcast_to(mag, (B,))), kernel_array(np.broadcast_to(dur, (B,)))
    dt, substeps = check_step(dt, substeps)
    steps = float(dur.max(initial=0.0)) / dt * substeps
    if spec.kind == "force" and steps > MAX_PUSH_STEPS:
        raise ValueError(
            f"a push of {dur.max():g} s in RK4 steps of {dt / substeps:g} s is {steps:.3g} steps, "
            f"more than the {MAX_PUSH_STEPS:.0e} a push may take: lengthen dt or shorten the push"
        )
    data = task_data(model, FallLimits.of(model, 25.0) if limits is None else limits)
    return _simulate_push(model, data, spec.kind, kernel_array(x0), mag, dur, dt / substeps)


def _simulate_push(
    model: PlanarChain, data: kt.TaskData, kind: str, x0: Array, mag: Array, dur: Array, h: float
) -> tuple[Array, NDArray[np.bool_]]:
    """:func:`post_push`'s simulation of checked pushes: a force in the env step's kernel
    (its push mode: RK4 steps of ``h``), an impulse by the impulse map."""
    B = len(x0)
    out, fell = np.empty_like(x0), np.empty(B, dtype=np.bool_)
    if kind == "force":
        no, reward, zmp, com = np.zeros(B, dtype=np.bool_), np.empty(B), np.empty(B), np.empty((B, 2))
        zero = np.zeros((B, model.n))
        env_step(model.data, data, x0, zero, mag, dur, no, h, 1, True, out, reward, fell, zmp, com)
        return out, fell
    out[:] = x0
    if kind == "impulse":
        n = model.n
        out[:, n:] = model.apply_impulse(x0[:, :n], x0[:, n:], np.stack([mag, np.zeros(B)], axis=1))
    STANDING(model.data, data, out, fell)
    np.logical_not(fell, out=fell)  # standing_batch says which stand
    return out, fell


def _per_robot(values: ArrayLike | None, default: Any, name: str, maximum: float, nonnegative: bool) -> Array:
    """A push's per-robot sizes or durations (its own, once, if none are given), checked as a
    push's numbers are."""
    if values is None:
        return np.array([default], dtype=np.float64)
    arr = np.asarray(values)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be numbers, got {values!r:.60}")
    arr = arr.astype(np.float64)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be one number per robot, got shape {arr.shape}")
    arr = arr.reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite numbers, got {arr[~np.isfinite(arr)][:3].tolist()}")
    if nonnegative and arr.min(initial=0.0) < 0:
        raise ValueError(f"{name} must be >= 0, got {arr.min():g}")
    if np.abs(arr).max(initial=0.0) > maximum:
        raise ValueError(f"{name} must be at most {maximum:g} in size, got {np.abs(arr).max():g}")
    return arr


def push_force_time(duration: ArrayLike, dt: float, step: ArrayLike) -> Array:
    """The seconds of control step ``step`` (0 the first) that a force push of ``duration``
    seconds, starting with step 0, acts in (0 after it; a fraction of ``dt`` in the step
    it ends in): the one schedule of a push the controller acts in (``push_mode=
    "actuated"``), for the envs and the replays alike."""
    return np.clip(np.asarray(duration, dtype=np.float64) - np.asarray(step) * dt, 0.0, dt)


def check_options(options: Mapping[str, Any] | None) -> Mapping[str, Any]:
    """Validate ``reset(options=...)``: only ``push`` and ``initial_state`` are known."""
    options = {} if options is None else options
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict, got {type(options).__name__}")
    unknown = set(options) - set(OPTION_KEYS)
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; expected keys among {OPTION_KEYS}")
    return options


def initial_state(options: Mapping[str, Any], model: PlanarChain) -> Array:
    """The pre-push state: ``options["initial_state"]`` or upright at rest; ``(2n,)``."""
    x0 = np.array(options.get("initial_state", model.upright_state), dtype=np.float64)
    if x0.shape != (model.state_dim,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"initial_state must be {model.state_dim} finite numbers, got {x0!r}")
    return x0
