"""The robot's MuJoCo model: MJCF written from a chain's own parameters, on a real foot.

:func:`twin_mjcf` writes an MJCF from a :class:`~posture_gym.model.PlanarChain`'s own
parameters, so the chain and its twin always describe the same robot:

* a box foot from ``-foot_heel`` to ``foot_toe`` (its sole at the ankle's height, as the
  chain's pinned ankle), with ``foot_mass`` spread over it, on a planar root (slide x,
  slide z, hinge about the plane's normal, as Gymnasium's walker2d) resting on a floor
  with friction ``friction``; only the foot touches the floor;
* the links as hinges about ``(0, -1, 0)``, pointing up at ``qpos = 0``, with their point
  masses (tiny inertia) where the chain has them, the joint ranges as MuJoCo limits and
  motors clipped at the torque limits; massless capsules on the links touch the floor
  only once the robot has fallen (a fall that the outcome reports);
* with ``copies > 1``, that many independent robots side by side in one model, one
  ``mj_step`` advancing them all (MuJoCo's constraint islands keep them apart; feet do
  not collide with each other), so a population is simulated in one call per step.

:class:`TwinSettings` holds what the twin adds to the chain: the foot, the floor and
MuJoCo's time step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from posture_gym._checks import flag, integer, positive
from posture_gym.model import PlanarChain

Array = NDArray[np.float64]

FOOT_HEIGHT = 0.02
"""Thickness of the box foot (m); its sole is at the ankle's height."""
FOOT_WIDTH = 0.1
ROBOT_SPACING = 1.0
"""Distance (m, along y) between the copies of a multi-robot model."""
CONTACT_DAMPING = 1.0
"""The contacts' damping ratio in MuJoCo's ``solref`` (critical). The time constant is
:attr:`TwinSettings.contact_time`, 5 ms by default: a stiffer floor than MuJoCo's default
20 ms, which lets a 70 kg robot sink 1.6 mm and tilt its foot 0.2 degrees."""
MAX_TIMESTEP = 0.0025
"""MuJoCo needs a time step at most half the contact's time constant (5 ms)."""
LINK_RADIUS = 0.02
"""Radius of the links' capsules (m): geometry only (massless), for floor contact after a fall
and for pictures."""
LINK_INERTIA = 1e-12
"""Rotational inertia of each point mass (MuJoCo needs one; it changes M by < 1e-11)."""


@dataclass(frozen=True)
class TwinSettings:
    """What the twin adds to the chain: the foot, the floor and the simulation step.

    ``foot_mass`` (kg) spread over the box foot; ``friction`` the floor's sliding
    friction coefficient; ``contact_time`` the contacts' stiffness as MuJoCo's ``solref``
    time constant (s; critically damped): 5 ms by default, larger is softer (a rubber
    sole, a mat); ``timestep`` MuJoCo's step (s); ``weld_foot`` fixes the foot to the
    world (no root joints: the chain alone, for checks against the model).
    """

    foot_mass: float = 1.0
    friction: float = 0.8
    timestep: float = 0.001
    weld_foot: bool = False
    contact_time: float = 0.005

    def __post_init__(self) -> None:
        positive("foot_mass", self.foot_mass)
        positive("friction", self.friction)
        positive("contact_time", self.contact_time, maximum=1.0)
        positive("timestep", self.timestep, maximum=MAX_TIMESTEP)
        flag("weld_foot", self.weld_foot)


def _robot_xml(chain: PlanarChain, settings: TwinSettings, i: int) -> tuple[str, str]:
    """The body tree and the motors of robot ``i``."""
    heel, toe = chain.foot_heel, chain.foot_toe
    half = (heel + toe) / 2
    root = (
        ""
        if settings.weld_foot
        else (
            f'<joint name="rootx{i}" type="slide" axis="1 0 0"/>'
            f'<joint name="rootz{i}" type="slide" axis="0 0 1"/>'
            f'<joint name="rooty{i}" type="hinge" axis="0 -1 0"/>'
        )
    )
    body = (
        f'<body name="foot{i}" pos="0 {i * ROBOT_SPACING!r} 0">{root}'
        f'<geom name="foot{i}" type="box" size="{half!r} {FOOT_WIDTH / 2!r} {FOOT_HEIGHT / 2!r}" '
        f'pos="{toe - half!r} 0 {FOOT_HEIGHT / 2!r}" mass="{settings.foot_mass!r}" '
        f'contype="1" conaffinity="0" friction="{settings.friction!r} 0.005 0.0001" rgba="0.2 0.2 0.2 1"/>'
    )
    close, motors = "</body>", ""
    for j in range(chain.n):
        c, length, mass = (float(a[j]) for a in (chain.com_fractions, chain.lengths, chain.masses))
        lo, hi = (float(v) for v in chain.joint_ranges[j])
        if j == 0:  # the chain's q1 is absolute from +x; the ankle hinge is 0 when the calf stands up
            lo, hi = lo - math.pi / 2, hi - math.pi / 2
        pos = "0 0 0" if j == 0 else f"0 0 {float(chain.lengths[j - 1])!r}"
        # links touch the floor only when the robot has fallen (the calf starts clear of it)
        start = min(2.0 * LINK_RADIUS, 0.5 * length) if j == 0 else 0.0
        body += (
            f'<body name="link{j}_{i}" pos="{pos}">'
            f'<joint name="q{j}_{i}" type="hinge" axis="0 -1 0" range="{lo!r} {hi!r}"/>'
            f'<inertial pos="0 0 {c * length!r}" mass="{mass!r}" '
            f'diaginertia="{LINK_INERTIA} {LINK_INERTIA} {LINK_INERTIA}"/>'
            f'<geom name="linkgeom{j}_{i}" type="capsule" fromto="0 0 {start!r} 0 0 {length!r}" '
            f'size="{LINK_RADIUS!r}" mass="0" contype="1" conaffinity="0"/>'
        )
        close += "</body>"
        limit = float(chain.torque_limits[j])
        motors += f'<motor name="tau{j}_{i}" joint="q{j}_{i}" ctrlrange="{-limit!r} {limit!r}"/>'
    return body + close, motors


def twin_mjcf(chain: PlanarChain, settings: TwinSettings | None = None, copies: int = 1) -> str:
    """The MJCF of ``copies`` robots ``chain`` on feet on one floor (see the module docstring)."""
    settings = TwinSettings() if settings is None else settings
    if not isinstance(chain, PlanarChain):
        raise ValueError(f"chain must be a PlanarChain, got {type(chain).__name__}")
    copies = integer("copies", copies, minimum=1)
    bodies, motors = zip(*(_robot_xml(chain, settings, i) for i in range(copies)), strict=True)
    return (
        '<mujoco model="posture_gym_twin"><compiler angle="radian" autolimits="true"/>'
        f'<default><geom solref="{settings.contact_time!r} {CONTACT_DAMPING!r}"/></default>'
        f'<option timestep="{settings.timestep!r}" gravity="0 0 {-float(chain.gravity)!r}" '
        'cone="elliptic"/>'
        '<worldbody><geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="1" '
        f'friction="{settings.friction!r} 0.005 0.0001" rgba="0.8 0.8 0.8 1"/>'
        f"{''.join(bodies)}</worldbody><actuator>{''.join(motors)}</actuator></mujoco>"
    )
