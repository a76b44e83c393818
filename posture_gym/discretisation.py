"""Discrete-time dynamics of the four-link model with exact Jacobians, for the ILQR.

Each class turns :class:`FourLinkModel`'s continuous dynamics into ``x+ = f(x, u)``
and offers what :class:`posture_gym.ilqr.ILQR` needs and nothing pendulum-specific:
``state_dim``, ``control_dim``, ``target``, ``control_limits``, ``step(x, u)`` and
``linearize(x, u) -> (A, B)``, all batched over leading dimensions.

* :class:`SemiImplicitEuler`: ``v+ = v + dt a(q, v, u)``, ``q+ = q + dt v+``
  (crocoddyl's Euler scheme; one dynamics evaluation per step).
* :class:`RK4`: classic Runge-Kutta with the torque held over the step (the env's
  integrator), Jacobians by the chain rule through the four stages.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from posture_gym.model import FourLinkModel

Array = NDArray[np.float64]


class ModelDynamics:
    """Base: the model, the time step, the target (upright) and the torque box."""

    state_dim = 8
    control_dim = 4

    def __init__(self, model: FourLinkModel, dt: float) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
        self.model, self.dt = model, float(dt)
        self.target = model.upright_state
        self.control_limits = (-model.torque_limit.copy(), model.torque_limit.copy())

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dt={self.dt})"

    def _derivative(self, x: Array, u: Array) -> tuple[Array, Array, Array]:
        """``f = dx/dt`` with ``df/dx`` (..., 8, 8) and ``df/du`` (..., 8, 4)."""
        ddq, a_q, a_v, a_u = self.model.forward_dynamics_derivatives(x[..., :4], x[..., 4:], u)
        lead = x.shape[:-1]
        fx = np.zeros((*lead, 8, 8))
        fx[..., :4, 4:] = np.eye(4)
        fx[..., 4:, :4] = a_q
        fx[..., 4:, 4:] = a_v
        fu = np.zeros((*lead, 8, 4))
        fu[..., 4:, :] = a_u
        return np.concatenate([x[..., 4:], ddq], axis=-1), fx, fu


class SemiImplicitEuler(ModelDynamics):
    """``v+ = v + dt a``, ``q+ = q + dt v+`` (symplectic Euler)."""

    def step(self, x: Array, u: Array) -> Array:
        if x.shape[:-1] == (1,):  # one robot: the float fast path, no numpy call overhead
            v = x[0, 4:].tolist()
            acc = self.model._accelerations(x[0, :4].tolist(), v, u[0].tolist(), None, math)
            dt = self.dt
            vn = [v[i] + dt * acc[i] for i in range(4)]
            q = x[0, :4].tolist()
            return np.array([[q[i] + dt * vn[i] for i in range(4)] + vn])
        q, v = x[..., :4], x[..., 4:]
        vn = v + self.dt * self.model.forward_dynamics(q, v, u)
        return np.concatenate([q + self.dt * vn, vn], axis=-1)

    def linearize(self, x: Array, u: Array) -> tuple[Array, Array]:
        dt = self.dt
        _, a_q, a_v, a_u = self.model.forward_dynamics_derivatives(x[..., :4], x[..., 4:], u)
        lead = x.shape[:-1]
        A = np.empty((*lead, 8, 8))
        B = np.empty((*lead, 8, 4))
        # dv+/dx = dt [a_q, a_v] + [0, I];  dq+/dx = [I, 0] + dt dv+/dx
        np.multiply(a_q, dt, out=A[..., 4:, :4])
        np.multiply(a_v, dt, out=A[..., 4:, 4:])
        for i in range(4):
            A[..., 4 + i, 4 + i] += 1.0
        np.multiply(A[..., 4:, :], dt, out=A[..., :4, :])
        for i in range(4):
            A[..., i, i] += 1.0
        np.multiply(a_u, dt, out=B[..., 4:, :])
        np.multiply(B[..., 4:, :], dt, out=B[..., :4, :])
        return A, B


class RK4(ModelDynamics):
    """Classic fourth-order Runge-Kutta over ``dt`` with the control held constant."""

    def step(self, x: Array, u: Array) -> Array:
        h = self.dt

        def f(z: Array) -> Array:
            return self.model.state_derivative(z, u)

        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def linearize(self, x: Array, u: Array) -> tuple[Array, Array]:
        h = self.dt
        eye = np.eye(8)
        k1, f1x, f1u = self._derivative(x, u)
        x2 = x + 0.5 * h * k1
        d2x, d2u = eye + 0.5 * h * f1x, 0.5 * h * f1u
        k2, f2x, f2u = self._derivative(x2, u)
        k2x, k2u = f2x @ d2x, f2x @ d2u + f2u
        x3 = x + 0.5 * h * k2
        k3, f3x, f3u = self._derivative(x3, u)
        k3x, k3u = f3x @ (eye + 0.5 * h * k2x), f3x @ (0.5 * h * k2u) + f3u
        _, f4x, f4u = self._derivative(x + h * k3, u)
        k4x, k4u = f4x @ (eye + h * k3x), f4x @ (h * k3u) + f4u
        A = eye + h / 6.0 * (f1x + 2.0 * k2x + 2.0 * k3x + k4x)
        B = h / 6.0 * (f1u + 2.0 * k2u + 2.0 * k3u + k4u)
        return A, B


SCHEMES = {"euler": SemiImplicitEuler, "semi-implicit-euler": SemiImplicitEuler, "rk4": RK4}


def discretise(model: FourLinkModel, dt: float, scheme: str = "euler") -> ModelDynamics:
    """The model's discrete dynamics under ``scheme`` (``"euler"`` or ``"rk4"``)."""
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {sorted(SCHEMES)}, got {scheme!r}")
    return SCHEMES[scheme](model, dt)
