"""The robot: a planar serial chain of point masses on a pinned ankle, and the paper's instance.

Conventions (the same in the envs, the ILQR and the MuJoCo twin):

* ``q = [q1, ..., qn]``: ``q1`` is the first link's absolute angle from the +x axis,
  counter-clockwise positive (upright is pi/2); ``q2..qn`` are relative joint
  angles, so link ``j``'s absolute angle is ``phi_j = q1 + ... + qj``. The state is
  ``x = [q, dq]`` of size ``2n``.
* The ankle is a pin at the origin on a massless foot that reaches ``foot_heel``
  behind (-x) and ``foot_toe`` in front (+x) of it.
* Links are massless; link ``j`` carries a point mass ``masses[j]`` at the fraction
  ``com_fractions[j]`` of its length from its proximal joint (1 = distal end).
* ``tau`` are the joint torques, ``tau_j`` acting on link ``j`` and its reaction on
  link ``j - 1``; an external force acts at the push point, the distal end of link
  ``push_link``. ``M(q) ddq + bias(q, dq) = tau + J_push(q)' F`` (MuJoCo's
  ``qfrc_bias`` sign).

:class:`PlanarChain` is the front end: it validates, broadcasts leading batch
dimensions and calls the compiled kernels of :mod:`posture_gym.kernels`, the one
implementation of every formula. :class:`FourLinkModel` is the paper's robot
(calf, thigh, torso, arm; Table I) as a ``PlanarChain``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import integer, positive, real_array, vector
from posture_gym.kernels import dynamics as kd
from posture_gym.kernels import integrators as ki
from posture_gym.kernels import kernel_array, threads
from posture_gym.kernels.first_use import FirstUse

Array = NDArray[np.float64]

UPRIGHT_STATE = np.array([np.pi / 2, 0.0, 0.0, np.pi, 0.0, 0.0, 0.0, 0.0])
"""The paper's target state ``x*``: standing straight with the arm hanging, at rest."""

DEFAULT_JOINT_RANGES_DEG = np.array(
    [[45.0, 135.0], [-5.0, 140.0], [-110.0, 30.0], [180.0 - 85.0, 180.0 + 140.0]]
)
"""The four-link robot's joint ranges in degrees, as ``[low, high]`` of ``q`` (ankle:
within 45 degrees of upright; knee -5..140 with flexion positive; hip flexion 110 and
extension 30, flexion negative in this convention; shoulder -85..140 around the
hanging arm). The paper's column is garbled; these are the reading of docs/specification.md and
only flag falls."""

ANKLE_RANGE_DEG = 45.0
OTHER_RANGE_DEG = 150.0
"""Default joint ranges of a generic chain: the first joint within 45 degrees of
upright, every other joint within 150 degrees of its upright angle."""

PHYSICAL_RANGES = {
    "masses": (1e-3, 1e6, "kg"),
    "lengths": (1e-3, 1e3, "m"),
    "gravity": (1e-3, 1e3, "m/s^2"),
    "torque_limits": (1e-6, 1e7, "N*m"),
}
"""The ranges a chain's parameters must lie in: wide enough for any robot or toy (a gram to
a thousand tonnes, a millimetre to a kilometre, a thousandth of g to a hundred g), narrow
enough that the dynamics stay finite in double precision (a chain of 1e-300 kg, or of
gravity 1e308, gives NaN states and rewards)."""


def _physical(name: str, values: Array) -> Array:
    """``values`` if each lies in :data:`PHYSICAL_RANGES`' range for ``name``, else a
    ``ValueError`` saying the range."""
    low, high, unit = PHYSICAL_RANGES[name]
    if np.any(values < low) or np.any(values > high):
        shown = values.tolist() if np.ndim(values) else float(values)
        raise ValueError(f"{name} must lie in [{low:g}, {high:g}] {unit} (a physical robot), got {shown}")
    return values


KINEMATICS = FirstUse(kd.kinematics_batch, "env")
"""The kinematics kernel, interpreted on an empty cache while it compiles in the background
(:mod:`posture_gym.kernels.first_use`), as the single env's other kernels."""
MASS_MATRIX = FirstUse(kd.mass_matrix_batch, "env")
IMPULSE = FirstUse(kd.impulse_batch, "env")

MAX_SUBSTEPS = 1000
"""The most RK4 steps in one control step (each env step and rollout step costs this many
dynamics evaluations; more is minutes inside compiled code, where Ctrl-C cannot stop it)."""
MAX_DT = 10.0
"""The longest control step, in seconds."""


def check_step(dt: Any, substeps: Any = 1) -> tuple[float, int]:
    """A control step ``dt`` (s, in ``(0, MAX_DT]``) and its RK4 ``substeps`` (an integer
    in ``[1, MAX_SUBSTEPS]``), checked; ``ValueError`` naming the bad one."""
    return (
        positive("dt", dt, maximum=MAX_DT),
        integer("substeps", substeps, minimum=1, maximum=MAX_SUBSTEPS),
    )


_SERIALISED = (
    "masses",
    "lengths",
    "com_fractions",
    "torque_limits",
    "joint_ranges",
    "foot_heel",
    "foot_toe",
    "push_link",
    "gravity",
    "upright_q",
)


class PlanarChain:
    """A planar serial chain of ``n`` massless links with point masses, on a pinned ankle.

    Args:
        masses: the ``n`` point masses (kg), one per link from the ankle up; ``n``
            is their number.
        lengths: link lengths (m), a scalar or ``n`` values.
        com_fractions: where each mass sits along its link, from its proximal joint,
            in (0, 1]; default 1 (the distal end).
        torque_limits: symmetric torque bound per joint (N*m), scalar or ``n`` values.
        joint_ranges: ``(n, 2)`` array of ``[low, high]`` bounds of ``q`` (rad), used
            to flag falls; default: the first joint within 45 degrees of upright,
            the others within 150 degrees of their upright angle.
        foot_heel, foot_toe: foot extent behind and in front of the ankle (m).
        push_link: index of the link whose distal end the push acts on (0-based;
            default the last link).
        gravity: gravitational acceleration (m/s^2), > 0.
        upright_q: the target posture ``q*`` (rad); default every link straight up,
            ``[pi/2, 0, ..., 0]``.

    Every method vectorises over leading batch dimensions: ``q`` of shape ``(..., n)``
    gives ``(..., n, n)`` mass matrices, ``(..., n)`` accelerations and so on.

    Example:
        >>> chain = PlanarChain(masses=(20.0, 30.0, 10.0), lengths=(0.5, 0.8, 0.6))
        >>> chain.mass_matrix(chain.upright_q).shape
        (3, 3)
        >>> PlanarChain.from_dict(chain.to_dict()).n
        3
    """

    def __init__(
        self,
        masses: ArrayLike,
        lengths: ArrayLike,
        com_fractions: ArrayLike | None = None,
        *,
        torque_limits: ArrayLike = 500.0,
        joint_ranges: ArrayLike | None = None,
        foot_heel: float = 0.1,
        foot_toe: float = 0.2,
        push_link: int | None = None,
        gravity: float = 9.81,
        upright_q: ArrayLike | None = None,
    ) -> None:
        m = real_array("masses", masses)
        if m.ndim != 1 or m.size < 1:
            raise ValueError(f"masses must be a 1-d sequence of at least one mass, got shape {m.shape}")
        n = m.size
        self.masses = _physical("masses", vector("masses", m, n, positive=True))
        self.lengths = _physical("lengths", vector("lengths", lengths, n, positive=True))
        self.com_fractions = vector(
            "com_fractions", 1.0 if com_fractions is None else com_fractions, n, positive=True
        )
        if np.any(self.com_fractions > 1):
            raise ValueError(f"com_fractions must lie in (0, 1], got {self.com_fractions.tolist()}")
        garr = real_array("gravity", gravity)
        if garr.ndim != 0:
            raise ValueError(f"gravity must be a number, got {gravity!r}")
        g = float(garr)
        if not (math.isfinite(g) and g > 0):
            raise ValueError(f"gravity must be finite and > 0 (a balance task needs weight), got {gravity}")
        self.gravity = float(_physical("gravity", np.float64(g)))
        self.torque_limits = _physical(
            "torque_limits", vector("torque_limits", torque_limits, n, positive=True)
        )
        self.upright_q = vector(
            "upright_q", np.r_[np.pi / 2, np.zeros(n - 1)] if upright_q is None else upright_q, n
        )
        if joint_ranges is None:
            half = np.deg2rad(np.r_[ANKLE_RANGE_DEG, np.full(n - 1, OTHER_RANGE_DEG)])
            ranges = np.stack([self.upright_q - half, self.upright_q + half], axis=-1)
        else:
            ranges = real_array("joint_ranges", joint_ranges)
        if ranges.shape != (n, 2) or not np.all(np.isfinite(ranges)):
            raise ValueError(f"joint_ranges must be a finite ({n}, 2) array, got shape {ranges.shape}")
        if np.any(ranges[:, 0] >= ranges[:, 1]):
            raise ValueError(f"joint_ranges need low < high per joint, got {ranges.tolist()}")
        if not np.all((ranges[:, 0] <= self.upright_q) & (self.upright_q <= ranges[:, 1])):
            raise ValueError(
                f"upright_q {self.upright_q.tolist()} must lie inside joint_ranges {ranges.tolist()}: "
                "a robot whose target posture is out of range falls at once"
            )
        self.joint_ranges = ranges
        self.foot_heel = positive("foot_heel", foot_heel, allow_zero=True)
        self.foot_toe = positive("foot_toe", foot_toe, allow_zero=True)
        if self.foot_heel + self.foot_toe <= 0:
            raise ValueError("the foot must have a positive length (foot_heel + foot_toe > 0)")
        link = n - 1 if push_link is None else push_link
        self.push_link = integer("push_link", link, minimum=0, maximum=n - 1)
        self.data = kd.chain_data(self.masses, self.lengths, self.com_fractions, self.push_link, g)
        for arr in (
            self.masses,
            self.lengths,
            self.com_fractions,
            self.torque_limits,
            self.upright_q,
            ranges,
        ):
            arr.setflags(write=False)  # the compiled constants were built from them
        self._frozen = True
        upright_mass = self.mass_matrix(self.upright_q)
        if not np.all(np.isfinite(upright_mass)) or np.linalg.cond(upright_mass) > 1e14:
            raise ValueError(
                "the chain's mass matrix is not finite or numerically singular; masses, lengths "
                f"and com_fractions are out of a usable range: {self.to_dict()}"
            )

    def __setattr__(self, name: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(
                f"a {type(self).__name__} is immutable (its compiled constants are built once); "
                f"make a new one, e.g. PlanarChain.from_dict({{**chain.to_dict(), {name!r}: ...}})"
            )
        super().__setattr__(name, value)

    # ------------------------------------------------------------------ basics
    @property
    def n(self) -> int:
        """Number of links (and joints, and torques)."""
        return int(self.masses.size)

    @property
    def state_dim(self) -> int:
        """Size of the state ``[q, dq]``: ``2n``."""
        return 2 * self.n

    @property
    def upright_state(self) -> Array:
        """The target state ``[q*, 0]`` (a fresh copy)."""
        return np.concatenate([self.upright_q, np.zeros(self.n)])

    @property
    def total_mass(self) -> float:
        return self.data.total_mass

    @property
    def torque_limit(self) -> Array:
        """Alias of :attr:`torque_limits` (the four-link model's original name)."""
        return self.torque_limits

    def to_dict(self) -> dict[str, Any]:
        """The chain's parameters as plain JSON-able Python values; see :meth:`from_dict`."""
        out: dict[str, Any] = {"class": type(self).__name__}
        for key in _SERIALISED:
            value = getattr(self, key)
            out[key] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PlanarChain:
        """Rebuild a chain from :meth:`to_dict`; unknown or missing keys raise ``ValueError``."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a chain record must be a dict, got {type(data).__name__}")
        kind = data.get("class", "PlanarChain")
        if kind not in ("PlanarChain", "FourLinkModel"):
            raise ValueError(f"unknown robot class {kind!r}; expected 'PlanarChain' or 'FourLinkModel'")
        params = {k: v for k, v in data.items() if k != "class"}
        unknown = set(params) - set(_SERIALISED)
        if unknown:
            raise ValueError(f"unknown robot parameter(s) {sorted(unknown)}; expected {list(_SERIALISED)}")
        missing = {"masses", "lengths"} - set(params)
        if missing:
            raise ValueError(f"robot record lacks {sorted(missing)}")
        try:
            return (PlanarChain if kind == "PlanarChain" else FourLinkModel)(**params)
        except TypeError as exc:  # e.g. a dict where a number belongs
            raise ValueError(f"bad robot parameters: {exc}") from None

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if k != "class")
        return f"{type(self).__name__}({params})"

    # ------------------------------------------------------------- batch plumbing
    def _rows(self, name: str, value: ArrayLike, size: int | None = None) -> Array:
        size = self.n if size is None else size
        arr = np.asarray(value, dtype=np.float64)
        if arr.ndim == 0 or arr.shape[-1] != size:
            raise ValueError(f"{name} must have shape (..., {size}), got {arr.shape}")
        return arr

    def _batch(self, *named: tuple[str, ArrayLike | None, int]) -> tuple[tuple[int, ...], list[Array]]:
        """Validate ``(name, value, size)`` triples, broadcast their leading dimensions and
        flatten each to a contiguous ``(B, size)`` array (None: zeros)."""
        arrays = [None if v is None else self._rows(name, v, size) for name, v, size in named]
        lead = np.broadcast_shapes(*(a.shape[:-1] for a in arrays if a is not None))
        B = math.prod(lead)
        out = []
        for a, (_, _, size) in zip(arrays, named, strict=True):
            if a is None:
                out.append(np.zeros((B, size)))
            else:
                out.append(kernel_array(np.broadcast_to(a, (*lead, size)).reshape(B, size)))
        return lead, out

    # -------------------------------------------------------------- kinematics
    def _kinematics(self, q: ArrayLike) -> tuple[tuple[int, ...], tuple[Array, ...]]:
        lead, (Q,) = self._batch(("q", q, self.n))
        n, B = self.n, len(Q)
        out = (np.empty((B, n + 1, 2)), np.empty((B, n, 2)), np.empty((B, 2)), np.empty((B, 2)))
        jac = np.empty((B, 2, n))
        KINEMATICS(self.data, Q, *out, jac)
        return lead, (*out, jac)

    def joint_positions(self, q: ArrayLike) -> Array:
        """The ankle, every joint and the tip of the last link; ``(..., n + 1, 2)``."""
        lead, k = self._kinematics(q)
        return k[0].reshape(*lead, self.n + 1, 2)

    def mass_positions(self, q: ArrayLike) -> Array:
        """Positions of the point masses; ``(..., n, 2)``."""
        lead, k = self._kinematics(q)
        return k[1].reshape(*lead, self.n, 2)

    def com(self, q: ArrayLike) -> Array:
        """Whole-body centre of mass; ``(..., 2)``."""
        lead, k = self._kinematics(q)
        return k[2].reshape(*lead, 2)

    center_of_mass = com

    def push_point(self, q: ArrayLike) -> Array:
        """Where the push acts (the distal end of link ``push_link``); ``(..., 2)``."""
        lead, k = self._kinematics(q)
        return k[3].reshape(*lead, 2)

    def push_jacobian(self, q: ArrayLike) -> Array:
        """``d(push point) / d q``; ``(..., 2, n)``. Links past ``push_link`` do not move it."""
        lead, k = self._kinematics(q)
        return k[4].reshape(*lead, 2, self.n)

    # ---------------------------------------------------------------- dynamics
    def mass_matrix(self, q: ArrayLike) -> Array:
        """Joint-space mass matrix ``M(q)``; ``(..., n, n)``, symmetric positive definite."""
        lead, (Q,) = self._batch(("q", q, self.n))
        out = np.empty((len(Q), self.n, self.n))
        MASS_MATRIX(self.data, Q, out)
        return out.reshape(*lead, self.n, self.n)

    def bias(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """Coriolis, centrifugal and gravity torques so that ``M ddq + bias = tau + J' F``."""
        lead, (Q, DQ) = self._batch(("q", q, self.n), ("dq", dq, self.n))
        out = np.empty_like(Q)
        kd.bias_batch(self.data, Q, DQ, out)
        return out.reshape(*lead, self.n)

    def gravity_torque(self, q: ArrayLike) -> Array:
        """The torque that holds posture ``q`` still: ``G(q)``; ``(..., n)``."""
        q = self._rows("q", q)
        return self.bias(q, np.zeros_like(q))

    def forward_dynamics(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, external_force: ArrayLike | None = None
    ) -> Array:
        """Joint accelerations ``ddq = M^-1 (tau + J' F - bias)``; ``(..., n)``.

        ``external_force`` is an optional ``(..., 2)`` force (N) at the push point.
        """
        return self._forward(q, dq, tau, external_force)[0]

    def _forward(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, external_force: ArrayLike | None
    ) -> tuple[Array, Array]:
        """Accelerations of torques ``tau``, and the vertical ground reaction."""
        return self._dynamics(kd.forward_dynamics_batch, q, dq, ("tau", tau), external_force)

    def _dynamics(
        self, kernel: Any, q: ArrayLike, dq: ArrayLike, given: tuple[str, ArrayLike], external_force: Any
    ) -> tuple[Array, Array]:
        """Forward or inverse dynamics (``kernel``) of the ``given`` torques or accelerations:
        the other of the two ``(..., n)``, and the vertical ground reaction ``(...)``."""
        n = self.n
        lead, (Q, DQ, G, F) = self._batch(
            ("q", q, n), ("dq", dq, n), (*given, n), ("external_force", external_force, 2)
        )
        out, ry = np.empty_like(Q), np.empty(len(Q))
        kernel(self.data, Q, DQ, G, F, out, ry)
        return out.reshape(*lead, n), ry.reshape(lead)

    def forward_dynamics_derivatives(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, external_force: ArrayLike | None = None
    ) -> tuple[Array, Array, Array, Array]:
        """Exact first derivatives of :meth:`forward_dynamics`.

        Returns:
            ``(ddq, d ddq/dq, d ddq/d dq, d ddq/d tau)`` of shapes ``(..., n)`` and
            ``(..., n, n)`` three times (row: output joint, column: input).
        """
        n = self.n
        lead, (Q, DQ, TAU, F) = self._batch(
            ("q", q, n), ("dq", dq, n), ("tau", tau, n), ("external_force", external_force, 2)
        )
        B = len(Q)
        ddq, d_q, d_dq, d_tau = (
            np.empty((B, n)),
            np.empty((B, n, n)),
            np.empty((B, n, n)),
            np.empty((B, n, n)),
        )
        kd.derivatives_batch(self.data, Q, DQ, TAU, F, ddq, d_q, d_dq, d_tau)
        return (
            ddq.reshape(*lead, n),
            d_q.reshape(*lead, n, n),
            d_dq.reshape(*lead, n, n),
            d_tau.reshape(*lead, n, n),
        )

    def inverse_dynamics(
        self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike, external_force: ArrayLike | None = None
    ) -> Array:
        """The torques ``tau = M ddq + bias - J' F`` that produce ``ddq``; ``(..., n)``."""
        return self._inverse(q, dq, ddq, external_force)[0]

    def _inverse(
        self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike, external_force: ArrayLike | None
    ) -> tuple[Array, Array]:
        """Torques of accelerations ``ddq``, and the vertical ground reaction."""
        return self._dynamics(kd.inverse_dynamics_batch, q, dq, ("ddq", ddq), external_force)

    def apply_impulse(self, q: ArrayLike, dq: ArrayLike, impulse: ArrayLike) -> Array:
        """Velocity jump of an instantaneous impulse ``p`` (N*s, ``(..., 2)``) at the push point.

        ``dq+ = dq- + M^-1 J' p``: the generalised momentum ``M dq`` changes by
        ``J' p``, so the components of links beyond the push point (their angular
        momentum about it) are conserved.
        """
        lead, (Q, DQ, P) = self._batch(("q", q, self.n), ("dq", dq, self.n), ("impulse", impulse, 2))
        out = np.empty_like(DQ)
        IMPULSE(self.data, Q, DQ, P, out)
        return out.reshape(*lead, self.n)

    def zmp(
        self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike, external_force: ArrayLike | None = None
    ) -> Array:
        """Zero-moment point on the ground (x, m) for the motion ``(q, dq, ddq)``; ``(...)``.

        The moment balance of the massless foot about the ankle gives
        ``x_zmp = tau_1 / R_y``: the ankle torque over the ground's vertical reaction
        (``R_y`` includes the push's vertical component). It must lie in
        ``[-foot_heel, foot_toe]`` for the foot not to tip.
        """
        tau, ry = self._inverse(q, dq, ddq, external_force)
        return tau[..., 0] / ry

    def torque_zmp(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, external_force: ArrayLike | None = None
    ) -> Array:
        """The zero-moment point (x, m) while torques ``tau`` act at ``(q, dq)``; ``(...)``.

        :meth:`zmp` for the motion that ``tau`` causes, ``tau_1 / R_y``, from one forward
        dynamics pass (its vertical reaction) instead of accelerations and then inverse
        dynamics.
        """
        tau_arr = self._rows("tau", tau)
        _, ry = self._forward(q, dq, tau_arr, external_force)
        return tau_arr[..., 0] / ry

    def ground_reaction(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, external_force: ArrayLike | None = None
    ) -> Array:
        """The ground's force ``(R_x, R_y)`` (N) on the chain through the foot while torques
        ``tau`` act at ``(q, dq)``; ``(..., 2)``.

        Newton for the whole chain: ``sum_i m_i a_i = R + F + m g``, with the point masses'
        accelerations from one forward-dynamics pass. ``R_y`` is :meth:`torque_zmp`'s
        vertical reaction; ``|R_x| <= mu R_y`` keeps the foot from sliding.
        """
        n = self.n
        lead, (Q, DQ, TAU, F) = self._batch(
            ("q", q, n), ("dq", dq, n), ("tau", tau, n), ("external_force", external_force, 2)
        )
        out = np.empty((len(Q), 2))
        threads.over_rows(kd.ground_reaction_range, len(Q), (self.data, Q, DQ, TAU, F, out), 4096)
        return out.reshape(*lead, 2)

    def ground_reaction_derivatives(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike
    ) -> tuple[Array, Array, Array, Array]:
        """:meth:`ground_reaction` (no external force) and its exact Jacobians.

        Returns ``(R, dR/dq, dR/d dq, dR/d tau)`` of shapes ``(..., 2)`` and ``(..., 2, n)``
        three times (rows ``R_x, R_y``), from :meth:`forward_dynamics_derivatives`:
        ``R = [-sum_j b_j (sin phi_j phi_j'' + cos phi_j phi_j'^2),
        m g + sum_j b_j (cos phi_j phi_j'' - sin phi_j phi_j'^2)]`` with the absolute angles
        ``phi = cumsum(q)``.
        """
        ddq, a_q, a_dq, a_tau = self.forward_dynamics_derivatives(q, dq, tau)
        q_arr, dq_arr = self._rows("q", q), self._rows("dq", dq)
        b = self.data.moments
        phi, w, acc = (np.cumsum(a, axis=-1) for a in (q_arr, dq_arr, ddq))
        sin, cos = np.sin(phi), np.cos(phi)
        rx = -((sin * acc + cos * w**2) @ b)
        ry = self.total_mass * self.gravity + (cos * acc - sin * w**2) @ b

        # d phi_j / d q_i = 1 for i <= j: a suffix sum over j
        def suffix(a: Array) -> Array:
            return np.flip(np.cumsum(np.flip(a, -1), -1), -1)

        acc_q, acc_dq, acc_tau = (np.cumsum(a, axis=-2) for a in (a_q, a_dq, a_tau))  # phi'' rows
        # R_x
        drx_q = -suffix(b * (cos * acc - sin * w**2)) - np.einsum("...j,...ji->...i", b * sin, acc_q)
        drx_dq = -np.einsum("...j,...ji->...i", b * sin, acc_dq) - suffix(2 * b * cos * w)
        drx_tau = -np.einsum("...j,...ji->...i", b * sin, acc_tau)
        # R_y
        dry_q = suffix(b * (-sin * acc - cos * w**2)) + np.einsum("...j,...ji->...i", b * cos, acc_q)
        dry_dq = np.einsum("...j,...ji->...i", b * cos, acc_dq) - suffix(2 * b * sin * w)
        dry_tau = np.einsum("...j,...ji->...i", b * cos, acc_tau)
        return (
            np.stack([rx, ry], axis=-1),
            np.stack([drx_q, dry_q], axis=-2),
            np.stack([drx_dq, dry_dq], axis=-2),
            np.stack([drx_tau, dry_tau], axis=-2),
        )

    def energy(self, q: ArrayLike, dq: ArrayLike) -> Array:
        """Kinetic plus potential energy (J, ankle height 0); ``(...)``."""
        lead, (Q, DQ) = self._batch(("q", q, self.n), ("dq", dq, self.n))
        out = np.empty(len(Q))
        kd.energy_batch(self.data, Q, DQ, out)
        return out.reshape(lead)

    def joints_in_range(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Whether every joint is inside :attr:`joint_ranges`; ``(...)``."""
        q = self._rows("q", q)
        lo, hi = self.joint_ranges[:, 0], self.joint_ranges[:, 1]
        return np.all((q >= lo) & (q <= hi), axis=-1)

    # ------------------------------------------------------------- integration
    def rk4_step(
        self,
        x: ArrayLike,
        tau: ArrayLike,
        dt: float,
        substeps: int = 1,
        external_force: ArrayLike | None = None,
    ) -> Array:
        """Integrate ``(..., 2n)`` states over ``dt`` with ``substeps`` RK4 steps.

        ``tau`` and ``external_force`` (``(..., 2)`` at the push point) are held constant.
        """
        n = self.n
        dt, substeps = check_step(dt, substeps)
        lead, (X, U, F) = self._batch(("x", x, 2 * n), ("tau", tau, n), ("external_force", external_force, 2))
        out, ry = np.empty_like(X), np.empty(len(X))
        threads.over_rows(
            ki.rk4_range,
            len(X),
            (self.data, X, U, F, dt / substeps, substeps, out, ry),
            ki.PARALLEL_MIN_BATCH,
        )
        return out.reshape(*lead, 2 * n)

    def euler_step(
        self, x: ArrayLike, tau: ArrayLike, dt: float, external_force: ArrayLike | None = None
    ) -> Array:
        """One semi-implicit Euler step: ``v+ = v + dt a``, ``q+ = q + dt v+``; ``(..., 2n)``."""
        n = self.n
        dt, _ = check_step(dt)
        lead, (X, U, F) = self._batch(("x", x, 2 * n), ("tau", tau, n), ("external_force", external_force, 2))
        out = np.empty_like(X)
        threads.over_rows(ki.euler_range, len(X), (self.data, X, U, F, dt, out), ki.PARALLEL_MIN_BATCH)
        return out.reshape(*lead, 2 * n)


class FourLinkModel(PlanarChain):
    """The paper's robot: calf, thigh, torso and arm (Table I), pushed at the shoulder.

    A :class:`PlanarChain` with four links whose defaults are the paper's: the push at the
    top of the torso (``push_link=2``), the arm hanging in the target posture
    (``upright_q = [pi/2, 0, 0, pi]``) and the joint ranges of
    :data:`DEFAULT_JOINT_RANGES_DEG`; any of them can be changed.

    Args:
        masses: point masses of calf, thigh, torso and arm (kg). Table I: 17.5, 17.5,
            26.25, 8.75.
        lengths: link lengths (m). Table I: 0.5, 0.5, 1.0, 1.0.
        com_fractions: where each mass sits along its link (1 = distal end, the
            default reading of the paper; 0.5 = mid-link).
        gravity: gravitational acceleration (m/s^2), > 0.
        torque_limits: symmetric torque bound per joint (N*m), scalar or 4 values
            (``torque_limit`` is accepted as its original name).
        joint_ranges: ``(4, 2)`` bounds of ``q`` (rad); default
            :data:`DEFAULT_JOINT_RANGES_DEG`.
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
        *,
        gravity: float = 9.81,
        torque_limits: ArrayLike | None = None,
        joint_ranges: ArrayLike | None = None,
        foot_heel: float = 0.1,
        foot_toe: float = 0.2,
        push_link: int = 2,
        upright_q: ArrayLike | None = None,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        if torque_limits is not None and torque_limit is not None:
            raise ValueError("pass torque_limits or its alias torque_limit, not both")
        limits = torque_limits if torque_limits is not None else torque_limit
        for name, value in (("masses", masses), ("lengths", lengths), ("com_fractions", com_fractions)):
            shape = np.shape(value)
            if shape not in ((), (4,)):
                raise ValueError(f"{name} must be a scalar or have 4 entries, got shape {shape}")
        super().__init__(
            masses=np.broadcast_to(real_array("masses", masses), (4,)),
            lengths=lengths,
            com_fractions=com_fractions,
            torque_limits=500.0 if limits is None else limits,
            joint_ranges=np.deg2rad(DEFAULT_JOINT_RANGES_DEG) if joint_ranges is None else joint_ranges,
            foot_heel=foot_heel,
            foot_toe=foot_toe,
            push_link=push_link,
            gravity=gravity,
            upright_q=UPRIGHT_STATE[:4] if upright_q is None else upright_q,
        )

    def shoulder_jacobian(self, q: ArrayLike) -> Array:
        """``d(shoulder x, y) / d q``; ``(..., 2, 4)``: the push point's Jacobian."""
        return self.push_jacobian(q)
