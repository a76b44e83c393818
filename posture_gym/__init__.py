"""posture-gym: multi-objective tuning of ILQR balance controllers for a humanoid (any planar chain).

Importing the package registers the Gymnasium environment ``FourLinkImpulse-v0``
(single env and native vector env), its MuJoCo twin ``FourLinkImpulseMuJoCo-v0`` and,
with the ``mo`` extra, ``mo-FourLinkImpulse-v0``::

    import gymnasium as gym
    import posture_gym  # noqa: F401  (or gym.make("posture_gym:FourLinkImpulse-v0"))

    env = gym.make("FourLinkImpulse-v0")
    venv = gym.make_vec("FourLinkImpulse-v0", num_envs=1024, vectorization_mode="vector_entry_point")

The subpackages, bottom up: :mod:`posture_gym.kernels` (compiled formulas), the robot,
push, task, trajectory and objectives modules, :mod:`posture_gym.control` (ILQR),
:mod:`posture_gym.twin` (MuJoCo on a real foot), :mod:`posture_gym.envs` (Gymnasium),
:mod:`posture_gym.tuning` (the pymoo problem and scoring), :mod:`posture_gym.rl` (SB3
baselines), :mod:`posture_gym.experiments` (what the commands compute) and
:mod:`posture_gym.cli` (the ``posture-gym`` command).
"""

from __future__ import annotations

from posture_gym._version import __version__ as __version__
from posture_gym.envs import ENV_ID, MO_ENV_ID, MUJOCO_ENV_ID, register_envs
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

register_envs()
