"""Stick-figure drawings of any planar chain (the paper's Fig. 3), with matplotlib.

:class:`StickFigure` keeps its artists and only moves them, so a frame costs a
few milliseconds; :func:`snapshot_strip` draws poses side by side into any axes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from numpy.typing import ArrayLike, NDArray
from PIL import Image, ImageColor, ImageDraw

from posture_gym.model import PlanarChain

LINK_COLORS = ("#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
"""Link colours from the ankle up (calf, thigh, torso, arm for the paper's robot), cycled."""


def link_color(j: int) -> str:
    return LINK_COLORS[j % len(LINK_COLORS)]


PUSH_COLOR = "#ff7f0e"
_NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "cairo", "template", "pgf"}


def _limits(model: PlanarChain) -> tuple[float, float, float]:
    """The view: from a little below the ankle to a little above the upright posture's
    highest point (the paper's robot: its shoulder; the hanging arm does not count)."""
    reach = float(model.joint_positions(model.upright_q)[:, 1].max())
    return reach, -0.15 * reach, 1.1 * reach


def foot_points(
    model: PlanarChain, foot: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ankle and the heel/toe ends ``(2, 2)`` of a foot at pose ``[x, z, pitch]`` (None:
    the chain's pinned foot at the origin)."""
    x, z, pitch = (0.0, 0.0, 0.0) if foot is None else (float(v) for v in foot)
    ankle = np.array([x, z])
    direction = np.array([np.cos(pitch), np.sin(pitch)])
    return ankle, np.stack([ankle - model.foot_heel * direction, ankle + model.foot_toe * direction])


class StickFigure:
    """Renders poses to RGB arrays (Pillow), or to a matplotlib window in ``human`` mode."""

    def __init__(
        self, model: PlanarChain, width: int = 480, height: int = 480, human: bool = False, fps: int = 50
    ) -> None:
        if width < 16 or height < 16:
            raise ValueError(f"render size must be at least 16x16 pixels, got {width}x{height}")
        self.model, self.width, self.height, self.fps, self.human = model, width, height, fps, human
        self.reach, self.ymin, self.ymax = _limits(model)
        self.half = 0.5 * (self.ymax - self.ymin) * width / height
        self.fig = self._window() if human else None

    # ------------------------------------------------------------- rgb_array
    def _pixels(self, xy: ArrayLike) -> NDArray[np.float64]:
        xy = np.asarray(xy, dtype=np.float64)
        px = (xy[..., 0] + self.half) / (2.0 * self.half) * self.width
        py = (self.ymax - xy[..., 1]) / (self.ymax - self.ymin) * self.height
        return np.stack([px, py], axis=-1)

    def rgb(
        self,
        q: ArrayLike,
        time: float | None = None,
        push_force: float = 0.0,
        zmp: float | None = None,
        foot: ArrayLike | None = None,
    ) -> NDArray[np.uint8]:
        """The pose as an ``(height, width, 3)`` uint8 image; ``foot`` ``[x, z, pitch]`` for a
        free foot (the MuJoCo twin), else the pinned one at the origin."""
        model = self.model
        img = Image.new("RGB", (self.width, self.height), "white")
        draw = ImageDraw.Draw(img)
        scale = min(self.width, self.height) / 480.0
        line = max(1, round(3 * scale))
        ground = self._pixels([[-self.half, 0.0], [self.half, 0.0]])
        draw.line([tuple(p) for p in ground], fill=(153, 153, 153), width=1)
        ankle, ends = foot_points(model, foot)
        draw.line([tuple(p) for p in self._pixels(ends)], fill="black", width=max(2, round(5 * scale)))
        joints = self._pixels(model.joint_positions(q) + ankle)
        for j in range(model.n):
            draw.line([tuple(joints[j]), tuple(joints[j + 1])], fill=link_color(j), width=line)
        r = max(1.0, 2.5 * scale)
        for x, y in joints[:-1]:
            draw.ellipse([x - r, y - r, x + r, y + r], fill=(51, 51, 51))
        for (x, y), m in zip(self._pixels(model.mass_positions(q) + ankle), model.masses, strict=True):
            rm = max(1.5, 4.0 * scale * np.sqrt(m / 10.0))
            draw.ellipse([x - rm, y - rm, x + rm, y + rm], fill="black")
        cx, cy = self._pixels(model.com(q) + ankle)
        c = max(2.0, 6.0 * scale)
        draw.line([(cx - c, cy - c), (cx + c, cy + c)], fill=(77, 77, 77), width=max(1, line - 1))
        draw.line([(cx - c, cy + c), (cx + c, cy - c)], fill=(77, 77, 77), width=max(1, line - 1))
        if zmp is not None and np.isfinite(zmp) and abs(zmp) < 10 * self.half:
            zx, zy = self._pixels([zmp, 0.0])
            t = max(3.0, 8.0 * scale)
            draw.polygon([(zx, zy - t), (zx - t, zy + 0.6 * t), (zx + t, zy + 0.6 * t)], fill=PUSH_COLOR)
        if push_force:
            tip = model.push_point(q) + ankle
            tail = tip - np.array([0.25 * self.reach * np.sign(push_force), 0.0])
            (tx, ty), (hx, hy) = self._pixels(tip), self._pixels(tail)
            draw.line([(hx, hy), (tx, ty)], fill=PUSH_COLOR, width=line)
            head, sgn = max(3.0, 10.0 * scale), np.sign(push_force)
            draw.polygon([(tx, ty), (tx - sgn * head, ty - 0.6 * head), (tx - sgn * head, ty + 0.6 * head)],
                         fill=PUSH_COLOR)  # fmt: skip
        if time is not None:
            draw.text((0.02 * self.width, 0.02 * self.height), f"t = {time:5.2f} s", fill="black")
        return np.asarray(img, dtype=np.uint8).copy()

    # ----------------------------------------------------------------- human
    def _window(self) -> Any:
        import matplotlib.pyplot as plt

        dpi = 100
        fig = plt.figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.axis("off")
        self.image = ax.imshow(np.full((self.height, self.width, 3), 255, dtype=np.uint8))
        return fig

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Show a frame of :meth:`rgb` in the window (``human`` mode); no pause on headless
        backends. The window shows exactly what ``rgb_array`` returns."""
        import matplotlib.pyplot as plt

        if self.fig is None:
            self.fig = self._window()
        self.image.set_data(frame)
        if matplotlib.get_backend().lower() in _NON_INTERACTIVE:
            self.fig.canvas.draw()
        else:
            plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self.fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None


def snapshot_strip(
    model: PlanarChain,
    qs: ArrayLike,
    times: ArrayLike,
    ax: Axes,
    spacing: float | None = None,
    title: str | None = None,
    feet: ArrayLike | None = None,
) -> Any:
    """Poses ``qs`` (T, n) drawn side by side along x, as in the paper's Figs. 3 and 4;
    ``feet`` (T, 3) the foot poses of a free foot (the MuJoCo twin)."""
    qs = np.asarray(qs)
    reach = _limits(model)[0]
    spacing = 0.6 * reach if spacing is None else spacing
    feet_arr = [None] * len(qs) if feet is None else np.asarray(feet)
    for k, (q, t) in enumerate(zip(qs, np.asarray(times), strict=True)):
        ankle, ends = foot_points(model, feet_arr[k])
        shift = np.array([k * spacing, 0.0]) + ankle
        pts = model.joint_positions(q) + shift
        ax.plot(ends[:, 0] + k * spacing, ends[:, 1], "k", lw=3)
        for i in range(model.n):  # links past the push point (the arm) thinner, so the torso shows
            thin = i > model.push_link
            ax.plot(pts[i : i + 2, 0], pts[i : i + 2, 1], color=link_color(i), lw=1.2 if thin else 2.2)
        masses = model.mass_positions(q) + shift
        ax.scatter(masses[:, 0], masses[:, 1], s=0.6 * model.masses, color="k", zorder=3)
        ax.text(k * spacing + ankle[0], -0.12 * reach, f"{t:.1f}", ha="center", fontsize=7)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_aspect("equal")
    ax.axis("off")
    if title:
        ax.set_title(title, fontsize=9, loc="left")
    return ax


def _gif_palette() -> Any:
    """A fixed palette: the drawing colours and a grey ramp (frames share it, so a GIF is
    written without quantising every frame anew)."""
    colors = [ImageColor.getrgb(c) for c in (*LINK_COLORS, PUSH_COLOR)]
    colors += [(v, v, v) for v in range(0, 256, 17)]  # white, black and 14 greys
    flat = [channel for rgb in colors for channel in rgb]
    palette = Image.new("P", (1, 1))
    palette.putpalette(flat + flat[-3:] * (256 - len(colors)))
    return palette


def save_gif(frames: Sequence[NDArray[np.uint8]], path: str | Path, fps: float) -> Path:
    """Write RGB frames as a looping GIF (Pillow, which matplotlib already needs), every
    frame mapped onto one palette of the renderer's colours and greys."""
    if not frames:
        raise ValueError("no frames to write")
    path = Path(path)
    palette = _gif_palette()
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    return path
