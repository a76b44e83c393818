"""What the single envs share: the task built from their arguments, the spaces, ``render()``.

:class:`BalanceEnv` is the base of ``FourLinkImpulse-v0`` and ``FourLinkImpulseMuJoCo-v0``:
it builds the :class:`~posture_gym.task.BalanceTask` from the env's keyword arguments
(:meth:`~posture_gym.task.BalanceTask.build` holds their one definition and checks),
sets the spaces and the render settings, and draws the robot with
:class:`~posture_gym.envs.render.StickFigure`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from posture_gym._checks import is_integer
from posture_gym.envs.render import StickFigure
from posture_gym.push import PushSpec
from posture_gym.task import BalanceTask, check_options


def check_render_mode(render_mode: str | None, modes: Sequence[str]) -> str | None:
    """``render_mode`` if it is one of ``modes`` or None, else a ``ValueError``."""
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be one of {list(modes)} or None, got {render_mode!r}")
    return render_mode


def check_render_size(size: Any) -> tuple[int, int]:
    """``(width, height)``: two integers of at least 16 pixels."""
    if not (
        isinstance(size, (tuple, list)) and len(size) == 2 and all(is_integer(v) and v >= 16 for v in size)
    ):
        raise ValueError(f"render_size must be (width, height), two integers >= 16, got {size!r}")
    return int(size[0]), int(size[1])


class BalanceEnv(gym.Env[NDArray[np.float64], NDArray[np.float32]]):
    """A single env of the balance task: its task, spaces and rendering.

    A subclass sets ``_x`` (None before the first reset) and implements
    ``_pose() -> (q, time, push_force, zmp, foot)`` for the drawing.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self, task: BalanceTask, render_mode: str | None = None, render_size: tuple[int, int] = (480, 480)
    ) -> None:
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.task = task
        self.model, self.dt = task.model, task.dt
        self.action_space = task.action_space()
        self.observation_space = task.observation_space()
        self.render_size = check_render_size(render_size)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.dt))}
        self._renderer: StickFigure | None = None
        self._x: NDArray[np.float64] | None = None
        self._terminated = False

    def _start(
        self, seed: int | None, options: Mapping[str, Any] | None
    ) -> tuple[Mapping[str, Any], PushSpec]:
        """A reset's beginning: Gymnasium's seeding, the checked ``options`` and the episode's
        push (``options["push"]`` or the env's own, its ranges drawn with ``np_random``)."""
        super().reset(seed=seed)
        options = check_options(options)
        push = PushSpec.parse(options["push"]) if "push" in options else self.task.push
        return options, push.drawn(self.np_random)

    def _torques(self, action: NDArray[np.float32]) -> NDArray[np.float64]:
        """The torques ``(1, n)`` of ``action`` (checked: ``ValueError`` for a bad one), after a
        reset; once the episode has ended, a warning that step() returns reward 0."""
        if self._x is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        tau = self.task.torques(action)
        if self._terminated:
            gym.logger.warn(
                "step() called after the episode terminated; call reset(). "
                "Returning the terminal observation with reward 0."
            )
        return tau

    def _pose(self) -> tuple[NDArray[np.float64], float, float, float | None, Any]:
        raise NotImplementedError

    def render(self) -> NDArray[np.uint8] | None:
        """The current pose as an RGB array (``rgb_array``) or in a window (``human``)."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human' "
                "to gym.make(...)"
            )
            return None
        if self._x is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            self._renderer = StickFigure(
                self.model,
                *self.render_size,
                human=self.render_mode == "human",
                fps=self.metadata["render_fps"],
            )
        q, time, push_force, zmp, foot = self._pose()
        frame = self._renderer.rgb(q, time, push_force, zmp, foot=foot)
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self) -> None:
        """Close the renderer's window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
