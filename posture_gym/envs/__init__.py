"""The Gymnasium faces of the balance task, registered in one place.

``FourLinkImpulse-v0`` (:mod:`~posture_gym.envs.env`, with its native vector env
:mod:`~posture_gym.envs.vector_env`), ``FourLinkImpulseMuJoCo-v0`` (the same task on a
real foot, :mod:`~posture_gym.envs.mujoco_env`) and ``mo-FourLinkImpulse-v0`` (its
vector reward for MO-Gymnasium, :mod:`~posture_gym.envs.mo_env`); the stick figure they
render in :mod:`~posture_gym.envs.render`. Registration names entry points, so it
imports none of them.
"""

from __future__ import annotations

from importlib.util import find_spec

import gymnasium as gym

ENV_ID = "FourLinkImpulse-v0"
MUJOCO_ENV_ID = "FourLinkImpulseMuJoCo-v0"
MO_ENV_ID = "mo-FourLinkImpulse-v0"
MAX_EPISODE_STEPS = 500


def register_envs() -> None:
    """Register ``FourLinkImpulse-v0``, its MuJoCo twin ``FourLinkImpulseMuJoCo-v0`` and,
    when ``mo-gymnasium`` is installed (the ``mo`` extra), its vector-reward face
    ``mo-FourLinkImpulse-v0`` (idempotent). Runs when ``posture_gym`` is imported.

    Also declared in the ``gymnasium.envs`` entry-point group for tools and Gymnasium
    versions that load plugins; Gymnasium 1.x has no plugin loader, so there the
    import (or ``gym.make("posture_gym:FourLinkImpulse-v0")``) is what registers it.
    """
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="posture_gym.envs.env:FourLinkImpulseEnv",
            vector_entry_point="posture_gym.envs.vector_env:FourLinkImpulseVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
        )
    if MUJOCO_ENV_ID not in gym.registry:
        gym.register(
            id=MUJOCO_ENV_ID,
            entry_point="posture_gym.envs.mujoco_env:FourLinkImpulseMuJoCoEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
        )
    if MO_ENV_ID not in gym.registry and find_spec("mo_gymnasium") is not None:
        gym.register(
            id=MO_ENV_ID,
            entry_point="posture_gym.envs.mo_env:MOFourLinkImpulseEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
        )
