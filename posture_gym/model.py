"""The four-link planar inverted pendulum of the paper (calf, thigh, torso, arm; Table I).

Conventions (see DESIGN.md):

* ``q = [q1, q2, q3, q4]``: ``q1`` is the calf's absolute angle from the +x axis,
  counter-clockwise positive (upright is pi/2); ``q2..q4`` are the relative joint
  angles at the knee, hip and shoulder, so link ``i``'s absolute angle is
  ``phi_i = q1 + ... + qi``.  The arm hangs from the shoulder at ``q4 = pi``.
* The ankle is a pin at the origin on a massless foot that reaches ``foot_heel``
  behind (-x) and ``foot_toe`` in front (+x) of it.
* Links are massless; link ``i`` carries a point mass ``masses[i]`` at the fraction
  ``com_fractions[i]`` of its length from its proximal joint (1 = distal end).
* ``tau`` are the joint torques (ankle, knee, hip, shoulder), ``tau_i`` acting on
  link ``i`` and its reaction on link ``i-1``.

The equations of motion are written in absolute link angles, where they are short:
with ``A[i, j]`` the lever of link ``j`` in the position of mass ``i``,
``C = A^T diag(m) A`` and ``b = A^T m``,

    sum_k C_jk [cos(phi_j - phi_k) phi''_k + sin(phi_j - phi_k) phi'_k^2] + g b_j cos(phi_j)
        = tau_j - tau_{j+1} + Q_j,

and are mapped to joint coordinates with ``phi = S q`` (``S`` lower-triangular ones):
``M(q) = S^T M_abs S`` and ``bias = S^T h_abs``.

Every method vectorises over leading batch dimensions: ``q`` of shape ``(..., 4)``
gives ``(..., 4, 4)`` mass matrices, ``(..., 4)`` accelerations and so on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

UPRIGHT_STATE = np.array([np.pi / 2, 0.0, 0.0, np.pi, 0.0, 0.0, 0.0, 0.0])
"""The target state ``x*``: standing straight with the arm hanging, at rest."""

DEFAULT_JOINT_RANGES_DEG = np.array(
    [[45.0, 135.0], [-5.0, 140.0], [-110.0, 30.0], [180.0 - 85.0, 180.0 + 140.0]]
)
"""Joint ranges in degrees, as ``[low, high]`` of ``q`` (ankle: within 45 degrees of
upright; knee -5..140 with flexion positive; hip flexion 110 and extension 30, flexion
negative in this convention; shoulder -85..140 around the hanging arm).  The paper's
column is garbled; these are the ALGORITHMS.md reading and only flag falls."""

_T = np.eye(4) - np.eye(4, k=-1)  # phi -> q differences: q = T phi (T = S^-1)
_S = np.tril(np.ones((4, 4)))  # q -> phi cumulative sums


def _vector4(name: str, value: ArrayLike, *, positive: bool = False) -> Array:
    arr = np.array(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(4, float(arr))
    if arr.shape != (4,):
        raise ValueError(f"{name} must be a scalar or have 4 entries, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be positive, got {arr.tolist()}")
    return arr


def _batch(name: str, value: ArrayLike, size: int = 4) -> Array:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != size:
        raise ValueError(f"{name} must have shape (..., {size}), got {arr.shape}")
    return arr


class FourLinkModel:
    """Point-mass four-link planar pendulum on a pinned ankle with a foot.

    Args:
        masses: point masses of calf, thigh, torso and arm (kg). Table I: 17.5, 17.5,
            26.25, 8.75.
        lengths: link lengths (m). Table I: 0.5, 0.5, 1.0, 1.0.
        com_fractions: where each mass sits along its link, from the proximal joint
            (1 = distal end, the default reading of the paper; 0.5 = mid-link).
        gravity: gravitational acceleration (m/s^2), >= 0.
        torque_limit: symmetric torque bound per joint (N*m), scalar or 4 values.
        joint_ranges: ``(4, 2)`` array of ``[low, high]`` bounds of ``q`` (rad);
            defaults to :data:`DEFAULT_JOINT_RANGES_DEG`. Used to flag falls only.
        foot_heel, foot_toe: foot extent behind and in front of the ankle (m).

    Example:
        >>> m = FourLinkModel(masses=(20, 20, 30, 10))
        >>> m.mass_matrix(m.upright_q).shape
        (4, 4)
    """

    def __init__(
        self,
        masses: ArrayLike = (17.5, 17.5, 26.25, 8.75),
        lengths: ArrayLike = (0.5, 0.5, 1.0, 1.0),
        com_fractions: ArrayLike = (1.0, 1.0, 1.0, 1.0),
        gravity: float = 9.81,
        torque_limit: ArrayLike = 500.0,
        joint_ranges: ArrayLike | None = None,
        foot_heel: float = 0.1,
        foot_toe: float = 0.2,
    ) -> None:
        self.masses = _vector4("masses", masses, positive=True)
        self.lengths = _vector4("lengths", lengths, positive=True)
        self.com_fractions = _vector4("com_fractions", com_fractions, positive=True)
        if np.any(self.com_fractions > 1):
            raise ValueError(f"com_fractions must lie in (0, 1], got {self.com_fractions.tolist()}")
        if not (math.isfinite(gravity) and gravity >= 0):
            raise ValueError(f"gravity must be finite and >= 0, got {gravity}")
        self.gravity = float(gravity)
        self.torque_limit = _vector4("torque_limit", torque_limit, positive=True)
        ranges = (
            np.deg2rad(DEFAULT_JOINT_RANGES_DEG)
            if joint_ranges is None
            else np.array(joint_ranges, dtype=np.float64)
        )
        if ranges.shape != (4, 2) or not np.all(np.isfinite(ranges)):
            raise ValueError(f"joint_ranges must be a finite (4, 2) array, got shape {ranges.shape}")
        if np.any(ranges[:, 0] >= ranges[:, 1]):
            raise ValueError(f"joint_ranges need low < high per joint, got {ranges.tolist()}")
        self.joint_ranges = ranges
        for name, v in (("foot_heel", foot_heel), ("foot_toe", foot_toe)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if foot_heel + foot_toe <= 0:
            raise ValueError("the foot must have a positive length (foot_heel + foot_toe > 0)")
        self.foot_heel = float(foot_heel)
        self.foot_toe = float(foot_toe)

        # A[i, j]: lever of link j in the position of mass i.
        lever = np.tril(np.broadcast_to(self.lengths, (4, 4)), k=-1)
        lever[np.diag_indices(4)] = self.com_fractions * self.lengths
        self.levers = lever
        self.inertia = lever.T @ (self.masses[:, None] * lever)  # C
        self.gravity_moments = lever.T @ self.masses  # b
        self.shoulder_levers = np.array([*self.lengths[:3], 0.0])
        c, b, s = self.inertia, self.gravity * self.gravity_moments, self.shoulder_levers
        # Python floats for the scalar fast path (one env step costs a few microseconds).
        self._consts = (
            tuple(float(v) for v in c[np.triu_indices(4)]),
            tuple(float(v) for v in b),
            tuple(float(v) for v in s[:3]),
            tuple(float(v) for v in self.gravity_moments),
        )
        self._accelerations = _component_dynamics(*self._consts, self.gravity * self.total_mass)

    # ------------------------------------------------------------------ basics
    def __repr__(self) -> str:
        return (
            f"FourLinkModel(masses={self.masses.tolist()}, lengths={self.lengths.tolist()}, "
            f"com_fractions={self.com_fractions.tolist()}, gravity={self.gravity}, "
            f"torque_limit={self.torque_limit.tolist()}, foot_heel={self.foot_heel}, "
            f"foot_toe={self.foot_toe})"
        )

    @property
    def upright_state(self) -> Array:
        """The target state ``x* = [pi/2, 0, 0, pi, 0, 0, 0, 0]`` (a fresh copy)."""
        return UPRIGHT_STATE.copy()

    @property
    def upright_q(self) -> Array:
        return UPRIGHT_STATE[:4].copy()

    @property
    def total_mass(self) -> float:
        return float(self.masses.sum())

    @staticmethod
    def absolute_angles(q: ArrayLike) -> Array:
        """Link angles from the +x axis, ``phi_i = q1 + ... + qi``; ``(..., 4)``."""
        return np.cumsum(_batch("q", q), axis=-1)

    # -------------------------------------------------------------- kinematics
    def joint_positions(self, q: ArrayLike) -> Array:
        """Ankle, knee, hip, shoulder and hand positions; ``(..., 5, 2)``."""
        phi = self.absolute_angles(q)
        seg = self.lengths[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        out = np.zeros((*phi.shape[:-1], 5, 2))
        out[..., 1:, :] = np.cumsum(seg, axis=-2)
        return out

    def mass_positions(self, q: ArrayLike) -> Array:
        """Positions of the four point masses; ``(..., 4, 2)``."""
        phi = self.absolute_angles(q)
        return np.stack([np.cos(phi) @ self.levers.T, np.sin(phi) @ self.levers.T], axis=-1)

    def center_of_mass(self, q: ArrayLike) -> Array:
        """Whole-body centre of mass; ``(..., 2)``."""
        return np.einsum("i,...ij->...j", self.masses, self.mass_positions(q)) / self.total_mass

    def point_jacobians(self, q: ArrayLike) -> Array:
        """``d r_i / d q`` for each point mass ``i``; ``(..., 4, 2, 4)``."""
        phi = self.absolute_angles(q)
        dphi = np.stack([-np.sin(phi), np.cos(phi)], axis=-2)  # (..., 2, 4) d e_j / d phi_j
        jac_abs = self.levers[:, None, :] * dphi[..., None, :, :]  # (..., 4, 2, 4)
        return jac_abs @ _S

    def shoulder_jacobian(self, q: ArrayLike) -> Array:
        """``d(shoulder x, y) / d q``; ``(..., 2, 4)``. The arm angle does not move it."""
        phi = self.absolute_angles(q)
        jac_abs = self.shoulder_levers * np.stack([-np.sin(phi), np.cos(phi)], axis=-2)
        return jac_abs @ _S

    # ---------------------------------------------------------------- dynamics
    def _absolute_terms(self, q: Array, dq: Array) -> tuple[Array, Array, Array, Array, Array]:
        """Absolute angles and rates, ``M_abs``, the antisymmetric ``C sin(phi_j - phi_k)``
        and ``h_abs``; one complex exponential per angle gives every difference."""
        phi = np.cumsum(q, axis=-1)
        dphi = np.cumsum(dq, axis=-1)
        e = np.exp(1j * phi)
        rel = e[..., :, None] * e.conj()[..., None, :]  # exp(i (phi_j - phi_k))
        m_abs = self.inertia * rel.real
        d_abs = self.inertia * rel.imag  # antisymmetric
        h_abs = (d_abs @ (dphi**2)[..., None])[..., 0]
        h_abs += self.gravity * self.gravity_moments * e.real
        return phi, dphi, m_abs, d_abs, h_abs

    def mass_matrix(self, q: ArrayLike) -> Array:
        """Joint-space mass matrix ``M(q)``; ``(..., 4, 4)``, symmetric positive definite."""
        phi = self.absolute_angles(q)
        m_abs = self.inertia * np.cos(phi[..., :, None] - phi[..., None, :])
        return _S.T @ m_abs @ _S

    def bias(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """Coriolis, centrifugal and gravity torques ``V + G`` so that ``tau = M ddq + bias``."""
        q, dq = _batch("q", q), _batch("dq", dq)
        h_abs = self._absolute_terms(q, dq)[4]
        return np.cumsum(h_abs[..., ::-1], axis=-1)[..., ::-1]  # S^T h

    def gravity_torque(self, q: ArrayLike) -> Array:
        """The torque that holds posture ``q`` still: ``G(q)``; ``(..., 4)``."""
        q = _batch("q", q)
        return self.bias(q, np.zeros_like(q))

    def _external_abs(self, phi: Array, force: ArrayLike | None) -> Array | float:
        """Generalised force in absolute coordinates of a force at the shoulder."""
        if force is None:
            return 0.0
        f = _batch("external_force", force, 2)
        return self.shoulder_levers * (-np.sin(phi) * f[..., :1] + np.cos(phi) * f[..., 1:])

    def forward_dynamics(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, external_force: ArrayLike | None = None
    ) -> Array:
        """Joint accelerations ``ddq = M^-1 (tau + J_s^T F - V - G)``; ``(..., 4)``.

        ``external_force`` is an optional ``(..., 2)`` force (N) at the shoulder.
        """
        q, dq, tau = _batch("q", q), _batch("dq", dq), _batch("tau", tau)
        phi, _, m_abs, _, h_abs = self._absolute_terms(q, dq)
        rhs = tau @ _T + self._external_abs(phi, external_force) - h_abs  # T^T tau = tau @ T
        ddphi = np.linalg.solve(m_abs, rhs[..., None])[..., 0]
        return ddphi @ _T.T

    def forward_dynamics_derivatives(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, external_force: ArrayLike | None = None
    ) -> tuple[Array, Array, Array, Array]:
        """Exact first derivatives of :meth:`forward_dynamics`.

        Returns:
            ``(ddq, d ddq/dq, d ddq/d dq, d ddq/d tau)`` of shapes ``(..., 4)`` and
            ``(..., 4, 4)`` three times (row: output joint, column: input).
        """
        q, dq, tau = _batch("q", q), _batch("dq", dq), _batch("tau", tau)
        phi, dphi, m_abs, d_abs, h_abs = self._absolute_terms(q, dq)
        inv = inverse_spd4(m_abs)
        rhs = tau @ _T + self._external_abs(phi, external_force) - h_abs
        ddphi = (inv @ rhs[..., None])[..., 0]
        w = dphi**2
        # M_abs ddphi'' = rhs differentiated at fixed ddphi, with D = C sin(phi_j - phi_k):
        #   d/dphi:  D diag(ddphi) - M_abs diag(w) + diag(M_abs w - D ddphi - g b sin phi - dQ)
        #   d/ddphi: 2 D diag(dphi)
        # Multiplied by M_abs^-1 only M_abs^-1 D needs a matrix product (M_abs^-1 M_abs = I).
        diag = (m_abs @ w[..., None])[..., 0] - (d_abs @ ddphi[..., None])[..., 0]
        diag -= self.gravity * self.gravity_moments * np.sin(phi)
        if external_force is not None:
            f = _batch("external_force", external_force, 2)
            diag += self.shoulder_levers * (np.cos(phi) * f[..., :1] + np.sin(phi) * f[..., 1:])
        y = inv @ d_abs
        g_phi = y * ddphi[..., None, :] + inv * diag[..., None, :]
        for i in range(4):
            g_phi[..., i, i] -= w[..., i]
        g_dphi = y * (2.0 * dphi[..., None, :])
        d_q = -(_T @ g_phi @ _S)
        d_dq = -(_T @ g_dphi @ _S)
        d_tau = inv.copy()  # T inv T^T: differences of rows, then of columns
        d_tau[..., 1:, :] -= inv[..., :-1, :]
        d_tau[..., :, 1:] -= d_tau[..., :, :-1].copy()
        return ddphi @ _T.T, d_q, d_dq, d_tau

    def state_derivative(
        self, x: ArrayLike, tau: ArrayLike, external_force: ArrayLike | None = None
    ) -> Array:
        """``dx/dt = [dq, ddq]`` for states ``(..., 8)``."""
        x = _batch("x", x, 8)
        ddq = self.forward_dynamics(x[..., :4], x[..., 4:], tau, external_force)
        return np.concatenate([x[..., 4:], ddq], axis=-1)

    def apply_impulse(self, q: ArrayLike, dq: ArrayLike, impulse: ArrayLike) -> Array:
        """Velocity jump of an instantaneous impulse ``p`` (N*s, ``(..., 2)``) at the shoulder.

        ``dq+ = dq- + M^-1 J_s^T p``: the generalised momentum ``M dq`` changes by
        ``J_s^T p``, so its arm component (the arm's angular momentum about the
        shoulder) is conserved.
        """
        q, dq = _batch("q", q), _batch("dq", dq)
        phi = np.cumsum(q, axis=-1)
        m_abs = self.inertia * np.cos(phi[..., :, None] - phi[..., None, :])
        jump = np.linalg.solve(m_abs, self._external_abs(phi, impulse)[..., None])[..., 0]
        return dq + jump @ _T.T

    def mass_accelerations(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> Array:
        """Accelerations of the point masses; ``(..., 4, 2)``."""
        q, dq, ddq = _batch("q", q), _batch("dq", dq), _batch("ddq", ddq)
        phi, dphi, ddphi = (np.cumsum(a, axis=-1) for a in (q, dq, ddq))
        c, s, w = np.cos(phi), np.sin(phi), dphi**2
        ax = (-s * ddphi - c * w) @ self.levers.T
        ay = (c * ddphi - s * w) @ self.levers.T
        return np.stack([ax, ay], axis=-1)

    def zmp(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        ddq: ArrayLike,
        external_force: ArrayLike | None = None,
    ) -> Array:
        """Zero-moment point on the ground (x, m) for the motion ``(q, dq, ddq)``; ``(...)``.

        The point about which the ground reaction has no moment: the rate of
        angular momentum about it, less the moments of gravity and of the external
        shoulder force, vanishes. It must lie in ``[-foot_heel, foot_toe]`` for the
        foot not to tip.
        """
        pos = self.mass_positions(q)
        acc = self.mass_accelerations(q, dq, ddq)
        m, g = self.masses, self.gravity
        moment = np.einsum("i,...i->...", m, pos[..., 0] * (acc[..., 1] + g) - pos[..., 1] * acc[..., 0])
        vertical = np.einsum("i,...i->...", m, acc[..., 1]) + g * self.total_mass
        if external_force is not None:
            f = _batch("external_force", external_force, 2)
            sh = self.joint_positions(q)[..., 3, :]
            moment = moment - (sh[..., 0] * f[..., 1] - sh[..., 1] * f[..., 0])
            vertical = vertical - f[..., 1]
        return moment / vertical

    def energy(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """Kinetic plus potential energy (J, ground level 0); ``(...)``."""
        q, dq = _batch("q", q), _batch("dq", dq)
        phi, dphi, m_abs, _, _ = self._absolute_terms(q, dq)
        kinetic = 0.5 * np.einsum("...j,...jk,...k->...", dphi, m_abs, dphi)
        return kinetic + self.gravity * np.sin(phi) @ self.gravity_moments

    def joints_in_range(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Whether every joint is inside :attr:`joint_ranges`; ``(...)``."""
        q = _batch("q", q)
        lo, hi = self.joint_ranges[:, 0], self.joint_ranges[:, 1]
        return np.all((q >= lo) & (q <= hi), axis=-1)

    # ------------------------------------------------------- scalar fast path
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("_accelerations", None)  # a closure; rebuilt on unpickling
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._accelerations = _component_dynamics(*self._consts, self.gravity * self.total_mass)

    def rk4_components(
        self, x: Sequence[Any], tau: Sequence[Any], h: Any, fx: Any = None, trig: Any = math
    ) -> tuple[tuple[Any, ...], Any]:
        """One RK4 step of length ``h`` on the 8 state components (floats or arrays).

        ``h`` and ``fx`` (horizontal shoulder force, N; None for none) may be arrays of
        batch shape. Returns the new state and the zero-moment point of the applied
        torque at the start of the step (x, m; valid without push force). Unrolled on
        purpose: it is the inner loop of every env step.
        """
        acc = self._accelerations
        q0, q1, q2, q3, v0, v1, v2, v3 = x
        a0, a1, a2, a3, vertical = acc((q0, q1, q2, q3), (v0, v1, v2, v3), tau, fx, trig, True)
        hh = 0.5 * h
        u0, u1, u2, u3 = v0 + hh * a0, v1 + hh * a1, v2 + hh * a2, v3 + hh * a3
        b0, b1, b2, b3 = acc(
            (q0 + hh * v0, q1 + hh * v1, q2 + hh * v2, q3 + hh * v3), (u0, u1, u2, u3), tau, fx, trig
        )
        w0, w1, w2, w3 = v0 + hh * b0, v1 + hh * b1, v2 + hh * b2, v3 + hh * b3
        c0, c1, c2, c3 = acc(
            (q0 + hh * u0, q1 + hh * u1, q2 + hh * u2, q3 + hh * u3), (w0, w1, w2, w3), tau, fx, trig
        )
        z0, z1, z2, z3 = v0 + h * c0, v1 + h * c1, v2 + h * c2, v3 + h * c3
        d0, d1, d2, d3 = acc(
            (q0 + h * w0, q1 + h * w1, q2 + h * w2, q3 + h * w3), (z0, z1, z2, z3), tau, fx, trig
        )
        h6 = h / 6.0
        new = (
            q0 + h6 * (v0 + 2.0 * (u0 + w0) + z0),
            q1 + h6 * (v1 + 2.0 * (u1 + w1) + z1),
            q2 + h6 * (v2 + 2.0 * (u2 + w2) + z2),
            q3 + h6 * (v3 + 2.0 * (u3 + w3) + z3),
            v0 + h6 * (a0 + 2.0 * (b0 + c0) + d0),
            v1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
            v2 + h6 * (a2 + 2.0 * (b2 + c2) + d2),
            v3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
        )
        return new, tau[0] / vertical

    def com_components(self, q: Sequence[Any], trig: Any = math) -> tuple[Any, Any]:
        """Centre of mass (x, y) on components (floats or arrays)."""
        b0, b1, b2, b3 = self._consts[3]
        cos, sin = trig.cos, trig.sin
        p0 = q[0]
        p1 = p0 + q[1]
        p2 = p1 + q[2]
        p3 = p2 + q[3]
        total = self.total_mass
        x = (b0 * cos(p0) + b1 * cos(p1) + b2 * cos(p2) + b3 * cos(p3)) / total
        y = (b0 * sin(p0) + b1 * sin(p1) + b2 * sin(p2) + b3 * sin(p3)) / total
        return x, y

    def rk4_step(
        self,
        x: ArrayLike,
        tau: ArrayLike,
        dt: float,
        substeps: int = 1,
        push_force: ArrayLike | float = 0.0,
    ) -> Array:
        """Integrate ``(..., 8)`` states over ``dt`` with ``substeps`` RK4 steps.

        ``tau`` is held constant; ``push_force`` is a horizontal shoulder force (N),
        scalar or of batch shape.
        """
        x = _batch("x", x, 8)
        tau = np.broadcast_to(_batch("tau", tau), (*x.shape[:-1], 4))
        comps = [x[..., i] for i in range(8)]
        taus = [tau[..., i] for i in range(4)]
        h = dt / substeps
        fx = push_force if np.any(push_force) else None
        for _ in range(substeps):
            comps = self.rk4_components(comps, taus, h, fx, np)[0]
        return np.stack(np.broadcast_arrays(*comps), axis=-1)


def _component_dynamics(
    inertia: tuple[float, ...],
    gravity: tuple[float, ...],
    shoulder: tuple[float, ...],
    moments: tuple[float, ...],
    weight: float,
) -> Any:
    """Forward dynamics on components, with the model's constants bound in a closure.

    ``acc(q, dq, tau, fx, trig)`` takes sequences of 4 floats (``trig=math``) or 4
    arrays of one batch shape (``trig=numpy``) and returns the 4 joint
    accelerations; with ``reaction=True`` also the vertical ground reaction
    ``R_y = sum_i m_i (g + y_i'')`` (for the zero-moment point). The same
    straight-line code serves one env step (Python floats, no numpy call overhead)
    and a vector env of thousands of robots (one array per component). Tested
    equal to :meth:`FourLinkModel.forward_dynamics`.
    """
    c00, c01, c02, c03, c11, c12, c13, c22, c23, c33 = inertia
    b0, b1, b2, b3 = gravity
    s0, s1, s2 = shoulder
    g0, g1, g2, g3 = moments
    i00 = 1.0 / c00

    def acc(
        q: Sequence[Any],
        dq: Sequence[Any],
        tau: Sequence[Any],
        fx: Any,
        trig: Any,
        reaction: bool = False,
    ) -> tuple:
        cos, sin = trig.cos, trig.sin
        p0 = q[0]
        p1 = p0 + q[1]
        p2 = p1 + q[2]
        p3 = p2 + q[3]
        w0 = dq[0]
        w1 = w0 + dq[1]
        w2 = w1 + dq[2]
        w3 = w2 + dq[3]
        w0, w1, w2, w3 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
        k0, k1, k2, k3 = cos(p0), cos(p1), cos(p2), cos(p3)
        n0, n1, n2, n3 = sin(p0), sin(p1), sin(p2), sin(p3)
        # C_jk sin(phi_j - phi_k), j < k: the centrifugal couplings
        e01 = c01 * (n0 * k1 - k0 * n1)
        e02 = c02 * (n0 * k2 - k0 * n2)
        e03 = c03 * (n0 * k3 - k0 * n3)
        e12 = c12 * (n1 * k2 - k1 * n2)
        e13 = c13 * (n1 * k3 - k1 * n3)
        e23 = c23 * (n2 * k3 - k2 * n3)
        t0, t1, t2, t3 = tau
        r0 = t0 - t1 - (e01 * w1 + e02 * w2 + e03 * w3) - b0 * k0
        r1 = t1 - t2 - (e12 * w2 + e13 * w3 - e01 * w0) - b1 * k1
        r2 = t2 - t3 - (e23 * w3 - e02 * w0 - e12 * w1) - b2 * k2
        r3 = t3 + (e03 * w0 + e13 * w1 + e23 * w2) - b3 * k3
        if fx is not None:
            r0 = r0 - s0 * n0 * fx
            r1 = r1 - s1 * n1 * fx
            r2 = r2 - s2 * n2 * fx
        # C_jk cos(phi_j - phi_k), j < k: the absolute mass matrix off the diagonal
        m01 = c01 * (k0 * k1 + n0 * n1)
        m02 = c02 * (k0 * k2 + n0 * n2)
        m03 = c03 * (k0 * k3 + n0 * n3)
        m12 = c12 * (k1 * k2 + n1 * n2)
        m13 = c13 * (k1 * k3 + n1 * n3)
        m23 = c23 * (k2 * k3 + n2 * n3)
        # LDL^T solve (u_jk = l_jk d_k); the diagonal C_jj is constant.
        l10, l20, l30 = m01 * i00, m02 * i00, m03 * i00
        id1 = 1.0 / (c11 - l10 * m01)
        u21 = m12 - l20 * m01
        u31 = m13 - l30 * m01
        l21, l31 = u21 * id1, u31 * id1
        id2 = 1.0 / (c22 - l20 * m02 - l21 * u21)
        u32 = m23 - l30 * m02 - l31 * u21
        l32 = u32 * id2
        id3 = 1.0 / (c33 - l30 * m03 - l31 * u31 - l32 * u32)
        y1 = r1 - l10 * r0
        y2 = r2 - l20 * r0 - l21 * y1
        x3 = (r3 - l30 * r0 - l31 * y1 - l32 * y2) * id3
        x2 = y2 * id2 - l32 * x3
        x1 = y1 * id1 - l21 * x2 - l31 * x3
        x0 = r0 * i00 - l10 * x1 - l20 * x2 - l30 * x3
        if reaction:
            vertical = weight + (
                g0 * (k0 * x0 - n0 * w0)
                + g1 * (k1 * x1 - n1 * w1)
                + g2 * (k2 * x2 - n2 * w2)
                + g3 * (k3 * x3 - n3 * w3)
            )
            return x0, x1 - x0, x2 - x1, x3 - x2, vertical
        return x0, x1 - x0, x2 - x1, x3 - x2

    return acc


_UPPER = np.array([0, 1, 2, 3, 5, 6, 7, 10, 11, 15])  # flat indices of the upper triangle
_FULL = np.array([0, 1, 2, 3, 1, 4, 5, 6, 2, 5, 7, 8, 3, 6, 8, 9])  # upper entries -> 4x4


def inverse_spd4(m: Array) -> Array:
    """Inverses of symmetric positive definite 4x4 matrices ``(..., 4, 4)``, via LDL^T.

    Elementwise on the ten distinct entries (gathered into contiguous rows first),
    so a large batch costs a few dozen array operations instead of one LAPACK call
    per matrix.
    """
    lead = m.shape[:-2]
    e = np.moveaxis(m.reshape(*lead, 16)[..., _UPPER], -1, 0).copy()
    m00, m01, m02, m03, m11, m12, m13, m22, m23, m33 = e
    i0 = 1.0 / m00
    l10, l20, l30 = m01 * i0, m02 * i0, m03 * i0
    i1 = 1.0 / (m11 - l10 * m01)
    u21, u31 = m12 - l20 * m01, m13 - l30 * m01
    l21, l31 = u21 * i1, u31 * i1
    i2 = 1.0 / (m22 - l20 * m02 - l21 * u21)
    u32 = m23 - l30 * m02 - l31 * u21
    l32 = u32 * i2
    i3 = 1.0 / (m33 - l30 * m03 - l31 * u31 - l32 * u32)
    # rows of L^-1 (unit lower triangular), then M^-1 = L^-T D^-1 L^-1
    a10 = -l10
    a20, a21 = -l20 - l21 * a10, -l21
    a30, a31, a32 = -l30 - l31 * a10 - l32 * a20, -l31 - l32 * a21, -l32
    b30, b31, b32 = a30 * i3, a31 * i3, a32 * i3
    upper = np.stack(
        [
            i0 + a10 * a10 * i1 + a20 * a20 * i2 + a30 * b30,
            a10 * i1 + a20 * a21 * i2 + a30 * b31,
            a20 * i2 + a30 * b32,
            b30,
            i1 + a21 * a21 * i2 + a31 * b31,
            a21 * i2 + a31 * b32,
            b31,
            i2 + a32 * b32,
            b32,
            i3,
        ],
        axis=-1,
    )
    return upper[..., _FULL].reshape(*lead, 4, 4)
