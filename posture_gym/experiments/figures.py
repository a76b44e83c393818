"""The reproduction's figures: the paper's Fig. 2 (fronts) and Fig. 3 (snapshots), and more.

Each function draws into a new matplotlib ``Figure`` (Agg, no window) and returns it;
the caller saves it. Inputs are plain arrays so that any optimiser's results can be
drawn.
"""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from posture_gym._checks import integer
from posture_gym.envs.render import snapshot_strip
from posture_gym.model import UPRIGHT_STATE, PlanarChain

OBJECTIVE_LABELS = ("f1: final angle RMSE (deg)", "f2: mean torque (N m)", "f3: recovery time (s)")
MARKERS = ("o", "s", "^", "D", "v", "P")
COLORS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
JOINTS = ("ankle", "knee", "hip", "shoulder")


def joint_name(j: int) -> str:
    """The paper's joint names, then ``joint 5``, ``joint 6``, ... for longer chains."""
    return JOINTS[j] if j < len(JOINTS) else f"joint {j + 1}"


MIN_DPI, MAX_DPI = 20, 600
"""Figures' resolutions: matplotlib draws nothing legible below 20 and runs out of memory far
above 600."""


def check_dpi(dpi: int) -> int:
    """``dpi`` if it is an integer in [:data:`MIN_DPI`, :data:`MAX_DPI`], else a ``ValueError``."""
    return integer("dpi", dpi, minimum=MIN_DPI, maximum=MAX_DPI)


def new_figure(width: float, height: float, dpi: int = 110) -> Figure:
    """A matplotlib Figure on the Agg canvas (no window, no pyplot state)."""
    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def front_planes(
    front: NDArray[np.float64],
    selections: Mapping[str, int],
    others: NDArray[np.float64] | None = None,
    dpi: int = 110,
    scale: float = 1.0,
) -> Figure:
    """Fig. 2: the non-dominated set in the planes f1-f2, f1-f3, f2-f3, plus a 3-D view.

    ``selections`` maps a label (e.g. "Case 1 (belief)") to a row of ``front``;
    ``others`` (optional) are the dominated evaluated points, drawn faintly.
    """
    fig = new_figure(13 * scale, 3.6 * scale, dpi)
    pairs = ((0, 1), (0, 2), (1, 2))
    for j, (a, b) in enumerate(pairs):
        ax = fig.add_subplot(1, 4, j + 1)
        if others is not None and len(others):
            ax.scatter(others[:, a], others[:, b], s=6, color="0.85", label="evaluated")
        ax.scatter(front[:, a], front[:, b], s=16, facecolors="none", edgecolors="k", label="MQEA front")
        for k, (label, i) in enumerate(selections.items()):
            ax.scatter(
                front[i, a],
                front[i, b],
                s=70,
                marker=MARKERS[k % 6],
                color=COLORS[k % 6],
                label=label,
                zorder=3,
            )
        ax.set_xlabel(OBJECTIVE_LABELS[a], fontsize=8)
        ax.set_ylabel(OBJECTIVE_LABELS[b], fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_title(f"({'abc'[j]})", fontsize=9)
    ax3 = fig.add_subplot(1, 4, 4, projection="3d")
    ax3.scatter(front[:, 0], front[:, 1], front[:, 2], s=10, color="k")
    for k, (label, i) in enumerate(selections.items()):
        ax3.scatter(*front[i], s=60, marker=MARKERS[k % 6], color=COLORS[k % 6], label=label)
    ax3.set_xlabel("f1", fontsize=8)
    ax3.set_ylabel("f2", fontsize=8)
    ax3.set_zlabel("f3", fontsize=8)
    ax3.tick_params(labelsize=6)
    ax3.set_title("(d) 3-D", fontsize=9)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def snapshot_strips(
    model: PlanarChain,
    states: Mapping[str, NDArray[np.float64]],
    dt: float,
    every: float = 0.2,
    until: float = 3.0,
    dpi: int = 110,
    scale: float = 1.0,
    feet: Mapping[str, NDArray[np.float64]] | None = None,
) -> Figure:
    """Fig. 3: a stick-figure strip every ``every`` seconds for each labelled trajectory;
    with ``feet`` (label -> (T+1, 3) foot poses, the MuJoCo twin's) the feet as they moved
    (Fig. 4)."""
    rows = len(states)
    fig = new_figure(12 * scale, 1.9 * rows * scale, dpi)
    stride = max(1, round(every / dt))
    for r, (label, x) in enumerate(states.items()):
        last = min(len(x) - 1, round(until / dt))
        pick = np.arange(0, last + 1, stride)
        ax = fig.add_subplot(rows, 1, r + 1)
        foot = None if feet is None else feet[label][pick]
        title = f"({'abcdefghijklmnop'[r % 16]}) {label}"
        snapshot_strip(model, x[pick, : model.n], pick * dt, ax, title=title, feet=foot)
    fig.tight_layout()
    return fig


def trajectories(
    states: Mapping[str, NDArray[np.float64]],
    torques: Mapping[str, NDArray[np.float64]],
    dt: float,
    zmp: Mapping[str, NDArray[np.float64]] | None = None,
    foot: tuple[float, float] | None = None,
    dpi: int = 110,
    scale: float = 1.0,
    target_q: NDArray[np.float64] | None = None,
) -> Figure:
    """Joint-angle errors (against ``target_q``, default the paper's upright posture) and
    torques over time per trajectory, and the ZMP against the foot."""
    cols = 3 if zmp is not None else 2
    fig = new_figure(4.2 * cols * scale, 2.2 * len(states) * scale, dpi)
    for r, label in enumerate(states):
        x, u = states[label], torques[label]
        n = u.shape[-1]
        target = UPRIGHT_STATE[:4] if target_q is None else np.asarray(target_q)
        if target.shape != (n,):
            raise ValueError(f"target_q must have {n} entries, got shape {target.shape}")
        t = np.arange(len(x)) * dt
        ax = fig.add_subplot(len(states), cols, cols * r + 1)
        for j in range(n):
            ax.plot(t, np.rad2deg(x[:, j] - target[j]), lw=1, label=joint_name(j))
        ax.set_ylabel("angle error (deg)", fontsize=7)
        ax.set_title(label, fontsize=8, loc="left")
        ax = fig.add_subplot(len(states), cols, cols * r + 2)
        for j in range(n):
            ax.plot(t[:-1], u[:, j], lw=1, label=joint_name(j))
        ax.set_ylabel("torque (N m)", fontsize=7)
        if zmp is not None:
            ax = fig.add_subplot(len(states), cols, cols * r + 3)
            ax.plot(t[:-1], zmp[label], lw=1, color="k")
            if foot is not None:
                ax.axhspan(-foot[0], foot[1], color="#2ca02c", alpha=0.15, label="foot")
            ax.set_ylabel("ZMP x (m)", fontsize=7)
    for ax in fig.axes:
        ax.tick_params(labelsize=7)
    fig.axes[0].legend(fontsize=6, ncol=4, loc="upper right")
    for ax in fig.axes[-cols:]:
        ax.set_xlabel("time after the push (s)", fontsize=7)
    fig.tight_layout()
    return fig


def cop_margins(
    margins: Mapping[str, NDArray[np.float64]], dt: float, dpi: int = 110, scale: float = 1.0
) -> Figure:
    """The centre of pressure's distance to the nearer foot edge over time, per controller
    (the MuJoCo twin; 0 at an edge; gaps where the foot carries no load or has tipped)."""
    fig = new_figure(7 * scale, 3 * scale, dpi)
    ax = fig.add_subplot(1, 1, 1)
    palette = matplotlib.colormaps["tab10"]
    top = 0.0
    for k, (label, m) in enumerate(margins.items()):
        t = np.arange(len(m)) * dt
        ax.plot(t, m, lw=1, color=palette(k % 10), label=label)
        if np.isfinite(m).any():
            top = max(top, float(np.nanmax(m)))
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylim(-0.05, 1.15 * top + 0.01)  # the margin lies in [0, half the foot] while it means something
    ax.set_xlabel("time after the push (s)", fontsize=8)
    ax.set_ylabel("CoP margin to the foot edge (m)", fontsize=8)
    ax.set_xlim(0, min(3.0, max(len(m) for m in margins.values()) * dt))
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    return fig
