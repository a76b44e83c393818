"""``ILQRPolicy``: a 12-weight vector turned into a controller that acts in the env.

At the start of an episode the policy plans with :class:`posture_gym.control.ilqr.ILQR` from
the observed post-push state, then acts open loop (the planned torques) or closed
loop (planned torques plus the ILQR feedback gains on the measured state, clipped
to the torque limits). ``predict(obs, state, episode_start, deterministic)`` has
stable-baselines3's signature, so ``evaluate_policy(policy, vec_env)`` scores it; the
``state`` it returns is each env's step counter.

    >>> import gymnasium as gym, posture_gym
    >>> env = gym.make("FourLinkImpulse-v0")
    >>> policy = ILQRPolicy([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])
    >>> obs, _ = env.reset(seed=0)
    >>> action, state = policy.predict(obs, episode_start=True)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import choice
from posture_gym.control.discretization import discretize
from posture_gym.control.ilqr import ILQR, ILQRResult
from posture_gym.control.lqr import STARTS, solve_started
from posture_gym.model import FourLinkModel

LOOPS = ("closed", "open")


def cost_weights(weights: ArrayLike, n: int) -> NDArray[np.float64]:
    """A controller's ``n`` cost weights as floats: real numbers, finite and >= 0, of shape
    ``(n,)``; anything else is a ``ValueError`` naming what is wrong."""
    try:
        w = np.asarray(weights)
        if w.dtype.kind not in "iuf":
            raise TypeError
        w = w.astype(np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"weights must be {n} real numbers, got {weights!r:.60}") from None
    if w.shape != (n,):
        raise ValueError(f"weights must have shape ({n},), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights must be finite and >= 0, got {w.tolist()}")
    return w


def predict_inputs(
    observation: ArrayLike, state: ArrayLike | None, episode_start: ArrayLike | None, n: int
) -> tuple[NDArray[np.float64], bool, NDArray[np.int64], NDArray[np.bool_]]:
    """SB3's ``predict`` arguments as arrays: observations (n_envs, n), whether one was given
    alone, each env's step count (``state``; zeros if None) and which envs start an episode
    (``episode_start``; if None, as in SB3's recurrent policies: every env when ``state`` is
    None, none when a ``state`` is passed back). An observation of the wrong shape, NaN or infinite is
    a ``ValueError`` naming it."""
    obs = np.asarray(observation, dtype=np.float64)
    single = obs.ndim == 1
    obs = np.atleast_2d(obs)
    if obs.ndim != 2 or obs.shape[1] != n:
        raise ValueError(f"observation must have shape ({n},) or (n_envs, {n}), got {np.shape(observation)}")
    if not np.all(np.isfinite(obs)):
        bad = np.argwhere(~np.isfinite(obs))[0]
        raise ValueError(f"observation must be finite: env {bad[0]}, entry {bad[1]} is {obs[tuple(bad)]}")
    n_envs = len(obs)
    if n_envs == 0:
        raise ValueError(f"observation holds no env: shape {np.shape(observation)}")
    return obs, single, _step_counts(state, n_envs), _starts(episode_start, n_envs, state is None)


def _step_counts(state: ArrayLike | None, n_envs: int) -> NDArray[np.int64]:
    """``state`` of ``predict``: one whole step count >= 0 per env (zeros if None)."""
    if state is None:
        return np.zeros(n_envs, dtype=np.int64)
    given = np.asarray(state)
    if given.size != n_envs or given.dtype.kind not in "iuf" or not np.all(np.isfinite(given)):
        raise ValueError(f"state must be one whole step count per env ({n_envs}), got {state!r:.80}")
    if not np.all(given == np.round(given)) or np.any(given < 0):
        raise ValueError(f"state must be whole step counts >= 0, got {state!r:.80}")
    return given.astype(np.int64).reshape(n_envs)


def _starts(episode_start: ArrayLike | None, n_envs: int, default: bool = True) -> NDArray[np.bool_]:
    """``episode_start`` of ``predict``: one bool (or 0/1), or one per env (``default`` for
    every env if None)."""
    if episode_start is None:
        return np.full(n_envs, default)
    given = np.asarray(episode_start)
    if given.size not in (1, n_envs) or not (
        given.dtype.kind == "b" or (given.dtype.kind in "iu" and np.all((given == 0) | (given == 1)))
    ):
        raise ValueError(
            f"episode_start must be one bool, or one per env ({n_envs}), got {episode_start!r:.80}"
        )
    return np.broadcast_to(given.astype(bool).reshape(-1), (n_envs,)).copy()


class Plan:
    """Planned trajectories and gains for a batch of robots: what a controller follows.

    ``x`` (P, N+1, n), ``u`` (P, N, m), ``K`` (P, N, m, n). ``torque(k, x)`` is the
    control at step ``k`` for measured states ``x`` (P, n); past the horizon the last
    step's control law is held.
    """

    def __init__(
        self, x: NDArray, u: NDArray, K: NDArray, limits: tuple[NDArray, NDArray], loop: str
    ) -> None:
        choice("loop", loop, LOOPS)
        self.x, self.u, self.K, self.limits, self.loop = x, u, K, limits, loop

    @classmethod
    def from_result(cls, result: ILQRResult, limits: tuple[NDArray, NDArray], loop: str) -> Plan:
        x, u, K = result.x, result.u, result.K
        if not result.batched:
            x, u, K = x[None], u[None], K[None]
        return cls(x, u, K, limits, loop)

    @property
    def horizon(self) -> int:
        return self.u.shape[1]

    def torque(self, k: ArrayLike, x: NDArray, rows: ArrayLike | None = None) -> NDArray:
        """Torques (len(x), m) at steps ``k`` (scalar or per row) for states ``x``."""
        rows = np.arange(len(x)) if rows is None else np.asarray(rows)
        k = np.minimum(np.broadcast_to(np.asarray(k), rows.shape), self.horizon - 1)
        u = self.u[rows, k]
        if self.loop == "closed":
            dx = x - self.x[rows, k]
            u = u + np.einsum("pij,pj->pi", self.K[rows, k], dx)
        return np.clip(u, self.limits[0], self.limits[1])


class ILQRPolicy:
    """An ILQR controller with fixed cost weights, usable like an SB3 model.

    Args:
        weights: the ``3n`` weights ``[q_angle (n), q_velocity (n), r_torque (n)]`` (12 for
            the paper's robot).
        ilqr: the solver (default: ``ILQR(discretize(FourLinkModel(), 0.01), horizon=500)``).
        max_iter: ILQR iterations per plan (paper: 3); ``tol`` to converge instead.
        loop: ``"closed"`` (default, feedback gains) or ``"open"`` (planned torques).
        normalize_actions: return actions as fractions of the torque limit, as the
            env expects by default.
        init: the ILQR start: one of :meth:`ILQR.solve`'s, or a guess of
            :data:`~posture_gym.control.lqr.GUESSES` (the start posture's gravity torque, the LQR
            about upright; :func:`~posture_gym.control.lqr.solve_started`).
    """

    def __init__(
        self,
        weights: ArrayLike,
        ilqr: ILQR | None = None,
        max_iter: int = 3,
        tol: float | None = None,
        loop: str = "closed",
        normalize_actions: bool = True,
        init: str = "hold",
    ) -> None:
        choice("loop", loop, LOOPS)
        choice("init", init, STARTS)
        self.ilqr = ilqr if ilqr is not None else ILQR(discretize(FourLinkModel(), 0.01), horizon=500)
        n = self.ilqr.n + self.ilqr.m
        w = cost_weights(weights, n)
        self.weights, self.max_iter, self.tol, self.loop, self.init = w, max_iter, tol, loop, init
        limits = self.ilqr.limits
        self.limits = (
            limits if limits is not None else (np.full(self.ilqr.m, -np.inf), np.full(self.ilqr.m, np.inf))
        )
        self.action_scale = self.limits[1] if normalize_actions else np.ones(self.ilqr.m)
        if normalize_actions and not np.all(np.isfinite(self.action_scale)):
            raise ValueError("normalize_actions needs finite torque limits")
        self.plan: Plan | None = None
        self.model: Any = getattr(self.ilqr.dynamics, "model", None)
        self.dt: float | None = getattr(self.ilqr.dynamics, "dt", None)

    def replan(self, obs: ArrayLike, rows: NDArray | None = None) -> None:
        """Plan from states ``obs`` (P, n) in one batched solve; with ``rows``, replace
        only those robots' plans (the others keep theirs)."""
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        weights = np.tile(self.weights, (len(obs), 1))
        res = solve_started(self.ilqr, obs, weights, self.init, self.max_iter, self.tol)
        new = Plan.from_result(res, self.limits, self.loop)
        if rows is None or self.plan is None:
            self.plan = new
        else:
            self.plan.x[rows], self.plan.u[rows], self.plan.K[rows] = new.x, new.u, new.K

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
            state: each env's step in its plan, as the previous call returned it (``None``
                on the first call).
            episode_start: True for an env whose observation starts an episode (a fresh
                post-push state): it is planned anew. If None: every env when ``state``
                is None, none when a ``state`` is passed back (as SB3 reads it).
            deterministic: accepted for compatibility; the controller is deterministic.

        Returns:
            The actions ``(n,)`` or ``(n_envs, n)`` (fractions of the torque limits with
            ``normalize_actions``, else N m) and the next state, to pass back.

        Raises:
            ValueError: an observation of the wrong shape, or NaN or infinite.
        """
        obs, single, steps, starts = predict_inputs(observation, state, episode_start, self.ilqr.n)
        n_envs = len(obs)
        if self.plan is None or len(self.plan.x) != n_envs:
            self.replan(obs)
            steps[:] = 0
        elif starts.any():
            rows = np.flatnonzero(starts)
            self.replan(obs[rows], rows)
            steps[rows] = 0
        torque = self.plan.torque(steps, obs)
        action = (torque / self.action_scale).astype(np.float32)
        if single:
            action = action[0]
        return action, steps + 1
