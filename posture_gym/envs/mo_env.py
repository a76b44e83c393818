"""``mo-FourLinkImpulse-v0``: the push-recovery task with a vector reward, for MO-Gymnasium."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.task import RewardWeights

REWARD_TERMS = ("posture", "torque", "recovered")
"""The components of the vector reward, in order."""


class MOFourLinkImpulseEnv(FourLinkImpulseEnv):
    """
    ## Description

    :class:`~posture_gym.envs.env.FourLinkImpulseEnv` (same robot, push, spaces, start
    state and episode end) whose ``step`` returns a reward vector of the per-step terms
    behind the paper's three objectives, in the MO-Gymnasium manner (every component
    is to be maximised). Registered when ``mo-gymnasium`` is installed (the ``mo``
    extra):

    ```python
    import mo_gymnasium as mo_gym
    import numpy as np
    import posture_gym  # noqa: F401

    env = mo_gym.make("mo-FourLinkImpulse-v0")
    scalar = mo_gym.wrappers.LinearReward(env, weight=np.array([1.0, 0.5, 1.0]))
    ```

    ## Action Space

    As ``FourLinkImpulse-v0``: ``Box(-1, 1, (n,), float32)``, joint torques as fractions of
    the torque limits.

    ## Observation Space

    As ``FourLinkImpulse-v0``: the full state ``[q1..qn, dq1..dqn]``.

    ## Rewards

    ``reward_space``: ``Box(low=[-inf, -n, 0], high=[0, 0, 1], (3,), float64)``:

    | Num | Term        | Per step                                                  | Behind |
    |-----|-------------|-----------------------------------------------------------|--------|
    | 0   | `posture`   | ``-sum_j (q_j - q*_j)^2`` (rad^2)                         | f1     |
    | 1   | `torque`    | ``-sum_j abs(tau_j / tau_max_j)`` (fractions)             | f2     |
    | 2   | `recovered` | 1 standing, joints within ``tolerance_deg`` of ``q*``; 0  | f3     |

    ``q*`` is the chain's ``upright_q``. The torque term is f2's L1 norm: over an
    episode its mean times the torque limit (500 N*m) is minus f2. The recovered term
    is the complement of f3's not-yet-recovered: an episode's sum counts the steps
    spent recovered, and a fall, which ends the episode, forfeits all the rest, as f3's
    fall penalty does.

    **Scalarisation.** ``mo_gymnasium.wrappers.LinearReward(env, weight=w)`` with
    ``w = [angle, torque, recovery]`` gives, step for step, the reward of
    ``gym.make("FourLinkImpulse-v0", reward_weights={"form": "linear", "angle":
    angle, "torque": torque, "recovery": recovery})``; with this env's own
    ``reward_weights`` (default ``angle=5, torque=0.5, recovery=1``) that is
    :attr:`linear_weights`. The scalar env's default reward (``form="exp"``,
    ``alive + (1 - alive) exp(-(...))``) is a non-linear function of these terms (and of
    the joint speeds), so no weights recover it; ``info["scalar_reward"]`` carries the
    linear form's value.

    ## Starting State

    As ``FourLinkImpulse-v0``: upright at rest, then the push; the first observation is the
    post-push state.

    ## Episode End

    As ``FourLinkImpulse-v0``: a fall terminates, 500 steps truncate.

    ## Vector envs

    The reward is a vector, so Gymnasium's ``SyncVectorEnv`` cannot batch it; use
    ``mo_gymnasium.wrappers.vector.MOSyncVectorEnv`` (MO-Gymnasium's own).

    ## Arguments

    Those of :class:`~posture_gym.envs.env.FourLinkImpulseEnv`; ``reward_weights`` sets the
    linear form's ``angle``, ``torque``, ``recovery`` and ``tolerance_deg``.

    ## Version History

    * v0 (posture-gym 0.1): initial version.
    """

    def __init__(self, *args: Any, reward_weights: Any = None, **kwargs: Any) -> None:
        if isinstance(reward_weights, RewardWeights):  # its weights, whatever its form
            weights = {**asdict(reward_weights), "form": "linear"}
        elif reward_weights is None or isinstance(reward_weights, Mapping):
            weights = dict(reward_weights or {})
        else:
            raise ValueError(f"reward_weights must be a dict or RewardWeights, got {reward_weights!r}")
        if weights.get("form", "linear") != "linear":
            raise ValueError(f"the MO env's scalar reward is the linear form, got form={weights['form']!r}")
        super().__init__(*args, reward_weights={**weights, "form": "linear"}, **kwargs)
        n = self.model.n
        self.reward_space = spaces.Box(
            # the action check admits |a| up to 1 + 1e-6 (float32 rounding), so the torque term too
            low=np.array([-np.inf, -float(n) * (1 + 1e-6), 0.0]),
            high=np.array([0.0, 0.0, 1.0]),
            dtype=np.float64,
        )
        self.reward_dim = 3

    @property
    def linear_weights(self) -> NDArray[np.float64]:
        """``[angle, torque, recovery]``: the weights under which ``LinearReward`` gives
        this env's scalar (linear-form) reward."""
        w = self.task.reward_weights
        return np.array([w.angle, w.torque, w.recovery])

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], bool, bool, dict[str, Any]]:
        """As :meth:`FourLinkImpulseEnv.step`, with the reward a vector ``[posture, torque, recovered]``."""
        done_before = self._terminated
        obs, scalar, terminated, truncated, info = super().step(action)
        if done_before:
            vector = np.zeros(3)
        else:
            vector = self.task.reward_terms(self._x, info["torque"][None], np.array([not terminated]))[0]
        info["scalar_reward"] = scalar
        return obs, vector, terminated, truncated, info
