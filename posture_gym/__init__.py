"""posture-gym: multi-objective tuning of ILQR balance controllers for a humanoid (any planar chain).

Importing the package registers the Gymnasium environment ``FourLinkImpulse-v0``
(single env and native vector env; and ``mo-FourLinkImpulse-v0`` with the ``mo`` extra)::

    import gymnasium as gym
    import posture_gym  # noqa: F401  (or gym.make("posture_gym:FourLinkImpulse-v0"))

    env = gym.make("FourLinkImpulse-v0")
    venv = gym.make_vec("FourLinkImpulse-v0", num_envs=1024, vectorization_mode="vector_entry_point")
"""

from __future__ import annotations

from importlib.util import find_spec

import gymnasium as gym

from posture_gym.model import UPRIGHT_STATE, FourLinkModel, PlanarChain

__all__ = [
    "ENV_ID",
    "MO_ENV_ID",
    "MUJOCO_ENV_ID",
    "UPRIGHT_STATE",
    "FourLinkModel",
    "PlanarChain",
    "register_envs",
]
__version__ = "0.1.0"

ENV_ID = "FourLinkImpulse-v0"
MUJOCO_ENV_ID = "FourLinkImpulseMuJoCo-v0"
MO_ENV_ID = "mo-FourLinkImpulse-v0"


def register_envs() -> None:
    """Register ``FourLinkImpulse-v0``, its MuJoCo twin ``FourLinkImpulseMuJoCo-v0`` and,
    when ``mo-gymnasium`` is installed (the ``mo`` extra), its vector-reward face
    ``mo-FourLinkImpulse-v0`` (idempotent). Runs on import.

    Also declared in the ``gymnasium.envs`` entry-point group for tools and Gymnasium
    versions that load plugins; Gymnasium 1.x has no plugin loader, so there the
    import (or ``gym.make("posture_gym:FourLinkImpulse-v0")``) is what registers it.
    """
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="posture_gym.env:FourLinkImpulseEnv",
            vector_entry_point="posture_gym.vector_env:FourLinkImpulseVectorEnv",
            max_episode_steps=500,
        )
    if MUJOCO_ENV_ID not in gym.registry:
        gym.register(
            id=MUJOCO_ENV_ID,
            entry_point="posture_gym.mujoco_env:FourLinkImpulseMuJoCoEnv",
            max_episode_steps=500,
        )
    if MO_ENV_ID not in gym.registry and find_spec("mo_gymnasium") is not None:
        gym.register(
            id=MO_ENV_ID, entry_point="posture_gym.mo_env:MOFourLinkImpulseEnv", max_episode_steps=500
        )


register_envs()
