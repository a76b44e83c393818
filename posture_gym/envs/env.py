"""``FourLinkImpulse-v0``: keep a four-link humanoid upright after a push at the shoulder."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from posture_gym.envs.base import BalanceEnv
from posture_gym.push import PushSpec, acts_during
from posture_gym.task import BalanceTask, initial_state, post_push, push_force_time


class FourLinkImpulseEnv(BalanceEnv):
    """
    ## Description

    The four-link inverted pendulum of Kim et al. (calf, thigh, torso and arm as
    massless links with point masses; Table I of the paper), standing on a foot
    with a pinned ankle. At every reset the robot stands upright at rest and is
    pushed horizontally at the shoulder; the episode starts when the push ends,
    and the task is to bring the robot back upright with little torque.
    Any other planar chain runs too (``model=PlanarChain(...)``): the spaces are
    sized from its number of links ``n`` (4 below). The physics is
    :class:`posture_gym.model.PlanarChain`'s compiled kernels; ``step`` integrates it
    with RK4 at ``dt = 0.01`` s (``substeps`` RK4 steps per ``dt``), through the same
    task kernel as the native vector env.

    ## Action Space

    ``Box(-1, 1, (n,), float32)``: joint torques as fractions of the torque limits
    (500 N*m by default), so ``tau = action * torque_limits``. With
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

    ``Box((2n,), float64)``, the full state ``[q1, q2, q3, q4, dq1, dq2, dq3, dq4]``
    and nothing else (it is Markov). ``q1`` is the calf's absolute angle from the
    +x axis (upright ``pi/2``), ``q2..q4`` the relative knee, hip and shoulder
    angles (the arm hangs at ``q4 = pi``). Bounds: each joint range (see
    ``PlanarChain.joint_ranges``) widened by 1 rad, velocities +-2 ``max_velocity``.
    Only a terminal state can lie beyond them (an extreme push, a huge ``dt``); its
    observation is clipped into the box, and ``env.unwrapped.state`` is the state itself.

    | Num | Observation        | Min                 | Max                 | Unit  |
    |-----|--------------------|---------------------|---------------------|-------|
    | 0   | ankle angle q1     | 45 deg - 1 rad      | 135 deg + 1 rad     | rad   |
    | 1   | knee angle q2      | -5 deg - 1 rad      | 140 deg + 1 rad     | rad   |
    | 2   | hip angle q3       | -110 deg - 1 rad    | 30 deg + 1 rad      | rad   |
    | 3   | shoulder angle q4  | 95 deg - 1 rad      | 320 deg + 1 rad     | rad   |
    | 4-7 | joint velocities   | -2 max_velocity     | 2 max_velocity      | rad/s |

    ## Rewards

    ``r = 0.5 + 0.5 exp(-(5 |q - q*|^2 + 0.1 |dq|^2 + 0.5 |tau / tau_max|^2))`` in
    (0.5, 1] with ``q* = [pi/2, 0, 0, pi]`` (the chain's ``upright_q``): half for every
    step that ends standing (so the step that falls earns less than 0.5), half for
    being upright, still and unforced. Weights (``angle``, ``velocity``, ``torque``,
    ``alive``) settable with ``reward_weights``. ``reward_weights={"form": "linear"}``
    gives instead the weighted sum of the per-step terms behind f1-f3 (posture error,
    torque, recovered; :class:`posture_gym.task.RewardWeights`), which is what
    ``mo_gymnasium.LinearReward`` makes of ``mo-FourLinkImpulse-v0``'s vector reward.

    ## Starting State

    Upright at rest, ``x = [pi/2, 0, 0, pi, 0, 0, 0, 0]`` (or ``options["initial_state"]``),
    then the push under zero torque: by default the paper's 20 N at the shoulder
    for 0.5 s, integrated exactly; or an instantaneous impulse
    ``dq+ = dq- + M^-1 J_s^T p``. The first observation is the post-push state.
    With ``push_mode="actuated"`` a force push is not over at reset: the first
    observation is the state before it, and the force acts during the first steps (for
    exactly its duration, a step partly under it split in two) while the controller's
    torques act too; ``info["time"]`` then counts from the push's start.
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
      If the push itself topples the robot, the push stops at the first fallen state,
      ``info["fell_during_push"]`` is True and the first step terminates.
    * Truncation: 500 steps (5 s), by ``gym.make``'s ``TimeLimit``.

    Stepping again after termination warns and returns the same observation with
    reward 0, as Gymnasium's classic-control envs do.

    ## Info

    ``time`` (s since the push ended), ``com`` (centre of mass, m), ``zmp`` (x of the
    zero-moment point, m, for the torque applied during the step, at the state
    where the step began; 0 at reset, when no torque has acted), ``torque``
    (applied, N*m) and ``fell_during_push``. Reset adds ``push`` (the sampled kind,
    magnitude and duration).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import posture_gym
    >>> env = gym.make("FourLinkImpulse-v0", push={"force": (10.0, 30.0), "duration": 0.5})
    >>> obs, info = env.reset(seed=0, options={"push": {"impulse": 8.0}})
    >>> obs.shape
    (8,)
    >>> from posture_gym.model import PlanarChain
    >>> five = PlanarChain(masses=(17.5, 17.5, 13.0, 13.0, 8.75), lengths=(0.5, 0.5, 0.5, 0.5, 1.0),
    ...                    upright_q=(1.5708, 0, 0, 0, 3.1416), push_link=3)
    >>> gym.make("FourLinkImpulse-v0", model=five).observation_space.shape
    (10,)

    ```

    ``render_mode`` (``"rgb_array"`` or ``"human"``), ``render_size`` (width, height), and
    the task's, defined and checked in one place (:meth:`posture_gym.task.BalanceTask.build`,
    shared by the vector env and the MuJoCo env): ``model`` (a :class:`PlanarChain`, e.g.
    :class:`FourLinkModel`) or its keyword arguments (``masses``, ``lengths``,
    ``com_fractions``, ``gravity``, ``torque_limits``, ``joint_ranges``, ``foot_heel``,
    ``foot_toe``, ``push_link``, ``upright_q``); ``push``; ``dt``; ``substeps``;
    ``normalize_actions``; ``reward_weights``; ``max_velocity``; ``terminate_on_zmp``;
    ``push_mode`` (``"unactuated"``, the paper's, or ``"actuated"``).

    ## Version History

    * v0 (posture-gym 0.2): ``push_mode="actuated"``, a push the controller acts in; the
      step kernel is batch-major. The defaults give the same numbers to the last bit as
      before, so the version stays v0.
    * v0 (posture-gym 0.1): initial version, the paper's robot and push.
    """

    def __init__(
        self, render_mode: str | None = None, *, render_size: tuple[int, int] = (480, 480), **kwargs: Any
    ) -> None:
        """``kwargs``: the task's (``model``, ``push``, ``dt``, ``substeps``, ...; see
        :meth:`~posture_gym.task.BalanceTask.build`)."""
        super().__init__(BalanceTask.build(**kwargs), render_mode, render_size)
        self._push_cache: dict[tuple, tuple[NDArray, bool]] = {}
        self._x: NDArray[np.float64] | None = None  # (1, 2n): a batch of one for the task kernels
        self._time = 0.0
        self._steps = 0
        self._zmp = 0.0
        self._push_force = 0.0
        self._terminated = False
        self._fell_during_push = np.zeros(1, dtype=np.bool_)
        # push_mode="actuated": the push's force (N) and duration (s), from the episode's start
        self._force, self._force_duration = np.zeros(1), np.zeros(1)
        self._no_push = np.zeros(1)  # no push force (read only by the kernel)

    # ---------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Stand the robot upright, push it and return the post-push observation and info
        (``options``: ``initial_state``, ``push``; see the class docstring)."""
        options, push = self._start(seed, options)
        x0 = initial_state(options, self.model)
        if acts_during(self.task.push_mode, push):  # the push is yet to come
            x, fell = x0, False
            self._force[0], self._force_duration[0] = push.magnitude, push.duration
        else:
            x, fell = self._after_push(x0, push)
            self._force[0] = self._force_duration[0] = 0.0
        self._x = x[None].copy()
        self._fell_during_push[0] = fell
        self._time, self._steps, self._zmp, self._terminated = 0.0, 0, 0.0, False
        self._push_force = push.magnitude if push.kind != "none" else 0.0
        info = {
            "time": 0.0,
            "com": self.model.com(x[: self.model.n]),
            "zmp": 0.0,
            "torque": np.zeros(self.model.n),
            "push": push.to_dict(),
            "fell_during_push": fell,
        }
        if self.render_mode == "human":
            self.render()
        return self.task.observe(x), info

    def _after_push(self, x0: NDArray, push: PushSpec) -> tuple[NDArray, bool]:
        """Simulate the fixed ``push`` (memoised: a fixed push is simulated once, not every
        reset)."""
        key = (push, *x0.tolist())
        hit = self._push_cache.get(key)
        if hit is None:
            task = self.task
            x, fell = post_push(task.model, push, task.dt, task.substeps, x0, limits=task.limits)
            if len(self._push_cache) >= 256:
                self._push_cache.clear()
            hit = self._push_cache[key] = (x[0], bool(fell[0]))
        return hit[0].copy(), hit[1]

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for ``dt`` (RK4); return ``(obs, reward, terminated, truncated, info)``."""
        tau = self._torques(action)
        if self._terminated:
            n = self.model.n
            info = self._info(tau[0], self.model.com(self._x[0, :n]))
            return self.task.observe(self._x[0]), 0.0, True, False, info
        if self._force_duration[0] > self._steps * self.dt:  # push_mode="actuated": pushed now
            force_time = push_force_time(self._force_duration, self.dt, self._steps)
            x, reward, fell, zmp, com, finite = self.task.step_one(
                self._x, tau, self._fell_during_push, self._force, force_time
            )
            self._fell_during_push[0] = fell
            on = self._force_duration[0] > (self._steps + 1) * self.dt + 1e-12  # after this step
            self._push_force = float(self._force[0]) if on else 0.0
        else:
            x, reward, fell, zmp, com, finite = self.task.step_one(
                self._x, tau, self._fell_during_push, self._no_push, self._no_push
            )
            self._push_force = 0.0
        self._x, self._zmp = x, zmp
        self._steps += 1
        self._time = self._steps * self.task.dt  # as the vector env counts it
        self._terminated = fell
        if self.render_mode == "human":
            self.render()
        return self.task.observe(x[0], finite=finite), reward, fell, False, self._info(tau[0], com[0])

    def _info(self, tau: NDArray, com: NDArray) -> dict[str, Any]:
        return {
            "time": self._time,
            "com": com,
            "zmp": self._zmp,
            "torque": tau,
            "fell_during_push": bool(self._fell_during_push[0]),
        }

    def _pose(self) -> tuple[NDArray, float, float, float | None, None]:
        return self._x[0, : self.model.n], self._time, self._push_force, self._zmp, None

    # ------------------------------------------------------------- helpers
    @property
    def state(self) -> NDArray[np.float64] | None:
        """The current state (a copy), or None before the first reset."""
        return None if self._x is None else self._x[0].copy()

    @property
    def time(self) -> float:
        """Seconds since the push ended."""
        return self._time
