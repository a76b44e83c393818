"""The real foot's limits: when it has tipped or slid, and how far its centre of pressure is
from an edge.

Used by the twin's replay (:mod:`posture_gym.twin.replay`), the MuJoCo env and the
problem's constraints in the twin alike, so that all three classify a foot the same way.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from posture_gym.model import PlanarChain

Array = NDArray[np.float64]

TIP_DEG = 10.0
"""Foot pitch (degrees) past which the foot has tipped over."""
SLIP_M = 0.02
"""Foot travel (m) past which the foot has slipped."""


def foot_events(
    foot: Array, start_x: float | Array = 0.0, tip_deg: float = TIP_DEG, slip_m: float = SLIP_M
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Whether feet at poses ``foot`` (``[..., 3]``: x, z, pitch) have tipped (pitched past
    ``tip_deg``) and slipped (moved more than ``slip_m`` from ``start_x``)."""
    tipped = np.abs(foot[..., 2]) > np.deg2rad(tip_deg)
    slipped = np.abs(foot[..., 0] - start_x) > slip_m
    return tipped, slipped


def cop_margin(chain: PlanarChain, cop: Array, foot: Array) -> Array:
    """Distance (m) of the centre of pressure ``cop`` (world x) to the nearer edge of a foot
    at pose ``foot`` (``[..., 3]``); negative outside, NaN without contact."""
    local = (cop - foot[..., 0]) / np.cos(foot[..., 2])
    return np.minimum(local + chain.foot_heel, chain.foot_toe - local)
