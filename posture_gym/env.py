"""``FourLinkImpulse-v0``: keep a four-link humanoid upright after a push at the shoulder."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from posture_gym.model import UPRIGHT_STATE, FourLinkModel
from posture_gym.push import PAPER_PUSH, PushSpec, apply_push
from posture_gym.render import StickFigure
from posture_gym.task import BalanceTask, RewardWeights, action_to_torque, step_reward

_OPTION_KEYS = ("push", "initial_state")


def check_options(options: Mapping[str, Any] | None) -> Mapping[str, Any]:
    """Validate ``reset(options=...)``: only ``push`` and ``initial_state`` are known."""
    options = {} if options is None else options
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict, got {type(options).__name__}")
    unknown = set(options) - set(_OPTION_KEYS)
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; expected keys among {_OPTION_KEYS}")
    return options


def initial_state(options: Mapping[str, Any]) -> NDArray[np.float64]:
    """The pre-push state: ``options["initial_state"]`` or upright at rest."""
    x0 = np.array(options.get("initial_state", UPRIGHT_STATE), dtype=np.float64)
    if x0.shape != (8,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"initial_state must be 8 finite numbers, got {x0!r}")
    return x0


class FourLinkImpulseEnv(gym.Env[NDArray[np.float64], NDArray[np.float32]]):
    """
    ## Description

    The four-link inverted pendulum of Kim et al. (calf, thigh, torso and arm as
    massless links with point masses; Table I of the paper), standing on a foot
    with a pinned ankle. At every reset the robot stands upright at rest and is
    pushed horizontally at the shoulder; the episode starts when the push ends,
    and the task is to bring the robot back upright with little torque.
    The physics lives in :class:`posture_gym.model.FourLinkModel`; ``step``
    integrates it with RK4 at ``dt = 0.01`` s (``substeps`` RK4 steps per ``dt``).

    ## Action Space

    ``Box(-1, 1, (4,), float32)``: joint torques as fractions of the torque limit
    (500 N*m by default), so ``tau = action * torque_limit``. With
    ``normalize_actions=False`` the action is the torque itself, ``Box(-limit,
    limit)``. An action of the wrong shape, with NaN or inf, or outside the box
    raises ``ValueError``.

    | Num | Action                        | Unit           |
    |-----|-------------------------------|----------------|
    | 0   | ankle torque (calf)           | fraction / N*m |
    | 1   | knee torque (thigh on calf)   | fraction / N*m |
    | 2   | hip torque (torso on thigh)   | fraction / N*m |
    | 3   | shoulder torque (arm on torso)| fraction / N*m |

    ## Observation Space

    ``Box((8,), float64)``, the full state ``[q1, q2, q3, q4, dq1, dq2, dq3, dq4]``
    and nothing else (it is Markov). ``q1`` is the calf's absolute angle from the
    +x axis (upright ``pi/2``), ``q2..q4`` the relative knee, hip and shoulder
    angles (the arm hangs at ``q4 = pi``). Bounds: each joint range (see
    ``FourLinkModel.joint_ranges``) widened by 1 rad, velocities +-2 ``max_velocity``.

    | Num | Observation        | Min                 | Max                 | Unit  |
    |-----|--------------------|---------------------|---------------------|-------|
    | 0   | ankle angle q1     | 45 deg - 1 rad      | 135 deg + 1 rad     | rad   |
    | 1   | knee angle q2      | -5 deg - 1 rad      | 140 deg + 1 rad     | rad   |
    | 2   | hip angle q3       | -110 deg - 1 rad    | 30 deg + 1 rad      | rad   |
    | 3   | shoulder angle q4  | 95 deg - 1 rad      | 320 deg + 1 rad     | rad   |
    | 4-7 | joint velocities   | -2 max_velocity     | 2 max_velocity      | rad/s |

    ## Rewards

    ``r = 0.5 + 0.5 exp(-(5 |q - q*|^2 + 0.1 |dq|^2 + 0.5 |tau / tau_max|^2))`` in
    (0.5, 1] with ``q* = [pi/2, 0, 0, pi]``: half for every step that ends standing
    (so the step that falls earns less than 0.5), half for being upright, still and
    unforced. Weights (``angle``, ``velocity``, ``torque``,
    ``alive``) settable with ``reward_weights``.

    ## Starting State

    Upright at rest, ``x = [pi/2, 0, 0, pi, 0, 0, 0, 0]`` (or ``options["initial_state"]``),
    then the push under zero torque: by default the paper's 20 N at the shoulder
    for 0.5 s, integrated exactly; or an instantaneous impulse
    ``dq+ = dq- + M^-1 J_s^T p``. The first observation is the post-push state.
    Push dicts (env kwarg ``push``, replaced per reset by ``options["push"]``):
    ``{"force": 20.0, "duration": 0.5}``, ``{"impulse": 10.0}`` or ``None``; any
    number may be a ``(low, high)`` range drawn with ``np_random``.

    ## Episode End

    * Termination (a fall): a joint goes more than 10 degrees past its range (the
      ranges read from the paper's garbled table; smaller overshoots of a recovering
      controller are not falls), the centre of mass leaves the foot
      ``[-foot_heel, foot_toe]`` (ankle at x = 0), a joint speed exceeds
      ``max_velocity`` (25 rad/s) or the state is not finite. With
      ``terminate_on_zmp=True`` also when the zero-moment point leaves the foot.
      If the push itself topples the robot, ``info["fell_during_push"]`` is True
      and the first step terminates.
    * Truncation: 500 steps (5 s), by ``gym.make``'s ``TimeLimit``.

    Stepping again after termination warns and returns the same observation with
    reward 0, as Gymnasium's classic-control envs do.

    ## Info

    ``time`` (s since the push ended), ``com`` (centre of mass, m), ``zmp`` (x of the
    zero-moment point, m, for the torque applied during the step, at the state
    where the step began; 0 at reset, when no torque has acted), ``torque``
    (applied, N*m). Reset adds ``push`` (the sampled kind, magnitude and duration)
    and ``fell_during_push``.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import posture_gym
    >>> env = gym.make("FourLinkImpulse-v0", push={"force": (10.0, 30.0), "duration": 0.5})
    >>> obs, info = env.reset(seed=0, options={"push": {"impulse": 8.0}})
    >>> obs.shape
    (8,)

    ```

    ``model`` (a :class:`FourLinkModel`) or its keyword arguments (``masses``,
    ``lengths``, ``com_fractions``, ``gravity``, ``torque_limit``, ``joint_ranges``,
    ``foot_heel``, ``foot_toe``); ``push``; ``dt``; ``substeps``;
    ``normalize_actions``; ``reward_weights``; ``max_velocity``;
    ``terminate_on_zmp``; ``render_mode`` (``"rgb_array"`` or ``"human"``);
    ``render_size`` (width, height).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        render_mode: str | None = None,
        model: FourLinkModel | None = None,
        push: Mapping[str, Any] | None = PAPER_PUSH,
        dt: float = 0.01,
        substeps: int = 1,
        normalize_actions: bool = True,
        reward_weights: RewardWeights | Mapping[str, float] | None = None,
        max_velocity: float = 25.0,
        terminate_on_zmp: bool = False,
        render_size: tuple[int, int] = (480, 480),
        **model_kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.task = BalanceTask.build(
            model,
            model_kwargs,
            push,
            dt,
            substeps,
            normalize_actions,
            reward_weights,
            max_velocity,
            terminate_on_zmp,
        )
        self.model, self.dt = self.task.model, self.task.dt
        self.action_space = self.task.action_space()
        self.observation_space = self.task.observation_space()
        self.render_mode = render_mode
        self.render_size = render_size
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self._renderer: StickFigure | None = None
        self._bound, self._scale = self.task.action_bound, self.task.action_scale
        self._limit = tuple(float(v) for v in self.model.torque_limit)
        self._push_cache: dict[tuple, list[float]] = {}
        self._state: list[float] | None = None
        self._time = 0.0
        self._zmp = 0.0
        self._push_force = 0.0
        self._terminated = False
        self._fell_during_push = False

    # ---------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        super().reset(seed=seed)
        options = check_options(options)
        push = PushSpec.parse(options["push"]) if "push" in options else self.task.push
        magnitude, duration = push.sample(self.np_random)
        self._state = self._post_push(initial_state(options), push.kind, magnitude, duration)
        self._time, self._zmp, self._terminated = 0.0, 0.0, False
        self._push_force = magnitude if push.kind != "none" else 0.0
        com = self.model.com_components(self._state[:4])
        self._fell_during_push = not self.task.is_standing(self._state)
        info = {
            "time": 0.0,
            "com": np.array(com),
            "zmp": 0.0,
            "torque": np.zeros(4),
            "push": {"kind": push.kind, "magnitude": magnitude, "duration": duration},
            "fell_during_push": self._fell_during_push,
        }
        if self.render_mode == "human":
            self.render()
        return np.array(self._state), info

    def _post_push(self, x0: NDArray, kind: str, magnitude: float, duration: float) -> list[float]:
        """Simulate the push (memoised: a fixed push is simulated once, not every reset)."""
        key = (kind, magnitude, duration, *x0.tolist())
        state = self._push_cache.get(key)
        if state is None:
            task = self.task
            state = [
                float(v)
                for v in apply_push(
                    self.model,
                    x0.tolist(),
                    kind,
                    magnitude,
                    duration,
                    task.dt,
                    task.substeps,
                    standing=task.is_standing,
                )
            ]
            if len(self._push_cache) >= 256:
                self._push_cache.clear()
            self._push_cache[key] = state
        return list(state)

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        tau = action_to_torque(action, self._bound, self._scale)
        if self._terminated:
            gym.logger.warn(
                "step() called after the episode terminated; call reset(). "
                "Returning the terminal observation with reward 0."
            )
            return np.array(self._state), 0.0, True, False, self._info(tau)
        model, task = self.model, self.task
        h = task.dt / task.substeps
        new, zmp = model.rk4_components(self._state, tau, h)
        for _ in range(task.substeps - 1):
            new = model.rk4_components(new, tau, h)[0]
        self._state, self._zmp, self._push_force = list(new), zmp, 0.0
        self._time += task.dt
        q, dq = new[:4], new[4:]
        com_x, com_y = model.com_components(q)
        fell = self._fell_during_push or not task.limits.standing(q, dq, com_x)
        if task.terminate_on_zmp and not task.zmp_on_foot(zmp):
            fell = True
        self._terminated = fell
        lim = self._limit
        frac = (tau[0] / lim[0], tau[1] / lim[1], tau[2] / lim[2], tau[3] / lim[3])
        reward = step_reward(q, dq, frac, task.reward_weights, math.exp, not fell)
        if self.render_mode == "human":
            self.render()
        info = {"time": self._time, "com": np.array([com_x, com_y]), "zmp": zmp, "torque": np.array(tau)}
        return np.array(new), reward, fell, False, info

    def _info(self, tau: list[float]) -> dict[str, Any]:
        x = self._state
        com = self.model.com_components(x[:4])
        return {"time": self._time, "com": np.array(com), "zmp": self._zmp, "torque": np.array(tau)}

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or "
                "'human' to gym.make('FourLinkImpulse-v0', ...)"
            )
            return None
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            self._renderer = StickFigure(
                self.model,
                *self.render_size,
                human=self.render_mode == "human",
                fps=self.metadata["render_fps"],
            )
        q = self._state[:4]
        if self.render_mode == "human":
            self._renderer.show(q, self._time, self._push_force, self._zmp)
            return None
        return self._renderer.rgb(q, self._time, self._push_force, self._zmp)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------- helpers
    @property
    def state(self) -> NDArray[np.float64] | None:
        """The current state (a copy), or None before the first reset."""
        return None if self._state is None else np.array(self._state)

    @property
    def time(self) -> float:
        """Seconds since the push ended."""
        return self._time
