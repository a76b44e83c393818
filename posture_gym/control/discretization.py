"""Discrete-time dynamics of a planar chain with exact Jacobians, for the ILQR.

Each class turns :class:`~posture_gym.model.PlanarChain`'s continuous dynamics into
``x+ = f(x, u)`` and offers what :class:`posture_gym.control.ilqr.ILQR` needs and nothing
pendulum-specific: ``state_dim``, ``control_dim``, ``target``, ``control_limits``,
``step(x, u)`` and ``linearize(x, u) -> (A, B)``, all batched over leading
dimensions. Both are thin fronts on the compiled kernels of
:mod:`posture_gym.kernels.integrators`, the same ones the env integrates with.

* :class:`SemiImplicitEuler`: ``v+ = v + dt a(q, v, u)``, ``q+ = q + dt v+``
  (crocoddyl's Euler scheme; one dynamics evaluation per step).
* :class:`RK4`: classic Runge-Kutta with the torque held over the step (the env's
  integrator), Jacobians by the chain rule through the four stages.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

from posture_gym._checks import choice, positive
from posture_gym.control.candidates import Candidates
from posture_gym.kernels import ilqr_blocks, kernel_array, threads
from posture_gym.kernels import integrators as ki
from posture_gym.kernels.dynamics import ChainData
from posture_gym.model import PlanarChain

Array = NDArray[np.float64]


class ModelDynamics:
    """Base: the chain, the time step, the target (upright) and the torque box."""

    _scheme = -1

    def __init__(self, model: PlanarChain, dt: float) -> None:
        self.model, self.dt = model, positive("dt", dt)
        self.state_dim, self.control_dim = model.state_dim, model.n
        self.target = model.upright_state
        self.control_limits = (-model.torque_limits.copy(), model.torque_limits.copy())

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dt={self.dt})"

    accepts_force = True
    """Its :meth:`step`, :meth:`linearize` and :meth:`feedback_rollout` take an external
    force at the push point (what :meth:`ILQR.solve`'s ``external_force`` needs)."""

    splits_by_problem = True
    """Each problem's row of a batch is computed bit for bit as alone, by compiled kernels
    that keep no state: an :class:`~posture_gym.control.ilqr.ILQR` may solve a batch as
    independent shares in threads at once (dynamics without it are never split)."""

    def _flat(
        self, x: Array, u: Array, external_force: Array | None = None
    ) -> tuple[tuple[int, ...], Array, Array, Array]:
        lead, (X, U, F) = self.model._batch(
            ("x", x, self.state_dim), ("u", u, self.control_dim), ("external_force", external_force, 2)
        )
        return lead, X, U, F

    def step(self, x: Array, u: Array, external_force: Array | None = None) -> Array:
        """``x+`` for states ``(..., 2n)`` and controls ``(..., n)``, under the horizontal and
        vertical ``external_force`` ``(..., 2)`` (N) at the chain's push point held over the step
        (default none)."""
        lead, X, U, F = self._flat(x, u, external_force)
        out = np.empty_like(X)
        self._step(X, U, F, out)
        return out.reshape(*lead, self.state_dim)

    def linearize(self, x: Array, u: Array, external_force: Array | None = None) -> tuple[Array, Array]:
        """``A = dx+/dx`` ``(..., 2n, 2n)`` and ``B = dx+/du`` ``(..., 2n, n)`` (under
        ``external_force`` as in :meth:`step`)."""
        d, m = self.state_dim, self.control_dim
        pushed = () if external_force is None else np.shape(external_force)[:-1]
        lead = np.broadcast_shapes(np.shape(x)[:-1], np.shape(u)[:-1], pushed)
        A, B = np.empty((*lead, d, d)), np.empty((*lead, d, m))
        self.linearize_into(x, u, A, B, external_force)
        return A, B

    def linearize_into(
        self, x: Array, u: Array, A: Array, B: Array, external_force: Array | None = None
    ) -> None:
        """:meth:`linearize` into C-contiguous ``A`` ``(..., 2n, 2n)`` and ``B`` ``(..., 2n, n)``
        (an ILQR keeps them between iterations: fresh memory costs its zeroing by the system)."""
        lead, X, U, F = self._flat(x, u, external_force)
        d, m = self.state_dim, self.control_dim
        for name, a in (("A", A), ("B", B)):
            if not (isinstance(a, np.ndarray) and a.dtype == np.float64):
                raise ValueError(
                    f"{name} must be a float64 array, got {getattr(a, 'dtype', type(a).__name__)}"
                )
            if not (a.flags.c_contiguous and a.flags.writeable):
                raise ValueError(f"{name} must be C-contiguous and writable")
        if A.shape != (*lead, d, d) or B.shape != (*lead, d, m):
            raise ValueError(
                f"A and B must have shapes {(*lead, d, d)} and {(*lead, d, m)}, got {A.shape}, {B.shape}"
            )
        self._linearize(X, U, F, A.reshape(len(X), d, d), B.reshape(len(X), d, m))

    def _linearize(self, X: Array, U: Array, F: Array, A: Array, B: Array) -> None:
        raise NotImplementedError

    def feedback_rollout(self, c: Candidates, lb: Array, ub: Array) -> tuple[Array, Array]:
        """The ILQR's closed-loop candidate rollouts, compiled (see
        :func:`posture_gym.kernels.integrators.feedback_rollout_serial`), their controls
        clipped to ``[lb, ub]``, each under its problem's ``c.external_force``: states (C, N+1, n) and
        controls (C, N, m). In blocks of candidates laid out for SIMD lanes
        (:mod:`posture_gym.kernels.ilqr_blocks`), over threads from 16 candidates."""
        C, N = len(c.src), c.U.shape[1]
        Xn, Un = np.empty((C, N + 1, self.state_dim)), np.empty((C, N, self.control_dim))
        force = np.zeros((len(c.x0), 2)) if c.external_force is None else c.external_force
        args = (
            self.model.data, self._scheme, self.dt, kernel_array(c.x0, dtype=np.float64),
            kernel_array(np.broadcast_to(force, (len(c.x0), 2)), dtype=np.float64),
            *(kernel_array(a, dtype=np.float64) for a in (c.X, c.U, c.K, c.kff, c.alpha)),
            kernel_array(c.src, dtype=np.intp),
            np.zeros((0, 1, 1)) if c.gaps is None else kernel_array(c.gaps),
            kernel_array(lb, dtype=np.float64), kernel_array(ub, dtype=np.float64),
            Xn, Un,
        )  # fmt: skip
        with np.errstate(all="ignore"):
            threads.over_rows(ilqr_blocks.feedback_rollout_range, C, args, 16)
        return Xn, Un

    def _step(self, X: Array, U: Array, F: Array, out: Array) -> None:
        raise NotImplementedError


class SemiImplicitEuler(ModelDynamics):
    """``v+ = v + dt a``, ``q+ = q + dt v+`` (symplectic Euler)."""

    _scheme = ki.EULER

    def backward_linearization(self) -> tuple[ChainData, float] | None:
        """The chain's kernel data and ``dt``: from them the ILQR's compiled backward pass
        computes each step's ``A`` and ``B`` itself, bit for bit :meth:`linearize`'s,
        without writing them out (:func:`posture_gym.kernels.riccati.backward`'s ``euler``).

        None where the linearisation is not this class's own: a subclass's override, or a
        patch or spy on the instance or the class of ``linearize``, ``linearize_into`` or
        ``_linearize`` (each is then called, and the backward pass reads its ``A``, ``B``)."""
        for name, own in _EULER_LINEARIZATION.items():
            if getattr(getattr(self, name, None), "__func__", None) is not own:
                return None
        return self.model.data, self.dt

    def _linearize(self, X: Array, U: Array, F: Array, A: Array, B: Array) -> None:
        """In blocks of rows laid out for SIMD lanes (:mod:`posture_gym.kernels.ilqr_blocks`),
        over threads from a few thousand rows."""
        args = (self.model.data, X, U, F, self.dt, A, B)
        threads.over_rows(ilqr_blocks.euler_jacobians_range, len(X), args, 16 * ki.PARALLEL_MIN_BATCH)

    def _step(self, X: Array, U: Array, F: Array, out: Array) -> None:
        threads.over_rows(
            ki.euler_range, len(X), (self.model.data, X, U, F, self.dt, out), 16 * ki.PARALLEL_MIN_BATCH
        )


class RK4(ModelDynamics):
    """Classic fourth-order Runge-Kutta over ``dt`` with the control held constant."""

    _scheme = ki.RK4

    def _linearize(self, X: Array, U: Array, F: Array, A: Array, B: Array) -> None:
        args = (self.model.data, X, U, F, self.dt, A, B)
        threads.over_rows(ki.rk4_jacobians_range, len(X), args, 16 * ki.PARALLEL_MIN_BATCH)

    def _step(self, X: Array, U: Array, F: Array, out: Array) -> None:
        ry = np.empty(len(X))
        args = (self.model.data, X, U, F, self.dt, 1, out, ry)
        threads.over_rows(ki.rk4_range, len(X), args, ki.PARALLEL_MIN_BATCH)


SCHEMES = {"euler": SemiImplicitEuler, "semi-implicit-euler": SemiImplicitEuler, "rk4": RK4}


def discretize(model: PlanarChain, dt: float, scheme: str = "euler") -> ModelDynamics:
    """The chain's discrete dynamics under ``scheme`` (``"euler"`` or ``"rk4"``)."""
    return SCHEMES[choice("scheme", scheme, sorted(SCHEMES))](model, dt)


def discretise(model: PlanarChain, dt: float, scheme: str = "euler") -> ModelDynamics:
    """Deprecated spelling of :func:`discretize` (removed in the next release)."""
    warnings.warn(
        "discretise is deprecated; use posture_gym.control.discretize", DeprecationWarning, stacklevel=2
    )
    return discretize(model, dt, scheme)


_EULER_LINEARIZATION = {
    "linearize": ModelDynamics.linearize,
    "linearize_into": ModelDynamics.linearize_into,
    "_linearize": SemiImplicitEuler._linearize,
}
"""The functions :meth:`SemiImplicitEuler.backward_linearization` stands in for, as defined:
any other found on an instance (an override, a patch) is called instead."""
