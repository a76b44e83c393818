"""A pure-numpy reference of the chain's formulas, only for checking the compiled kernels.

Written independently of :mod:`posture_gym.kernels` (absolute-angle equations with
complex exponentials, LAPACK solves, point-mass Jacobians), for any number of links.
"""

from __future__ import annotations

import numpy as np


class ReferenceChain:
    def __init__(self, chain):
        self.n = n = chain.n
        self.m, self.l, self.g = chain.masses, chain.lengths, chain.gravity
        levers = np.tril(np.broadcast_to(self.l, (n, n)), k=-1).copy()
        levers[np.diag_indices(n)] = chain.com_fractions * self.l
        self.levers = levers
        self.C = levers.T @ (self.m[:, None] * levers)
        self.b = levers.T @ self.m
        self.s = np.where(np.arange(n) <= chain.push_link, self.l, 0.0)
        self.S = np.tril(np.ones((n, n)))
        self.T = np.linalg.inv(self.S)

    def _abs(self, q, dq):
        phi, dphi = np.cumsum(q, -1), np.cumsum(dq, -1)
        e = np.exp(1j * phi)
        rel = e[..., :, None] * e.conj()[..., None, :]
        m_abs, d_abs = self.C * rel.real, self.C * rel.imag
        h = (d_abs @ (dphi**2)[..., None])[..., 0] + self.g * self.b * e.real
        return phi, dphi, m_abs, d_abs, h

    def _q_abs(self, phi, f):
        return self.s * (-np.sin(phi) * f[..., :1] + np.cos(phi) * f[..., 1:])

    def mass_matrix(self, q):
        return self.S.T @ self._abs(q, np.zeros_like(q))[2] @ self.S

    def bias(self, q, dq):
        return (self.S.T @ self._abs(q, dq)[4][..., None])[..., 0]

    def forward_dynamics(self, q, dq, tau, f):
        phi, _, m_abs, _, h = self._abs(q, dq)
        rhs = tau @ self.T + self._q_abs(phi, f) - h
        return np.linalg.solve(m_abs, rhs[..., None])[..., 0] @ self.T.T

    def derivatives(self, q, dq, tau, f):
        phi, dphi, m_abs, d_abs, h = self._abs(q, dq)
        inv = np.linalg.inv(m_abs)
        ddphi = (inv @ (tau @ self.T + self._q_abs(phi, f) - h)[..., None])[..., 0]
        w = dphi**2
        diag = (m_abs @ w[..., None])[..., 0] - (d_abs @ ddphi[..., None])[..., 0]
        diag += -self.g * self.b * np.sin(phi) + self.s * (
            np.cos(phi) * f[..., :1] + np.sin(phi) * f[..., 1:]
        )
        y = inv @ d_abs
        g_phi = y * ddphi[..., None, :] + inv * diag[..., None, :] - np.eye(self.n) * w[..., None, :]
        g_dphi = y * (2.0 * dphi[..., None, :])
        T, S = self.T, self.S
        return ddphi @ T.T, -(T @ g_phi @ S), -(T @ g_dphi @ S), T @ inv @ T.T

    def impulse(self, q, dq, p):
        phi, _, m_abs, _, _ = self._abs(q, dq)
        return dq + np.linalg.solve(m_abs, self._q_abs(phi, p)[..., None])[..., 0] @ self.T.T

    def mass_positions(self, q):
        phi = np.cumsum(q, -1)
        return np.stack([np.cos(phi) @ self.levers.T, np.sin(phi) @ self.levers.T], axis=-1)

    def joint_positions(self, q):
        phi = np.cumsum(q, -1)
        seg = self.l[:, None] * np.stack([np.cos(phi), np.sin(phi)], -1)
        out = np.zeros((*phi.shape[:-1], self.n + 1, 2))
        out[..., 1:, :] = np.cumsum(seg, -2)
        return out

    def com(self, q):
        return np.einsum("i,...ij->...j", self.m, self.mass_positions(q)) / self.m.sum()

    def point_jacobians(self, q):
        phi = np.cumsum(q, -1)
        dphi = np.stack([-np.sin(phi), np.cos(phi)], axis=-2)
        return (self.levers[:, None, :] * dphi[..., None, :, :]) @ self.S

    def push_jacobian(self, q):
        phi = np.cumsum(q, -1)
        return (self.s * np.stack([-np.sin(phi), np.cos(phi)], axis=-2)) @ self.S

    def mass_accelerations(self, q, dq, ddq):
        phi, dphi, ddphi = (np.cumsum(a, -1) for a in (q, dq, ddq))
        c, s, w = np.cos(phi), np.sin(phi), dphi**2
        return np.stack([(-s * ddphi - c * w) @ self.levers.T, (c * ddphi - s * w) @ self.levers.T], -1)

    def zmp(self, q, dq, ddq, f):
        """Angular momentum balance about the ankle (not the kernels' tau_1 / R_y)."""
        pos, acc = self.mass_positions(q), self.mass_accelerations(q, dq, ddq)
        moment = np.einsum(
            "i,...i->...", self.m, pos[..., 0] * (acc[..., 1] + self.g) - pos[..., 1] * acc[..., 0]
        )
        vertical = np.einsum("i,...i->...", self.m, acc[..., 1]) + self.g * self.m.sum()
        phi = np.cumsum(q, -1)
        push = np.stack([np.cos(phi) @ self.s, np.sin(phi) @ self.s], -1)
        moment = moment - (push[..., 0] * f[..., 1] - push[..., 1] * f[..., 0])
        return moment / (vertical - f[..., 1])

    def energy(self, q, dq):
        _, dphi, m_abs, _, _ = self._abs(q, dq)
        return (
            0.5 * np.einsum("...j,...jk,...k->...", dphi, m_abs, dphi)
            + self.g * np.sin(np.cumsum(q, -1)) @ self.b
        )

    def rk4(self, x, tau, h, f):
        n = self.n

        def deriv(z):
            return np.concatenate([z[..., n:], self.forward_dynamics(z[..., :n], z[..., n:], tau, f)], -1)

        k1 = deriv(x)
        k2 = deriv(x + 0.5 * h * k1)
        k3 = deriv(x + 0.5 * h * k2)
        k4 = deriv(x + h * k3)
        return x + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
