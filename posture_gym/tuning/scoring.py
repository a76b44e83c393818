"""Scoring any controller on pushes with the paper's objectives, the same way for all.

A controller is anything with stable-baselines3's ``predict(obs, state=None,
episode_start=None, deterministic=True) -> (action, state)``: an SB3 agent, an
:class:`posture_gym.control.policy.ILQRPolicy`, or your own. Each push is one episode of
``FourLinkImpulseEnv`` (500 steps unless the robot falls); the trajectories are scored
by :func:`posture_gym.objectives.evaluate`, so an agent and an ILQR controller are
measured by the same f1, f2, f3 and fall flag. ``simulator="mujoco"`` runs the episodes
in ``FourLinkImpulseMuJoCo-v0`` instead (the same robot on a real foot; a tipped foot
ends the episode as a fall).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from posture_gym._checks import choice, integer
from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.envs.mujoco_env import FourLinkImpulseMuJoCoEnv
from posture_gym.model import FourLinkModel, PlanarChain
from posture_gym.objectives import Objectives, evaluate
from posture_gym.push import PAPER_PUSH, PushSpec
from posture_gym.trajectory import Trajectory
from posture_gym.tuning.scenarios import ScenarioSet
from posture_gym.twin.mjcf import TwinSettings

SIMULATORS = ("model", "mujoco")


def run_episode(
    controller: Any,
    push: PushSpec | Mapping[str, Any] | None = PAPER_PUSH,
    model: PlanarChain | None = None,
    steps: int = 500,
    seed: int = 0,
    dt: float = 0.01,
    substeps: int = 1,
    simulator: str = "model",
    sensor_noise: NDArray[np.float64] | None = None,
    torque_delay: int = 0,
    push_mode: str = "unactuated",
    twin: TwinSettings | None = None,
    start: NDArray[np.float64] | None = None,
) -> tuple[Trajectory, float, bool]:
    """One episode; returns the trajectory (1, steps+1, 2n), the return and whether it fell.

    ``sensor_noise`` (steps, 2n) is added to the observation the controller sees at each
    step (the trajectory records the true state); with ``torque_delay`` k the action
    chosen at step t acts at step t + k (zero torque before). After a fall the last
    state is held with zero torque, so every trajectory has the full length and the fall
    shows in the objectives' ``fell`` flag. With ``push_mode="actuated"`` the episode
    starts before a force push and the controller acts during it (the objectives then
    count from the push's start). ``twin``: the MuJoCo twin's foot, floor and contact
    (:class:`~posture_gym.twin.mjcf.TwinSettings`) with ``simulator="mujoco"``. ``start``:
    the state before the push (default upright at rest), as ``reset``'s ``initial_state``.
    """
    if choice("simulator", simulator, SIMULATORS) == "model":
        env: Any = FourLinkImpulseEnv(model=model, push=push, dt=dt, substeps=substeps, push_mode=push_mode)
    else:
        env = FourLinkImpulseMuJoCoEnv(model=model, push=push, dt=dt, push_mode=push_mode, twin=twin)
    n = env.model.n
    planned = getattr(controller, "dt", None)  # an ILQRPolicy plans at its dynamics' step
    if isinstance(planned, float) and abs(planned - env.dt) > 1e-9 * env.dt:
        raise ValueError(
            f"the controller plans in steps of {planned:g} s but the env steps {env.dt:g} s: its plan "
            f"would play {planned / env.dt:g} times too fast; build it with dt={env.dt:g}"
        )
    steps = integer("steps", steps, minimum=1)
    seed = integer("seed", seed, minimum=0)
    if sensor_noise is not None:
        try:
            sensor_noise = np.asarray(sensor_noise, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"sensor_noise must be an array of numbers, got {sensor_noise!r}") from None
    if sensor_noise is not None and np.shape(sensor_noise) != (steps, 2 * n):
        raise ValueError(f"sensor_noise must have shape {(steps, 2 * n)}, got {np.shape(sensor_noise)}")
    integer("torque_delay", torque_delay, minimum=0, maximum=steps - 1)
    obs, _ = env.reset(seed=seed, options=None if start is None else {"initial_state": start})
    xs = np.empty((steps + 1, 2 * n))
    us = np.zeros((steps, n))
    xs[0] = obs
    queue = [np.zeros(n, dtype=np.float32)] * int(torque_delay)
    state, start, total, fell, k = None, True, 0.0, False, 0
    while k < steps:
        seen = obs if sensor_noise is None else obs + sensor_noise[k]
        action, state = controller.predict(
            seen, state=state, episode_start=np.array([start]), deterministic=True
        )
        start = False
        queue.append(np.asarray(action, dtype=np.float32).reshape(n))
        obs, reward, terminated, _, info = env.step(queue.pop(0))
        total += reward
        us[k] = info["torque"]
        xs[k + 1] = obs
        k += 1
        if terminated:
            fell = True
            break
    xs[k + 1 :] = xs[k]
    return Trajectory(xs[None], us[None], env.dt), total, fell


def _score_episodes(
    controller: Any,
    episodes: Sequence[tuple[PushSpec, PlanarChain, NDArray[np.float64] | None, int]],
    steps: int,
    tolerance_deg: float,
    dt: float,
    substeps: int,
    simulator: str,
    push_mode: str = "unactuated",
    twin: TwinSettings | None = None,
) -> tuple[Objectives, Trajectory, np.ndarray]:
    """One episode per ``(push, robot, sensor noise, torque delay)``: the objectives (E,),
    each against its own robot, the trajectories and the returns (E,)."""
    if len(episodes) == 0:
        raise ValueError("scoring needs at least one push or scenario")
    rows, runs = [], []
    for push, robot, noise, delay in episodes:
        traj, ret, fell = run_episode(
            controller,
            push,
            robot,
            steps,
            dt=dt,
            substeps=substeps,
            simulator=simulator,
            sensor_noise=noise,
            torque_delay=delay,
            push_mode=push_mode,
            twin=twin,
        )
        objectives = evaluate(traj, robot, tolerance_deg=tolerance_deg)
        objectives.fell |= fell
        rows.append(objectives)
        runs.append((traj, ret))
    stacked = Objectives(
        **{f.name: np.concatenate([getattr(o, f.name) for o in rows]) for f in fields(Objectives)}
    )
    traj = Trajectory(
        np.concatenate([t.x for t, _ in runs]), np.concatenate([t.u for t, _ in runs]), runs[0][0].dt
    )
    return stacked, traj, np.array([r for _, r in runs])


def score(
    controller: Any,
    pushes: Sequence[PushSpec | Mapping[str, Any] | None],
    model: PlanarChain | None = None,
    steps: int = 500,
    tolerance_deg: float = 5.0,
    dt: float = 0.01,
    substeps: int = 1,
    simulator: str = "model",
    push_mode: str = "unactuated",
    twin: TwinSettings | None = None,
) -> tuple[Objectives, Trajectory, np.ndarray]:
    """Objectives of ``controller`` on each push (P,), their trajectories and returns, in the
    experiment given by ``model``, ``dt``, ``substeps`` and ``tolerance_deg``, in the chain
    model or (``simulator="mujoco"``) in the MuJoCo twin, the joints unactuated during a
    force push or (``push_mode="actuated"``) the controller acting in it; ``twin``: the
    twin's foot, floor and contact settings."""
    if isinstance(pushes, (PushSpec, Mapping)) or not isinstance(pushes, Sequence):
        raise ValueError(f"pushes must be a list of pushes (for one, [push]), got {pushes!r:.60}")
    robot = model if model is not None else FourLinkModel()
    episodes = [(PushSpec.parse(push), robot, None, 0) for push in pushes]
    return _score_episodes(
        controller, episodes, steps, tolerance_deg, dt, substeps, simulator, push_mode, twin
    )


def score_scenarios(
    controller: Any,
    scenarios: ScenarioSet | str,
    model: PlanarChain | None = None,
    steps: int = 500,
    tolerance_deg: float = 5.0,
    dt: float = 0.01,
    substeps: int = 1,
    simulator: str = "model",
    push_mode: str = "unactuated",
    twin: TwinSettings | None = None,
) -> tuple[Objectives, np.ndarray]:
    """Objectives (S,) of ``controller`` on each scenario of a set (a
    :class:`~posture_gym.tuning.scenarios.ScenarioSet` or its name) and the returns (S,): each
    scenario's robot (``model`` perturbed) under its push, with its sensor noise on the
    observations and its torque delay; objectives against the scenario's robot.

    The controller sees only noisy observations, the first one too: an
    :class:`~posture_gym.control.policy.ILQRPolicy` plans from a noisy post-push state here, while
    ``PostureProblem.simulate_scenarios`` plans from the true one and puts the noise in
    the feedback only. Without noise the two agree (a test, to 1e-6). ``push_mode`` and
    ``twin``: as :func:`score`'s.
    """
    nominal = model if model is not None else FourLinkModel()
    episodes = []
    for sc in ScenarioSet.parse(scenarios).scenarios:
        robot = sc.robot(nominal)
        episodes.append((sc.push, robot, sc.noise(steps, robot.n), sc.torque_delay))
    objectives, _, returns = _score_episodes(
        controller, episodes, steps, tolerance_deg, dt, substeps, simulator, push_mode, twin
    )
    return objectives, returns
