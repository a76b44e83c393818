"""``FourLinkImpulseMuJoCo-v0``: the same task in full physics, on a real foot (MuJoCo)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from posture_gym.envs.base import BalanceEnv
from posture_gym.push import PushSpec, acts_during
from posture_gym.task import BalanceTask, initial_state, standing
from posture_gym.twin.foot import cop_margin, foot_events
from posture_gym.twin.mjcf import TwinSettings
from posture_gym.twin.push import push_in_twin
from posture_gym.twin.simulator import MuJoCoTwin, check_control_step


class FourLinkImpulseMuJoCoEnv(BalanceEnv):
    """
    ## Description

    ``FourLinkImpulse-v0``'s robot as a MuJoCo model standing on a real foot: the chain
    (the same parameters, generated into MJCF by :mod:`posture_gym.twin.mjcf`) on a
    box foot from heel to toe that rests on a floor with contact and friction, on a
    planar root (slide x, slide z, pitch). Nothing holds the foot down: an ankle
    torque the foot cannot hold (the zero-moment point off the foot) tips it, a
    horizontal force beyond friction slides it. Any controller of
    ``FourLinkImpulse-v0`` (the ILQR policies, SB3 agents) runs here unchanged.

    ## Action Space

    As ``FourLinkImpulse-v0``: ``Box(-1, 1, (n,), float32)``, torques as fractions of
    the torque limits (``normalize_actions=False``: N*m), held for ``dt``; MuJoCo's
    motors clip at the limits. Bad actions raise ``ValueError``.

    ## Observation Space

    As ``FourLinkImpulse-v0``: ``[q1..qn, dq1..dqn]`` with ``q1`` the calf's absolute
    angle from +x (so a tilted foot shows in it), ``q2..qn`` relative.

    ## Rewards

    ``FourLinkImpulse-v0``'s reward, computed by the same kernel, with "standing"
    meaning the env's fall test and a foot that has not tipped.

    ## Starting State

    Upright at rest on a flat foot (or ``options["initial_state"]``), then the push at
    the shoulder under zero torque (``xfrc_applied``); an impulse is a force pulse of
    ``IMPULSE_PULSE_S``; a push shorter than MuJoCo's time step acts over one step with
    the force scaled to the same impulse. The first observation is the post-push state.
    With ``push_mode="actuated"`` a force push acts during the first steps instead, while
    the controller's torques act (the first observation is the state before it; see
    ``FourLinkImpulse-v0``).

    ## Episode End

    Termination: the chain's fall test (``FourLinkImpulse-v0``'s), a link on the floor,
    the foot tipped past ``TIP_DEG`` (10 degrees) or slid more than ``SLIP_M`` (2 cm)
    from where it stood before the push, or MuJoCo found the simulation unstable (as
    ``posture-gym validate`` classifies outcomes; that step returns the last state
    reached, reward 0 and ``info["unstable"]``, never the state MuJoCo reset to; a push
    that blows the simulation up is refused at ``reset`` with a ``ValueError``).
    Truncation: 500 steps, by ``TimeLimit``.

    ## Info

    ``time``, ``torque``, ``com``; ``foot`` (``[x, z, pitch]``), ``contact_force``
    (``[fx, fz]``, N, the floor on the foot), ``cop`` (world x of the centre of
    pressure; NaN while the foot carries no load), ``cop_margin`` (m to the nearer foot
    edge), ``tipped``, ``slipped``, ``fell_during_push``, ``unstable``.

    ## Arguments

    As ``FourLinkImpulse-v0`` (``model`` or its keyword arguments, ``push``, ``push_mode``, ``dt``,
    ``normalize_actions``, ``reward_weights``, ``max_velocity``, ``render_mode``,
    ``render_size``), plus ``twin`` (:class:`~posture_gym.twin.simulator.TwinSettings`:
    foot mass, floor friction, MuJoCo's time step; ``dt`` must be a whole number of
    MuJoCo steps).

    ```python
    >>> import gymnasium as gym, posture_gym
    >>> env = gym.make("FourLinkImpulseMuJoCo-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, sorted(info)[:3]
    ((8,), ['com', 'contact_force', 'cop'])

    ```

    ## Version History

    * v0 (posture-gym 0.2): ``push_mode="actuated"``; the push scheduled by
      :meth:`~posture_gym.twin.simulator.MuJoCoTwin.schedule_push`, shared with the twin.
    * v0 (posture-gym 0.1): initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        render_size: tuple[int, int] = (480, 480),
        twin: TwinSettings | None = None,
        **kwargs: Any,
    ) -> None:
        """``kwargs``: the task's, but ``substeps`` and ``terminate_on_zmp`` (MuJoCo steps the
        physics, and a tipped foot ends the episode); see
        :meth:`~posture_gym.task.BalanceTask.build`."""
        chain_only = sorted(
            k
            for k, default in (("substeps", 1), ("terminate_on_zmp", False))
            if kwargs.get(k, default) != default
        )
        if chain_only:
            raise ValueError(f"{chain_only} are FourLinkImpulse-v0's; the twin steps at MuJoCo's time step")
        if twin is not None and not isinstance(twin, TwinSettings):
            raise ValueError(f"twin must be a TwinSettings, got {type(twin).__name__}")
        super().__init__(BalanceTask.build(**kwargs), render_mode, render_size)
        self.twin = MuJoCoTwin(self.model, twin)
        check_control_step(self.dt, self.twin.timestep)
        self._steps, self._terminated, self._fell_during_push = 0, False, False
        self._start_x = 0.0

    def _standing(self, x: NDArray[np.float64]) -> tuple[bool, bool, bool]:
        """(standing, tipped, slipped): standing is the chain's fall test passed, no link on
        the floor, the foot neither tipped nor slid, and the simulation stable."""
        tip, slip = foot_events(self.twin.foot_pose()[0], self._start_x)
        tipped, slipped = bool(tip), bool(slip)
        upright = bool(standing(self.model, self.task.limits, x[None])[0])
        upright &= not bool(self.twin.links_on_floor()[0]) and not self.twin.unstable
        return upright and not tipped and not slipped, tipped, slipped

    def _push(self, push: PushSpec) -> bool:
        """The fixed ``push`` under zero torque, stopped at a fall; True if the robot fell
        during it."""
        _, fell = push_in_twin(
            self.twin, push if push.magnitude != 0.0 else PushSpec(), self.dt,
            fallen=lambda: np.array([not self._standing(self.twin.chain_state()[0])[0]]),
        )  # fmt: skip
        return bool(fell[0])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Stand the robot on its foot, push it in MuJoCo and return the post-push observation
        and info (``options`` as :meth:`FourLinkImpulseEnv.reset`'s)."""
        options, push = self._start(seed, options)
        self.twin.reset(initial_state(options, self.model))
        self._start_x = float(self.twin.foot_pose()[0, 0])
        if acts_during(self.task.push_mode, push):  # the push is yet to come
            self.twin.schedule_push(push.magnitude, push.duration)
            self._fell_during_push = False
        else:
            self._fell_during_push = self._push(push)
        if self.twin.unstable:  # MuJoCo reset its state: what it shows now is not the push's
            self._x = None
            raise ValueError(
                f"the push {push.label()} made MuJoCo's simulation unstable (it blew up and was "
                "reset): the twin cannot simulate it; use a smaller push"
            )
        self._x = self.twin.chain_state()[0]
        self._steps, self._terminated = 0, False
        info = self._info(np.zeros(self.model.n))
        info["push"] = push.to_dict()
        if self.render_mode == "human":
            self.render()
        return self.task.observe(self._x), info

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Hold ``action`` for ``dt`` in MuJoCo; return ``(obs, reward, terminated, truncated, info)``."""
        tau = self._torques(action)
        if self._terminated:
            return self.task.observe(self._x), 0.0, True, False, self._info(tau[0])
        pushed = self.twin.pushing  # push_mode="actuated": the push acts in this step
        self.twin.step(tau[0], self.dt)
        if self.twin.unstable:  # blown up: MuJoCo reset it, so the state shown is not reached
            self._terminated = True
            self._steps += 1
            return self.task.observe(self._x), 0.0, True, False, self._info(tau[0])
        x = self.twin.chain_state()[0]
        upright, _, _ = self._standing(x)
        fell = self._fell_during_push or not upright
        self._fell_during_push |= pushed and fell
        reward = float(self.task.reward(x[None], tau, np.array([not fell]))[0])
        self._x, self._terminated = x, fell
        self._steps += 1
        if self.render_mode == "human":
            self.render()
        return self.task.observe(x), reward, fell, False, self._info(tau[0])

    def _info(self, tau: NDArray[np.float64]) -> dict[str, Any]:
        contact = self.twin.contact()
        foot = self.twin.foot_pose()[0]
        _, tipped, slipped = self._standing(self.twin.chain_state()[0])
        return {
            "time": self._steps * self.dt,
            "torque": tau,
            "com": self.twin.center_of_mass()[0],
            "foot": foot,
            "contact_force": np.array([contact.fx[0], contact.fz[0]]),
            "cop": float(contact.cop[0]),
            "cop_margin": float(cop_margin(self.model, contact.cop, foot[None])[0]),
            "tipped": tipped,
            "slipped": slipped,
            "fell_during_push": self._fell_during_push,
            "unstable": self.twin.unstable,
        }

    def _pose(self) -> tuple[NDArray, float, float, float | None, NDArray]:
        return self._x[: self.model.n], self._steps * self.dt, 0.0, 0.0, self.twin.foot_pose()[0]

    @property
    def state(self) -> NDArray[np.float64] | None:
        return None if self._x is None else self._x.copy()
