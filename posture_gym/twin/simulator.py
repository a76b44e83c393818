"""The robot's MuJoCo twin: the same chain standing on a real foot that rests on a floor.

:class:`MuJoCoTwin` steps the model of :func:`~posture_gym.twin.mjcf.twin_mjcf` at
``timestep`` (1 ms) and reads, per robot, the chain's state in the chain's convention
(``q1`` the calf's *absolute* angle, foot pitch included), the foot's pose, the ground
reaction and the centre of pressure from the contact forces. The push acts at the
shoulder through ``xfrc_applied`` on the push link (the force at its centre of mass plus
the moment that moves it to the shoulder).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import positive
from posture_gym.model import PlanarChain
from posture_gym.twin.mjcf import TwinSettings, twin_mjcf

Array = NDArray[np.float64]

_log = logging.getLogger(__name__)


def _mujoco_warning(message: str) -> None:
    # MuJoCo would print its warnings and append them to MUJOCO_LOG.TXT in the working
    # directory; the twin detects instability itself (MuJoCoTwin.unstable) and reports it
    _log.debug("MuJoCo: %s", message)


mujoco.set_mju_user_warning(_mujoco_warning)


@dataclass
class Contact:
    """Per-robot ground reaction of the current state: total normal force ``fz`` (N), the
    horizontal force ``fx`` (N) on the foot, the centre of pressure ``cop`` (world x, m;
    NaN without contact) and the number of contact points."""

    fz: Array
    fx: Array
    cop: Array
    points: NDArray[np.int64]


_RESTING: dict[tuple[str, TwinSettings], Array] = {}
"""Resting foot poses by robot and twin settings."""


class MuJoCoTwin:
    """``copies`` robots of ``chain`` on real feet, simulated in MuJoCo (batched).

    Args:
        chain: the robot (any :class:`PlanarChain`).
        settings: foot, floor and time step (:class:`TwinSettings`).
        copies: how many independent robots the model holds.
        settle: start the feet resting in the floor as the robot settles them (else at
            height 0, touching it with no force yet).

    State access is batched over the robots: :meth:`set_chain_state` and
    :meth:`chain_state` use the chain's convention (``(P, 2n)``, ``q1`` absolute);
    :meth:`foot_pose` is ``(P, 3)`` ``[x, z, pitch]`` (pitch > 0: toe up).
    """

    def __init__(
        self, chain: PlanarChain, settings: TwinSettings | None = None, copies: int = 1, settle: bool = True
    ) -> None:
        self.chain = chain
        self.settings = TwinSettings() if settings is None else settings
        self.copies = int(copies)
        self.model = mujoco.MjModel.from_xml_string(twin_mjcf(chain, self.settings, copies))
        self.data = mujoco.MjData(self.model)
        n, P = chain.n, self.copies
        jid = np.array([[self.model.joint(f"q{j}_{i}").id for j in range(n)] for i in range(P)])
        self._qpos = self.model.jnt_qposadr[jid]  # (P, n)
        self._qvel = self.model.jnt_dofadr[jid]
        self._ctrl = np.array([[self.model.actuator(f"tau{j}_{i}").id for j in range(n)] for i in range(P)])
        self._links = np.array([[self.model.body(f"link{j}_{i}").id for j in range(n)] for i in range(P)])
        self._push_body = self._links[:, chain.push_link]
        self._foot_geom = np.array([self.model.geom(f"foot{i}").id for i in range(P)])
        self._robot_of_geom = np.full(self.model.ngeom, -1)  # foot geoms -> their robot
        self._robot_of_geom[self._foot_geom] = np.arange(P)
        self._robot_of_link = np.full(self.model.ngeom, -1)  # link geoms -> their robot
        for i in range(P):
            for j in range(n):
                self._robot_of_link[self.model.geom(f"linkgeom{j}_{i}").id] = i
        self._bad_steps = 0
        if self.settings.weld_foot:
            self._root_qpos = self._root_qvel = None
        else:
            rid = np.array([[self.model.joint(f"root{a}{i}").id for a in "xzy"] for i in range(P)])
            self._root_qpos, self._root_qvel = self.model.jnt_qposadr[rid], self.model.jnt_dofadr[rid]
        self._offset = np.r_[math.pi / 2, np.zeros(n - 1)]
        self.push_force = np.zeros(P)  # horizontal push at the shoulder (N) while it is set
        self._scheduled = np.zeros(P)  # schedule_push's force (N) ...
        self._scheduled_steps = 0  # ... and the MuJoCo steps of it still to come
        # the resting foot pose, shared by twins of the same robot (a settle costs ~20 ms)
        self._rest = None if settle else np.zeros(2)
        if settle:
            self._rest = _RESTING.get((repr(chain), self.settings))
        self.reset()
        if settle:
            _RESTING[(repr(chain), self.settings)] = self._rest

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def total_mass(self) -> float:
        """Mass of one robot, foot included (kg)."""
        return float(self.chain.total_mass + self.settings.foot_mass)

    # ---------------------------------------------------------------- state
    def reset(self, x: ArrayLike | None = None) -> None:
        """Every robot at chain state ``x`` ((2n,) or (P, 2n); default upright at rest), the
        foot at the origin resting in the floor as the upright robot settles it (a fraction
        of a millimetre: the contact is soft), so the floor carries the weight from the
        first instant; no push and no torque."""
        mujoco.mj_resetData(self.model, self.data)
        self.push_force[:] = 0.0
        self._scheduled_steps = 0
        if self._root_qpos is not None:
            self.data.qpos[self._root_qpos[:, 1:]] = self._resting_foot()
        self.set_chain_state(self.chain.upright_state if x is None else x)

    def _resting_foot(self) -> Array:
        """``[z, pitch]`` of the foot under the upright robot at rest (settled once per twin,
        in a model of one robot: 0.5 s of MuJoCo with the joints held upright)."""
        if self._rest is None:
            one = MuJoCoTwin(self.chain, self.settings, copies=1, settle=False)
            one.reset()
            x0 = self.chain.upright_state
            for _ in range(round(0.5 / one.timestep)):
                x = one.chain_state()
                tau = 1000.0 * (x0[: self.chain.n] - x[:, : self.chain.n]) - 600.0 * x[:, self.chain.n :]
                one.step(tau, one.timestep)
            self._rest = one.foot_pose()[0, 1:].copy()
        return self._rest

    def set_chain_state(self, x: ArrayLike) -> None:
        """Set every robot's joints from chain states (the foot keeps its pose)."""
        n, P = self.chain.n, self.copies
        X = np.broadcast_to(np.asarray(x, dtype=np.float64), (P, 2 * n))
        if not np.all(np.isfinite(X)):
            raise ValueError("chain states must be finite (got NaN or inf)")
        q, dq = X[:, :n] - self._offset, X[:, n:].copy()
        if self._root_qpos is not None:  # q1 is absolute: take the foot's pitch out
            q[:, 0] -= self.data.qpos[self._root_qpos[:, 2]]
            dq[:, 0] -= self.data.qvel[self._root_qvel[:, 2]]
        self.data.qpos[self._qpos] = q
        self.data.qvel[self._qvel] = dq
        mujoco.mj_forward(self.model, self.data)

    def chain_state(self) -> Array:
        """The robots' states in the chain's convention, (P, 2n): ``q1`` the calf's absolute
        angle from +x (the foot's pitch included), ``q2..qn`` relative."""
        q = self.data.qpos[self._qpos] + self._offset
        dq = self.data.qvel[self._qvel].copy()
        if self._root_qpos is not None:
            q[:, 0] += self.data.qpos[self._root_qpos[:, 2]]
            dq[:, 0] += self.data.qvel[self._root_qvel[:, 2]]
        return np.concatenate([q, dq], axis=1)

    def foot_pose(self) -> Array:
        """``[x, z, pitch]`` of each foot (m, m, rad; pitch > 0 lifts the toe); (P, 3)."""
        if self._root_qpos is None:
            return np.zeros((self.copies, 3))
        return self.data.qpos[self._root_qpos].copy()

    def foot_velocity(self) -> Array:
        if self._root_qvel is None:
            return np.zeros((self.copies, 3))
        return self.data.qvel[self._root_qvel].copy()

    def center_of_mass(self) -> Array:
        """Each robot's centre of mass, foot included, in its own plane ``(x, z)``; (P, 2)."""
        m, d = self.model, self.data
        bodies = np.concatenate([self.model.geom_bodyid[self._foot_geom][:, None], self._links], axis=1)
        mass = m.body_mass[bodies]  # (P, n+1)
        pos = d.xipos[bodies][..., [0, 2]]
        return np.einsum("pb,pbk->pk", mass, pos) / mass.sum(axis=1, keepdims=True)

    def shoulder(self) -> Array:
        """World position of each robot's push point (x, y, z); (P, 3)."""
        d, body = self.data, self._push_body
        length = float(self.chain.lengths[self.chain.push_link])
        return d.xpos[body] + d.xmat[body].reshape(-1, 3, 3)[:, :, 2] * length

    # ------------------------------------------------------------- contacts
    def contact(self) -> Contact:
        """Ground reaction and centre of pressure per robot, from the contact forces.

        With elliptic cones a contact's force in its own frame is ``efc_force`` at its
        address (normal first), the same as ``mj_contactForce`` (a test checks it); the
        world force is ``frame' f`` and the centre of pressure, the point of the floor
        line about which the contact forces have no moment, ``sum(fz x - fx z) / sum(fz)``.
        """
        d, P = self.data, self.copies
        ok = np.zeros(0, dtype=np.int64)
        if d.ncon:
            con = d.contact
            g2 = self._robot_of_geom[con.geom2]
            robot = np.maximum(self._robot_of_geom[con.geom1], g2)
            adr = con.efc_address
            ok = np.flatnonzero((robot >= 0) & (adr >= 0))  # an excluded contact: no force
        if not ok.size:  # no contact on a foot (bincount of nothing would be integers)
            fz, fx, moment, points = np.zeros(P), np.zeros(P), np.zeros(P), np.zeros(P, dtype=np.int64)
        else:
            robot = robot[ok]
            local = d.efc_force[adr[ok, None] + np.arange(3)]  # normal, tangent 1, tangent 2
            frame = con.frame[ok].reshape(-1, 3, 3)  # rows: normal, tangent 1, tangent 2
            world = np.einsum("cij,ci->cj", frame, local)
            # the normal points from geom1 to geom2: the floor (geom1) pushes the foot along it
            world *= np.where(g2[ok] >= 0, 1.0, -1.0)[:, None]
            pos = con.pos[ok]
            fz = np.bincount(robot, world[:, 2], minlength=P)
            fx = np.bincount(robot, world[:, 0], minlength=P)
            # moment about the floor line z = 0: contact points sit a penetration depth below
            # it, where opposing friction forces at heel and toe would otherwise shift the CoP
            moment = np.bincount(robot, world[:, 2] * pos[:, 0] - world[:, 0] * pos[:, 2], minlength=P)
            points = np.bincount(robot, minlength=P)
        with np.errstate(invalid="ignore", divide="ignore"):
            cop = np.where(fz > 0, moment / fz, np.nan)
        return Contact(fz, fx, cop, points)

    def links_on_floor(self) -> NDArray[np.bool_]:
        """Which robots have a link (not the foot) touching the floor: fallen; (P,)."""
        out = np.zeros(self.copies, dtype=bool)
        if self.data.ncon:
            con = self.data.contact
            robot = np.maximum(self._robot_of_link[con.geom1], self._robot_of_link[con.geom2])
            out[robot[robot >= 0]] = True
        return out

    @property
    def unstable(self) -> bool:
        """Whether MuJoCo found the simulation unstable (non-finite or huge accelerations)
        since the last reset: it then resets the whole model, so no robot's state can be
        trusted any more."""
        return int(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) > 0

    # ------------------------------------------------------------ stepping
    def _apply_push(self) -> None:
        """``xfrc_applied`` on the push link: the push at its centre of mass and the moment
        of moving it to the shoulder."""
        d, body = self.data, self._push_body
        d.xfrc_applied[body] = 0.0
        if not self.push_force.any():
            return
        arm = self.shoulder() - d.xipos[body]
        f = self.push_force
        applied = np.zeros((self.copies, 6))  # the force along x, and its moment arm x force
        applied[:, 0] = f
        # np.cross(arm, (f, 0, 0)) term for term (its signed zeros too), without its overhead
        applied[:, 3] = arm[:, 1] * 0.0 - arm[:, 2] * 0.0
        applied[:, 4] = arm[:, 2] * f - arm[:, 0] * 0.0
        applied[:, 5] = arm[:, 0] * 0.0 - arm[:, 1] * f
        d.xfrc_applied[body] = applied

    def schedule_push(self, magnitudes: ArrayLike, duration: float, gain: float = 1.0) -> None:
        """Push every robot from the next :meth:`step` on: a horizontal force ``magnitudes``
        x ``gain`` ((P,) or one, N) at the push point for ``duration`` seconds, in whole
        MuJoCo steps (at least one, the force scaled so that force x time is exact: a push
        shorter than a MuJoCo step is not lost), however the steps that follow divide it.
        ``gain`` turns other units into N (``1 / duration`` for an impulse in N s)."""
        steps = max(1, round(float(duration) / self.timestep))
        mags = np.broadcast_to(np.asarray(magnitudes, dtype=np.float64), (self.copies,))
        self._scheduled = mags * (float(duration) / (steps * self.timestep)) * gain
        self._scheduled_steps = steps

    @property
    def push_steps(self) -> int:
        """The MuJoCo steps a scheduled push (:meth:`schedule_push`) still has to act."""
        return self._scheduled_steps

    @property
    def pushing(self) -> bool:
        """Whether a scheduled push still has steps to act."""
        return self._scheduled_steps > 0

    def cancel_push(self) -> None:
        """Drop what is left of a scheduled push."""
        self._scheduled_steps = 0

    def step(self, tau: ArrayLike, duration: float) -> None:
        """Hold torques ``tau`` ((n,) or (P, n), N*m; clipped at the limits by MuJoCo;
        non-finite ones act as 0) for ``duration`` seconds (rounded to whole time steps),
        under the scheduled push while it lasts."""
        steps = max(1, round(duration / self.timestep))
        if self._scheduled_steps > 0:  # the first MuJoCo steps under the push, then the rest
            pushed = min(steps, self._scheduled_steps)
            self.push_force[:] = self._scheduled
            self._scheduled_steps -= pushed
            self._mj_steps(tau, pushed)
            self.push_force[:] = 0.0
            if steps > pushed:
                self._mj_steps(tau, steps - pushed)
            return
        self._mj_steps(tau, steps)

    def _mj_steps(self, tau: ArrayLike, steps: int) -> None:
        """``steps`` MuJoCo steps under torques ``tau`` and the push force, if one is set."""
        ctrl = np.broadcast_to(np.asarray(tau, dtype=np.float64), self._ctrl.shape)
        self.data.ctrl[self._ctrl] = np.where(np.isfinite(ctrl), ctrl, 0.0)
        if self.push_force.any():
            for _ in range(steps):  # the shoulder moves: its moment arm is updated every step
                self._apply_push()
                mujoco.mj_step(self.model, self.data)
        else:
            self.data.xfrc_applied[self._push_body] = 0.0
            mujoco.mj_step(self.model, self.data, nstep=steps)
        mujoco.mj_forward(self.model, self.data)  # contacts and positions of the state reached

    def mass_matrix(self) -> Array:
        """The full joint-space mass matrix (nv, nv) at the current state."""
        out = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, out)
        return out

    def chain_dofs(self, robot: int = 0) -> NDArray[np.int64]:
        """The dof indices of robot ``robot``'s chain joints (ankle to the last joint)."""
        return self._qvel[robot].copy()


def check_control_step(dt: Any, timestep: float) -> int:
    """The number of MuJoCo steps in a control step ``dt``; it must be a whole number."""
    dt = positive("dt", dt)
    ratio = dt / timestep
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ValueError(
            f"the control step dt = {dt:g} s must be a whole multiple of MuJoCo's time step {timestep:g} s"
        )
    return round(ratio)
