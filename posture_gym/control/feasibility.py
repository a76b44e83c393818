"""What a robot standing on a real foot can execute: contact and joint-range constraints.

The chain pins its ankle, so it accepts any ankle torque; a robot on a foot does not.
Its foot stays flat only while the zero-moment point stays on the foot and the
ground reaction inside the friction cone, and its joints have stops. For torques
``tau`` at a state ``x`` with ground reaction ``(R_x, R_y)``
(:meth:`~posture_gym.model.PlanarChain.ground_reaction`), each normalised by the
robot's weight ``m g`` so that they read in metres of ZMP (or fractions of the weight):

* toe:      ``(tau_1 - (toe - margin) R_y) / (m g) <= 0``
* heel:     ``(-tau_1 - (heel - margin) R_y) / (m g) <= 0``
* friction: ``(|R_x| - mu R_y) / (m g) <= 0``
* joints:   ``lo - q <= 0`` and ``q - hi <= 0`` (rad)

:class:`Feasibility` holds the margins; :class:`FeasibilityPenalty` is the ILQR cost
term ``weight / 2 * sum_k max(0, g(x_k, u_k))^2`` (Gauss-Newton, derivatives by central
differences at the steps where a constraint is active, so it costs nothing while the
motion is feasible); :func:`constraint_values` gives the measured ``G`` columns of a
replayed trajectory for :class:`posture_gym.tuning.problem.PostureProblem`.

The ZMP column is not the peak excursion of the ZMP, which does not predict whether
the foot tips (one step of a large torque barely moves a foot): it is the foot's
*tipping impulse*, the time integral of the ankle torque beyond what the foot can
hold, over the robot's weight (m s), compared with ``tip_impulse``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import flag, positive
from posture_gym.control.cost import CostDerivatives, CostTerm
from posture_gym.kernels import contact as kc
from posture_gym.kernels import kernel_array, threads
from posture_gym.model import PlanarChain

Array = NDArray[np.float64]

CONSTRAINTS = ("foot_tip", "foot_slide", "joint_range")
"""The ``G`` columns of a feasible problem, in order."""


@dataclass(frozen=True)
class Feasibility:
    """Margins of what a robot on a real foot can execute.

    Args:
        zmp_margin: how far inside the heel and toe the ZMP must stay (m).
        friction: the friction coefficient the ground reaction must respect (use
            less than the floor's: the twin's floor has 0.8).
        joint_ranges: keep the joints inside the chain's ranges.
        weight: the ILQR penalty's weight (per squared metre of ZMP violation, per
            squared fraction of the weight, per squared radian).
        tip_impulse, slide_impulse: the tipping (m s) and sliding (s) impulses (see
            :func:`contact_impulses`) that the measured constraints allow. The defaults
            were fitted to the twin's outcomes (``benchmarks/feasibility_agreement.py``).
    """

    zmp_margin: float = 0.02
    friction: float = 0.5
    joint_ranges: bool = True
    weight: float = 1e5
    tip_impulse: float = 7e-3
    slide_impulse: float = 1e-2

    def __post_init__(self) -> None:
        for name in ("zmp_margin", "weight", "tip_impulse", "slide_impulse"):
            positive(name, getattr(self, name), allow_zero=True)
        positive("friction", self.friction)
        flag("joint_ranges", self.joint_ranges)

    def check(self, model: PlanarChain) -> None:
        """The margin must leave some foot: ``zmp_margin < min(heel, toe)``."""
        if self.zmp_margin >= min(model.foot_heel, model.foot_toe):
            raise ValueError(
                f"zmp_margin {self.zmp_margin:g} m leaves no foot: it reaches {model.foot_heel:g} m back "
                f"and {model.foot_toe:g} m forward"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def parse(cls, value: Feasibility | dict[str, Any] | bool | None) -> Feasibility | None:
        """``None``/``False``: no constraints; ``True``: the defaults; a dict of fields."""
        if value is None or (isinstance(value, (bool, np.bool_)) and not value):
            return None
        if isinstance(value, (bool, np.bool_)):
            return cls()
        if isinstance(value, Feasibility):
            return value
        if isinstance(value, dict):
            names = set(cls.__dataclass_fields__)
            unknown = set(value) - names
            if unknown:
                raise ValueError(f"unknown feasibility option(s) {sorted(unknown)}; expected {sorted(names)}")
            return cls(**value)
        raise ValueError(f"feasibility must be a Feasibility, a dict, True or None, got {value!r}")


def contact_constraints(
    model: PlanarChain, feasibility: Feasibility, x: Array, u: Array, clip_lift: bool = False
) -> Array:
    """The toe, heel and friction constraints ``(..., 3)`` at states ``x`` under torques ``u``
    (one compiled pass per point, :mod:`posture_gym.kernels.contact`); ``clip_lift`` floors
    ``R_y`` at 0 (a foot pulled off the ground holds nothing), as the impulses measure it."""
    n = model.n
    x, u = np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64)
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    X = kernel_array(np.broadcast_to(x, (*lead, 2 * n)).reshape(-1, 2 * n))
    U = kernel_array(np.broadcast_to(u, (*lead, n)).reshape(-1, n))
    out = np.empty((len(X), 3))
    m = feasibility.zmp_margin
    args = (
        model.data, X, U, model.foot_toe - m, model.foot_heel - m, feasibility.friction,
        1.0 / (model.total_mass * model.gravity), bool(clip_lift), out,
    )  # fmt: skip
    with np.errstate(all="ignore"):
        threads.over_rows(kc.constraints_range, len(X), args, 4096)
    return out.reshape(*lead, 3)


def range_constraints(model: PlanarChain, x: Array) -> Array:
    """``lo - q`` and ``q - hi`` for every joint, ``(..., 2n)`` (rad)."""
    q = x[..., : model.n]
    return np.concatenate([model.joint_ranges[:, 0] - q, q - model.joint_ranges[:, 1]], axis=-1)


def _lindley_peak(excess: Array) -> Array:
    """Peak over time of ``s_k = max(0, s_{k-1} + excess_k)`` per row (the prefix sum minus
    its running minimum, floored at 0)."""
    total = np.cumsum(excess, axis=-1)
    walk = total - np.minimum(np.minimum.accumulate(total, axis=-1), 0.0)
    return walk.max(axis=-1, initial=0.0)


def contact_impulses(
    model: PlanarChain, x: Array, u: Array, dt: float, margin: float = 0.0, friction: float | None = None
) -> tuple[Array, Array]:
    """The foot's tipping and sliding impulses of trajectories ``x`` (P, T+1, 2n), ``u`` (P, T, n).

    Tipping: the ankle torque beyond what the foot holds (``tau_1`` outside
    ``[-(heel - margin) R_y, (toe - margin) R_y]``), over ``m g``, integrated over time
    (m s). Sliding: the horizontal reaction beyond the friction cone ``|R_x| - mu R_y``,
    over ``m g``, integrated (s). Each accumulates while the excess persists and is worked
    off by slack of the same size (a reflected walk); its peak is the measure, so one step
    of a large torque, which barely moves a foot, weighs as little as it does in physics.
    """
    f = Feasibility(zmp_margin=margin, friction=Feasibility.friction if friction is None else friction)
    g = contact_constraints(model, f, x[..., :-1, :], u, clip_lift=True)  # excess over m g
    g = np.where(np.isfinite(g), g, 1e6 / (model.total_mass * model.gravity)) * dt
    tip = np.maximum(_lindley_peak(g[..., 0]), _lindley_peak(g[..., 1]))
    return tip, _lindley_peak(g[..., 2])


def constraint_values(model: PlanarChain, feasibility: Feasibility, x: Array, u: Array, dt: float) -> Array:
    """The measured ``G`` (P, 3) of replayed trajectories ``x`` (P, T+1, 2n), ``u`` (P, T, n):
    the tipping impulse over ``tip_impulse``, the sliding impulse over ``slide_impulse``
    (both minus 1) and the joint-range excursion (rad); each ``<= 0`` when feasible (see
    :data:`CONSTRAINTS`)."""
    f = feasibility
    tip, slide = contact_impulses(model, x, u, dt, f.zmp_margin, f.friction)
    with np.errstate(all="ignore"):
        joints = range_constraints(model, x).max(axis=(-1, -2)) if f.joint_ranges else np.full(len(x), -1.0)
        G = np.column_stack(
            [tip / max(f.tip_impulse, 1e-12) - 1.0, slide / max(f.slide_impulse, 1e-12) - 1.0, joints]
        )
    return np.where(np.isfinite(G), G, 1e3)


class FeasibilityPenalty(CostTerm):
    """The ILQR cost term ``weight / 2 * sum_k max(0, g(x_k, u_k))^2`` over the contact
    constraints (running steps) and the joint ranges (every state).

    Gauss-Newton: ``l_x = w J_x' g+``, ``l_xx = w J_x' J_x`` (and for ``u``), with ``J`` by
    central differences, evaluated only where a constraint is violated.
    """

    splits_by_problem = True

    def __init__(self, model: PlanarChain, feasibility: Feasibility, step: float = 1e-6) -> None:
        feasibility.check(model)
        self.model, self.feasibility, self.step = model, feasibility, float(step)

    def dimensions(self) -> tuple[int, int]:
        return self.model.state_dim, self.model.n

    def _jacobians(self, x: Array, u: Array) -> Array:
        """Exact ``d g / d [x, u]`` (K, 2n + n, 3) of the contact constraints at K points, in
        numpy: the reference the compiled derivatives
        (:func:`posture_gym.kernels.contact.penalty_derivatives_range`) are tested against."""
        model, f = self.model, self.feasibility
        n = model.n
        with np.errstate(all="ignore"):
            R, R_q, R_dq, R_tau = model.ground_reaction_derivatives(x[:, :n], x[:, n:], u)
        dR = np.concatenate([R_q, R_dq, R_tau], axis=-1)  # (K, 2, 3n): rows R_x, R_y
        weight = model.total_mass * model.gravity
        toe = -(model.foot_toe - f.zmp_margin) * dR[:, 1]
        heel = -(model.foot_heel - f.zmp_margin) * dR[:, 1]
        toe[:, 2 * n] += 1.0
        heel[:, 2 * n] -= 1.0
        slide = np.sign(R[:, :1]) * dR[:, 0] - f.friction * dR[:, 1]
        J = np.stack([toe, heel, slide], axis=-1) / weight
        return np.where(np.isfinite(J), J, 0.0)

    def _running(self, X: Array, U: Array) -> Array:
        return contact_constraints(self.model, self.feasibility, X[:, :-1], U)

    def _ranges(self, X: Array) -> Array:
        if not self.feasibility.joint_ranges:
            return np.zeros((*X.shape[:-1], 0))
        return range_constraints(self.model, X)

    def _limits(self) -> Array:
        """The joint ranges the penalty keeps the joints in: (n, 2), or (0, 2) for none."""
        return self.model.joint_ranges if self.feasibility.joint_ranges else np.zeros((0, 2))

    def _checked(self, X: ArrayLike, U: ArrayLike) -> tuple[Array, Array]:
        """``X`` (B, N+1, 2n) and ``U`` (B, N, n) as the kernels read them (C-contiguous
        float64); a ``ValueError`` naming the shapes otherwise (the kernels check no bounds)."""
        X, U = kernel_array(X), kernel_array(U)
        n = self.model.n
        if (
            X.ndim != 3
            or U.ndim != 3
            or X.shape[2] != 2 * n
            or U.shape[2] != n
            or (X.shape[0] != U.shape[0] or X.shape[1] != U.shape[1] + 1)
        ):
            raise ValueError(
                f"the feasibility penalty takes states (B, N+1, {2 * n}) and torques (B, N, {n}), "
                f"got {X.shape} and {U.shape}"
            )
        return X, U

    def value(self, X: Array, U: Array, rows: NDArray[np.intp]) -> Array:
        """The penalty of each trajectory, compiled in one pass
        (:func:`~posture_gym.kernels.contact.penalty_values_range`): the same bits as
        :meth:`reference_value` on C-contiguous float64 trajectories (what the ILQR passes;
        numpy's sums follow the memory layout, so another layout may differ in the last bit),
        without its constraint arrays."""
        X, U = self._checked(X, U)
        m, f = self.model, self.feasibility
        out = np.empty(len(X))
        args = (
            m.data, X, U, m.foot_toe - f.zmp_margin, m.foot_heel - f.zmp_margin,
            f.friction, 1.0 / (m.total_mass * m.gravity), kernel_array(self._limits()), 0.5 * f.weight, out,
        )  # fmt: skip
        threads.over_rows(kc.penalty_values_range, len(X), args, 8)
        return out

    def reference_value(self, X: Array, U: Array) -> Array:
        """:meth:`value` in numpy, from the constraint arrays (what the tests hold it to)."""
        with np.errstate(all="ignore"):
            g = np.maximum(self._running(X, U), 0.0)
            r = np.maximum(self._ranges(X), 0.0)
            total = (g**2).sum(axis=(-1, -2)) + (r**2).sum(axis=(-1, -2))
        return 0.5 * self.feasibility.weight * np.where(np.isfinite(total), total, np.inf)

    def add_derivatives(self, X: Array, U: Array, rows: NDArray[np.intp], d: CostDerivatives) -> None:
        w = self.feasibility.weight
        if w == 0:
            return
        X, U = self._checked(X, U)
        with np.errstate(all="ignore"):
            g = self._running(X, U)
        m, f = self.model, self.feasibility
        args = (
            m.data, X, U, kernel_array(g), m.foot_toe - f.zmp_margin,
            m.foot_heel - f.zmp_margin, f.friction, 1.0 / (m.total_mass * m.gravity), w,
            d.lx, d.lu, d.lxx, d.luu, d.lux,
        )  # fmt: skip
        # compiled: the contact terms at the steps with a violated constraint, then the
        # joint ranges' (exact, linear in q) at every state
        threads.over_rows(kc.penalty_derivatives_range, len(X), args, 64)
        if f.joint_ranges:
            threads.over_rows(
                kc.range_penalty_derivatives_range, len(X), (X, self._limits(), w, d.lx, d.lxx), 64
            )
