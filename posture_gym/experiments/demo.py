"""Push the robot and watch it respond without a controller (``posture-gym demo``).

Zero torque, or torque that only cancels gravity; writes a snapshot strip and GIF
animations.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from posture_gym._checks import choice, positive
from posture_gym.envs.env import FourLinkImpulseEnv
from posture_gym.envs.render import StickFigure, snapshot_strip
from posture_gym.experiments.figures import new_figure
from posture_gym.experiments.folders import output_dir
from posture_gym.experiments.outputs import output_set, save_figure, save_gif
from posture_gym.model import FourLinkModel, PlanarChain
from posture_gym.push import PushSpec
from posture_gym.task import standing

TORQUES = ("zero", "gravity", "both")
MAX_SECONDS = 60.0
"""The longest push and response a demo draws (s)."""
MIN_DT = 1e-4
"""The shortest time step a demo integrates (s), as the problem's."""


def push_response(
    model: PlanarChain, force: float, duration: float, seconds: float, torque: str, dt: float = 0.01
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States during the push and the response after it, each until the robot falls (the
    env's fall test); returns (times, states, push force)."""
    x, n = model.upright_state, model.n
    times, states, forces = [0.0], [x], [force]
    env = FourLinkImpulseEnv(model=model, dt=dt, push=PushSpec.force(force, duration))
    for k in range(round(duration / dt)):  # the frames of the push, one env step apart
        x = model.rk4_step(x, np.zeros(n), dt, external_force=(force, 0.0))
        times.append((k + 1) * dt)
        states.append(x)
        forces.append(force)
        if not standing(model, env.task.limits, x[None])[0]:  # fell during the push: no more to show
            return np.array(times), np.array(states), np.array(forces)
    obs, _ = env.reset(seed=0)
    limit = model.torque_limits
    for k in range(round(seconds / dt)):
        tau = model.gravity_torque(obs[:n]) if torque == "gravity" else np.zeros(n)
        obs, _, terminated, truncated, _ = env.step(np.clip(tau / limit, -1, 1).astype(np.float32))
        times.append(duration + (k + 1) * dt)
        states.append(obs)
        forces.append(0.0)
        if terminated or truncated:
            break
    return np.array(times), np.array(states), np.array(forces)


@dataclass
class Response:
    """One torque's response: its GIF, the GIF's frames, the seconds shown after the push
    (shorter than asked when the robot fell; 0 if it fell during the push) and when it
    fell (``fell_at``, s from the push's start; None if it stood)."""

    label: str
    gif: Path
    frames: int
    seconds: float
    fell_at: float | None = None

    def summary(self, duration: float) -> str:
        """What happened, in words: stood, fell during the push, or fell under the torque."""
        if self.fell_at is None:
            return f"stood through {self.seconds:.2f} s of {self.label}"
        if self.fell_at <= duration:
            return f"fell during the push, {self.fell_at:.2f} s after it began"
        return f"fell after {self.seconds:.2f} s of {self.label}"


@dataclass
class Demo:
    """What :func:`push_demo` wrote."""

    responses: list[Response]
    figure: Path


@output_set()
def push_demo(
    out: str | Path = "out",
    torque: str = "both",
    force: float = 20.0,
    duration: float = 0.5,
    seconds: float = 2.0,
    dt: float = 0.01,
    snapshot_every: float = 0.1,
    fps: float = 25.0,
) -> Demo:
    """Push the robot (``force`` N for ``duration`` s), then let it respond for ``seconds``
    under ``torque`` (``"zero"``, ``"gravity"``-compensating or ``"both"``); write a snapshot
    strip (``demo.png``) and a GIF per torque."""
    choice("torque", torque, TORQUES)
    PushSpec.force(force, positive("duration", duration, maximum=MAX_SECONDS))
    positive("seconds", seconds, maximum=MAX_SECONDS)
    if positive("dt", dt, maximum=0.1) < MIN_DT:
        raise ValueError(f"dt must be at least {MIN_DT:g} s, got {dt:g}")
    positive("snapshot_every", snapshot_every)
    positive("fps", fps, maximum=100.0)
    folder = output_dir(out)
    model = FourLinkModel()
    modes = ("zero", "gravity") if torque == "both" else (torque,)
    fig = new_figure(12, 2.6 * len(modes))
    renderer = StickFigure(model, 320, 320)
    written = []
    for row, mode in enumerate(modes):
        t, x, f = push_response(model, force, duration, seconds, mode, dt)
        every = max(1, round(snapshot_every / dt))
        pick = np.arange(0, len(t), every)
        ax = fig.add_subplot(len(modes), 1, row + 1)
        label = "zero torque" if mode == "zero" else "gravity-compensating torque"
        title = f"{force:g} N push for {duration:g} s, then {label} (t in s)"
        snapshot_strip(model, x[pick, : model.n], t[pick], ax, title=title)
        stride = max(1, round(1.0 / (fps * dt)))
        frames = [renderer.rgb(x[k, : model.n], t[k], f[k]) for k in range(0, len(t), stride)]
        gif = save_gif(frames, folder / f"demo_{mode}_torque.gif", fps)
        fell = t[-1] < duration + seconds - 0.5 * dt  # the response stopped at a fall
        shown = max(0.0, float(t[-1] - duration))
        written.append(Response(label, gif, len(frames), shown, float(t[-1]) if fell else None))
    fig.tight_layout()
    save_figure(fig, folder / "demo.png")
    return Demo(written, folder / "demo.png")
