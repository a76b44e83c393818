"""Scoring any controller on pushes with the paper's objectives, the same way for all.

A controller is anything with stable-baselines3's ``predict(obs, state=None,
episode_start=None, deterministic=True) -> (action, state)``: an SB3 agent, an
:class:`posture_gym.policy.ILQRPolicy`, or your own. Each push is one episode of
``FourLinkImpulseEnv`` (500 steps unless the robot falls); the trajectories are scored
by :func:`posture_gym.objectives.evaluate`, so an agent and an ILQR controller are
measured by the same f1, f2, f3 and fall flag. ``simulator="mujoco"`` runs the episodes
in ``FourLinkImpulseMuJoCo-v0`` instead (the same robot on a real foot; a tipped foot
ends the episode as a fall).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from posture_gym.env import FourLinkImpulseEnv
from posture_gym.model import FourLinkModel, PlanarChain
from posture_gym.objectives import Objectives, evaluate
from posture_gym.push import PAPER_PUSH
from posture_gym.replay import Trajectory

HELD_OUT_PUSHES: tuple[dict[str, float], ...] = (
    *({"force": f, "duration": d} for f in (10.0, 15.0, 25.0, 30.0) for d in (0.3, 0.7)),
    {"impulse": 4.0},
    {"impulse": 8.0},
)
"""Pushes unlike the paper's and unlike RL training's range (10-30 N for 0.2-0.6 s):
longer and shorter, weaker and stronger, and instantaneous impulses."""


def run_episode(
    controller: Any,
    push: Mapping[str, Any] | None = PAPER_PUSH,
    model: PlanarChain | None = None,
    steps: int = 500,
    seed: int = 0,
    dt: float = 0.01,
    substeps: int = 1,
    simulator: str = "model",
) -> tuple[Trajectory, float, bool]:
    """One episode; returns the trajectory (1, steps+1, 2n), the return and whether it fell.

    After a fall the last state is held with zero torque, so every trajectory has the
    full length and the fall shows in the objectives' ``fell`` flag.
    """
    if simulator == "model":
        env: Any = FourLinkImpulseEnv(model=model, push=push, dt=dt, substeps=substeps)
    elif simulator == "mujoco":
        from posture_gym.mujoco_env import FourLinkImpulseMuJoCoEnv

        env = FourLinkImpulseMuJoCoEnv(model=model, push=push, dt=dt)
    else:
        raise ValueError(f"simulator must be 'model' or 'mujoco', got {simulator!r}")
    n = env.model.n
    obs, _ = env.reset(seed=seed)
    xs = np.empty((steps + 1, 2 * n))
    us = np.zeros((steps, n))
    xs[0] = obs
    state, start, total, fell, k = None, True, 0.0, False, 0
    while k < steps:
        action, state = controller.predict(
            obs, state=state, episode_start=np.array([start]), deterministic=True
        )
        start = False
        obs, reward, terminated, _, info = env.step(np.asarray(action, dtype=np.float32).reshape(n))
        total += reward
        us[k] = info["torque"]
        xs[k + 1] = obs
        k += 1
        if terminated:
            fell = True
            break
    xs[k + 1 :] = xs[k]
    return Trajectory(xs[None], us[None], env.dt), total, fell


def score(
    controller: Any,
    pushes: Sequence[Mapping[str, Any] | None],
    model: PlanarChain | None = None,
    steps: int = 500,
    tolerance_deg: float = 5.0,
    dt: float = 0.01,
    substeps: int = 1,
    simulator: str = "model",
) -> tuple[Objectives, Trajectory, np.ndarray]:
    """Objectives of ``controller`` on each push (P,), their trajectories and returns, in the
    experiment given by ``model``, ``dt``, ``substeps`` and ``tolerance_deg``, in the chain
    model or (``simulator="mujoco"``) in the MuJoCo twin."""
    runs = [
        run_episode(controller, push, model, steps, dt=dt, substeps=substeps, simulator=simulator)
        for push in pushes
    ]
    traj = Trajectory(
        np.concatenate([r[0].x for r in runs]), np.concatenate([r[0].u for r in runs]), runs[0][0].dt
    )
    objectives = evaluate(traj, model if model is not None else FourLinkModel(), tolerance_deg=tolerance_deg)
    objectives.fell |= np.array([r[2] for r in runs])
    return objectives, traj, np.array([r[1] for r in runs])
