"""A native vector env: N robots stepped by one compiled kernel call, for RL at scale.

``gym.make_vec("FourLinkImpulse-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds it. Same physics, spaces, reward, push and episode end as
:class:`posture_gym.envs.env.FourLinkImpulseEnv`: both call
:meth:`posture_gym.task.BalanceTask.step` and :func:`~posture_gym.task.post_push`,
the single env with a batch of one.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from posture_gym._checks import integer
from posture_gym.envs.base import check_render_mode, check_render_size
from posture_gym.envs.render import StickFigure
from posture_gym.push import PushSpec, acts_during
from posture_gym.task import BalanceTask, check_options, initial_state, post_push, push_force_time

MAX_ENVS = 1 << 20
"""The most robots one vector env holds (1,048,576, about a gigabyte of state and buffers):
beyond it a typo such as ``num_envs=10**9`` would exhaust memory instead of failing."""


class FourLinkImpulseVectorEnv(VectorEnv):
    """
    ## Description

    ``num_envs`` robots of :class:`~posture_gym.envs.env.FourLinkImpulseEnv` in one batch,
    stepped by one call of the same compiled task kernel (blocks of up to 128 robots in
    SIMD lanes, spread over the cores): the same physics, spaces, reward, push and
    episode end, bit-identical to ``num_envs`` single envs with the same actions.
    ``gym.make_vec("FourLinkImpulse-v0", num_envs=N, vectorization_mode="vector_entry_point")``
    builds it.

    ## Action Space

    ``Box(-1, 1, (N, n), float32)``: the single env's action for each robot.

    ## Observation Space

    ``Box((N, 2n), float64)``: the single env's observation for each robot.

    ## Rewards

    The single env's, one per robot, shape ``(N,)``.

    ## Starting State

    The single env's, for each robot. Post-push start states for randomised pushes are
    simulated in batches of ``push_batch`` and drawn in order, so an autoreset costs no
    extra simulation on most steps while every start state stays an exact simulation of
    its sampled push. ``reset(options=...)`` takes the single env's options; an
    ``initial_state`` may be ``(2n,)`` or ``(N, 2n)``.

    ## Episode End

    The single env's, for each robot. Autoreset follows Gymnasium's default
    ``NEXT_STEP`` mode: the step after an episode ends resets that robot (its action is
    ignored, reward 0, not done). With ``autoreset_mode="same_step"`` a robot whose
    episode ends is reset within that step: the returned observation is its new start
    and ``info["final_obs"]`` (masked by ``info["_final_obs"]``) holds the last one, as
    SB3's vec envs expect.

    ## Info

    Arrays over the batch: ``time``, ``com`` ``(N, 2)``, ``zmp``, ``torque`` ``(N, n)``
    and ``fell_during_push`` (of each robot's current episode), each with its ``_key``
    mask.

    ## Arguments

    ``num_envs`` (at most ``MAX_ENVS``), ``max_episode_steps`` (500), ``render_mode``
    (``"rgb_array"``: one frame per robot), ``render_size``, ``push_batch``,
    ``autoreset_mode`` and the single env's task arguments (``model``, ``push``,
    ``push_mode``, ``dt``, ``substeps``, ...; see
    :meth:`~posture_gym.task.BalanceTask.build`).

    ```python
    >>> import gymnasium as gym, numpy as np, posture_gym
    >>> envs = gym.make_vec("FourLinkImpulse-v0", num_envs=4, vectorization_mode="vector_entry_point")
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (4, 8)
    >>> obs, reward, terminated, truncated, info = envs.step(np.zeros((4, 4), np.float32))
    >>> reward.shape, info["com"].shape
    ((4,), (4, 2))

    ```

    ## Version History

    * v0 (posture-gym 0.2): batch-major step kernel (3.5x the steps per second at 4096
      robots, the same numbers), ``push_mode="actuated"``.
    * v0 (posture-gym 0.1): initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 500,
        render_mode: str | None = None,
        *,
        render_size: tuple[int, int] = (240, 240),
        push_batch: int = 1024,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        """``kwargs``: the single env's task (``model``, ``push``, ``dt``, ``substeps``, ...; see
        :meth:`~posture_gym.task.BalanceTask.build`)."""
        self.num_envs = integer("num_envs", num_envs, minimum=1, maximum=MAX_ENVS)
        self.max_episode_steps = integer("max_episode_steps", max_episode_steps, minimum=1)
        self.push_batch = integer("push_batch", push_batch, minimum=1)
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.task = BalanceTask.build(**kwargs)
        self.model, self.dt = self.task.model, self.task.dt
        self.single_action_space = self.task.action_space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.single_observation_space = self.task.observation_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        modes.update({m.value: m for m in modes.values()})
        mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else modes.get(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be 'next_step' or 'same_step', got {autoreset_mode!r}")
        self.render_mode, self.render_size = render_mode, check_render_size(render_size)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.dt)), "autoreset_mode": mode}
        self._renderer: StickFigure | None = None
        n, d = self.num_envs, self.model.state_dim
        self._x = np.zeros((n, d))
        self._steps = np.zeros(n, dtype=np.int64)
        self._prev_done = np.zeros(n, dtype=bool)
        self._fell_during_push = np.zeros(n, dtype=bool)
        self._zmp = np.zeros(n)
        # push_mode="actuated": each robot's push force (N) and duration (s) from its start
        self._force, self._force_duration = np.zeros(n), np.zeros(n)
        self._reset_called = False
        self._pool: tuple[NDArray, ...] | None = None  # _simulate's and the centres of mass, K of each
        self._pool_pos = 0

    # ----------------------------------------------------------- push states
    def _simulate(self, spec: PushSpec, x0: NDArray, size: int) -> tuple[NDArray, NDArray, NDArray]:
        """``size`` start states of pushes drawn from ``spec`` from ``x0``, whether each fell
        during its push, and each push's force and duration still to act: ``(size, 2)``,
        zeros unless the controller acts during it (``push_mode="actuated"``)."""
        magnitude, duration = spec.sample(self.np_random, size)
        d = self.model.state_dim
        x0 = np.broadcast_to(x0.reshape(-1, d), (size, d))
        task = self.task
        pending = np.zeros((size, 2))
        if acts_during(task.push_mode, spec):  # the push is yet to come
            pending[:, 0], pending[:, 1] = magnitude, duration
            return x0.copy(), np.zeros(size, dtype=bool), pending
        x, fell = post_push(
            task.model, spec, task.dt, task.substeps, x0,
            magnitudes=magnitude, durations=duration, limits=task.limits,
        )  # fmt: skip
        return x, fell, pending

    def _draw_starts(self, size: int) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """``size`` start states for autoresets under the env's own push (as :meth:`_simulate`),
        and their centres of mass (computed once for the pool they come from)."""
        push = self.task.push
        start = initial_state({}, self.model)
        if push.is_fixed:
            if self._pool is None:
                self._pool = self._with_com(self._simulate(push, start, 1))
            return tuple(np.repeat(part, size, axis=0) for part in self._pool)
        out: list[list[NDArray]] = [[], [], [], []]
        while size > 0:
            if self._pool is None or self._pool_pos >= len(self._pool[0]):
                self._pool = self._with_com(self._simulate(push, start, max(self.push_batch, size)))
                self._pool_pos = 0
            take = min(size, len(self._pool[0]) - self._pool_pos)
            sl = slice(self._pool_pos, self._pool_pos + take)
            for part, drawn in zip(out, self._pool, strict=True):
                part.append(drawn[sl])
            self._pool_pos += take
            size -= take
        return tuple(np.concatenate(part) for part in out)

    def _with_com(self, pool: tuple[NDArray, NDArray, NDArray]) -> tuple[NDArray, ...]:
        """A pool of :meth:`_simulate` and the centre of mass of each of its states."""
        return (*pool, self.model.com(pool[0][:, : self.model.n]))

    # --------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Reset every robot (the single env's ``options``); return observations and infos."""
        super().reset(seed=seed)
        options = check_options(options)
        n, d = self.num_envs, self.model.state_dim
        self._pool, self._pool_pos = None, 0
        if options:
            x0 = np.array(options.get("initial_state", self.model.upright_state), dtype=np.float64)
            if x0.shape == (d,):
                x0 = initial_state({"initial_state": x0}, self.model)[None]
            elif not (x0.shape == (n, d) and np.all(np.isfinite(x0))):
                raise ValueError(
                    f"initial_state must be ({d},) or ({n}, {d}) finite numbers, got shape {x0.shape}"
                )
            spec = PushSpec.parse(options["push"]) if "push" in options else self.task.push
            self._x, self._fell_during_push, pending, com = self._with_com(self._simulate(spec, x0, n))
        else:
            self._x, self._fell_during_push, pending, com = self._draw_starts(n)
        self._force, self._force_duration = pending[:, 0].copy(), pending[:, 1].copy()
        self._steps[:] = 0
        self._prev_done[:] = False
        self._zmp[:] = 0.0
        self._reset_called = True
        return self.task.observe(self._x), self._infos(np.zeros((n, self.model.n)), com)

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
    ]:
        """Step every robot by one compiled call; return batched ``(obs, rewards, terminated,
        truncated, infos)``."""
        if not self._reset_called:
            raise gym.error.ResetNeeded("call reset() before step()")
        task = self.task
        tau = task.torques(actions, self.num_envs)
        if self._force_duration.any():  # push_mode="actuated": pushes acting in this step?
            force_time = push_force_time(self._force_duration, self.dt, self._steps)
            self._x, reward, terminated, self._zmp, com = task.step(
                self._x, tau, self._fell_during_push, self._force, force_time
            )
            self._fell_during_push |= (force_time > 0.0) & terminated
        else:
            self._x, reward, terminated, self._zmp, com = task.step(self._x, tau, self._fell_during_push)
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps

        same_step = self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        done = (terminated | truncated) if same_step else self._prev_done
        final_obs = task.observe(self._x[done]) if same_step else None  # before the resets
        if done.any():
            starts = self._draw_starts(int(done.sum()))
            self._x[done], self._fell_during_push[done], pending, com[done] = starts
            self._force[done], self._force_duration[done] = pending[:, 0], pending[:, 1]
            self._steps[done] = 0
            self._zmp[done] = 0.0
            if not same_step:  # this step was the reset: its action is ignored
                reward[done] = 0.0
                terminated[done] = False
                truncated[done] = False
                tau[done] = 0.0
        self._prev_done = terminated | truncated
        infos = self._infos(tau, com)
        if same_step:
            infos["final_obs"] = np.zeros_like(self._x)
            infos["final_obs"][done] = final_obs
            infos["_final_obs"] = done.copy()
        return task.observe(self._x), reward, terminated, truncated, infos

    def _infos(self, tau: NDArray, com: NDArray) -> dict[str, Any]:
        mask = np.ones(self.num_envs, dtype=bool)
        info: dict[str, Any] = {
            "time": self._steps * self.dt,
            "com": com,
            "zmp": self._zmp.copy(),
            "torque": tau,
            "fell_during_push": self._fell_during_push.copy(),
        }
        for key in list(info):
            info[f"_{key}"] = mask.copy()
        return info

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """One stick-figure frame per robot (a tuple), in ``rgb_array`` mode."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = StickFigure(self.model, *self.render_size)
        t = self._steps * self.dt
        return tuple(
            self._renderer.rgb(self._x[i, : self.model.n], float(t[i]), 0.0, float(self._zmp[i]))
            for i in range(self.num_envs)
        )

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
